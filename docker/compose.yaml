# One service per role of `hato up` (src/hato/roles.py), all from the image of docker/Dockerfile.
#
#   docker compose -f docker/compose.yaml build
#   docker compose -f docker/compose.yaml up sim                # any machine, no devices
#   docker compose -f docker/compose.yaml up teleop             # the robot PC
#   docker compose -f docker/compose.yaml up record             # the robot PC, bags in ./data
#   CHECKPOINT=runs/handover docker compose -f docker/compose.yaml up inference-server  # GPU PC
#   CHECKPOINT=runs/handover docker compose -f docker/compose.yaml up deploy  # the robot PC
#
# Every service uses the host's network: DDS discovery spans the lab's hosts (the inference
# server on a GPU PC serves the robot PC on the same ROS_DOMAIN_ID), and the UR5e controllers
# are reached on the rig's own Ethernet (docs/hardware.md). Paths are relative to this folder's
# parent (the repository): ./data for bags and datasets, ./runs for checkpoints, ./config for the
# rig's params file (rig_hw.yaml, docs/hardware.md section 5). Each service has a profile of its
# own name, so a bare `docker compose up` starts nothing by accident.
name: hato

x-hato: &hato
  image: hato:jazzy
  build:
    context: ..
    dockerfile: docker/Dockerfile
  network_mode: host
  ipc: host
  environment:
    ROS_DOMAIN_ID: ${ROS_DOMAIN_ID:-0}
    ROS_AUTOMATIC_DISCOVERY_RANGE: ${ROS_AUTOMATIC_DISCOVERY_RANGE:-SUBNET}
    HATO_GRAPH_BACKEND: rclpy
  volumes:
    - ../data:/ws/data
    - ../runs:/ws/runs
    - ../config:/ws/config:ro
  working_dir: /ws
  init: true
  stop_signal: SIGINT
  stop_grace_period: 15s

# The rig's devices on the robot PC: the Ability Hands' USB serial adapters (udev names of
# docs/hardware.md), the RealSense cameras and the Quest (USB, through libusb and adb), and
# real-time scheduling for the 500 Hz servo loops.
x-rig: &rig
  devices:
    - /dev/hato_left_hand:/dev/hato_left_hand
    - /dev/hato_right_hand:/dev/hato_right_hand
  device_cgroup_rules:
    - "c 188:* rmw"   # USB serial (ttyUSB)
    - "c 189:* rmw"   # raw USB: RealSense over libusb, the Quest over adb
  group_add:
    - dialout
  cap_add:
    - SYS_NICE
  ulimits:
    rtprio: 99
    memlock: -1

services:
  sim:
    <<: *hato
    profiles: [sim]
    command: ["hato", "up", "sim", "--task", "${TASK:-slippery_handover}"]

  teleop:
    <<: [*hato, *rig]
    profiles: [teleop]
    volumes:
      - ../data:/ws/data
      - ../config:/ws/config:ro
      - /dev/bus/usb:/dev/bus/usb
      - /run/udev:/run/udev:ro
    command: ["hato", "up", "teleop", "--driver", "hw", "--source", "oculus",
              "--params-file", "config/rig_hw.yaml"]

  record:
    <<: [*hato, *rig]
    profiles: [record]
    volumes:
      - ../data:/ws/data
      - ../config:/ws/config:ro
      - /dev/bus/usb:/dev/bus/usb
      - /run/udev:/run/udev:ro
    command: ["hato", "up", "record", "--driver", "hw", "--source", "oculus",
              "--task", "${TASK:-slippery_handover}", "--output-dir", "data/bags",
              "--params-file", "config/rig_hw.yaml"]

  deploy:
    <<: [*hato, *rig]
    profiles: [deploy]
    volumes:
      - ../data:/ws/data
      - ../runs:/ws/runs:ro
      - ../config:/ws/config:ro
      - /dev/bus/usb:/dev/bus/usb
      - /run/udev:/run/udev:ro
    command: ["hato", "up", "deploy", "--driver", "hw", "--checkpoint", "${CHECKPOINT:-runs/latest}",
              "--task", "${TASK:-slippery_handover}", "--server", "remote",
              "--params-file", "config/rig_hw.yaml"]

  inference-server:
    <<: *hato
    profiles: [inference-server]
    volumes:
      - ../runs:/ws/runs:ro
    command: ["hato", "up", "inference-server", "--checkpoint", "${CHECKPOINT:-runs/latest}"]
    deploy:
      resources:
        reservations:
          devices:
            - driver: nvidia
              count: all
              capabilities: [gpu]
