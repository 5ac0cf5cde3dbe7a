"""The topic table: every topic of the rig, its ROS type, QoS profile and who publishes it.

Drivers and the sim bridge publish and subscribe exactly the rows of the "rig" group, so that
``driver:=sim`` and ``driver:=hw`` are interchangeable; the recorder records the rows marked
``recorded``. Node code asks this module for names instead of spelling them.
"""

from __future__ import annotations

from dataclasses import dataclass

from hato.rig import CAMERAS, SIDES


@dataclass(frozen=True)
class TopicSpec:
    name: str
    type: str  # "pkg/msg/Type"
    qos: str  # a profile name known to hato.graph.qos.profile()
    group: str  # who publishes it: rig (drivers or sim), driver (hardware drivers only), teleop,
    # sim, policy, recorder, system
    recorded: bool
    description: str


# QoS profile names (resolved in hato.graph.qos):
#   state   - RELIABLE, KEEP_LAST 10 (ROS default): joint states, poses, commands
#   sensor  - RELIABLE, KEEP_LAST 5: camera frames (reliable so that recording loses nothing;
#             best-effort subscribers still match)
#   latched - RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1: status a late joiner must see
#   clock   - BEST_EFFORT, KEEP_LAST 1 (as ROS 2 publishes /clock)


def arm_joint_states(side: str) -> str:
    return f"/{side}_arm/joint_states"


def arm_eef_pose(side: str) -> str:
    return f"/{side}_arm/eef_pose"


def arm_joint_command(side: str) -> str:
    return f"/{side}_arm/joint_command"


def arm_eef_command(side: str) -> str:
    return f"/{side}_arm/eef_command"


def arm_clear_fault(side: str) -> str:
    return f"/{side}_arm/clear_fault"


def hand_joint_states(side: str) -> str:
    return f"/{side}_hand/joint_states"


def hand_joint_command(side: str) -> str:
    return f"/{side}_hand/joint_command"


def hand_touch(side: str) -> str:
    return f"/{side}_hand/touch"


def camera_color(cam: str) -> str:
    return f"/cameras/{cam}/color/image_raw"


def camera_color_compressed(cam: str) -> str:
    return f"/cameras/{cam}/color/image_raw/compressed"


def camera_depth(cam: str) -> str:
    return f"/cameras/{cam}/depth/image_raw"


def camera_info(cam: str) -> str:
    return f"/cameras/{cam}/color/camera_info"


def quest_pose(side: str) -> str:
    return f"/quest/{side}/pose"


def quest_input(side: str) -> str:
    return f"/quest/{side}/input"


CLOCK = "/clock"
# Topics every rclpy node opens by itself (parameter events, its log), in no one's table.
ROS_NODE_TOPICS = frozenset({"/parameter_events", "/rosout"})
DIAGNOSTICS = "/diagnostics"
SIM_TASK_STATUS = "/sim/task_status"
SIM_RESET = "/sim/reset"
SIM_OBJECTS = "/sim/objects"
RECORDER_COMMAND = "/recorder/command"
RECORDER_STATUS = "/recorder/status"
POLICY_OBSERVATION = "/policy/observation"
POLICY_ACTION_CHUNK = "/policy/action_chunk"
POLICY_ACTION = "/policy/action"
POLICY_SERVER_STATUS = "/policy/server_status"
POLICY_STATUS = "/policy/status"


def _build() -> tuple[TopicSpec, ...]:
    rows: list[TopicSpec] = []
    add = rows.append
    for s in SIDES:
        add(TopicSpec(arm_joint_states(s), "sensor_msgs/msg/JointState", "state", "rig", True,
                      f"{s} UR5e joint positions (rad) and velocities (rad/s)"))
        add(TopicSpec(arm_eef_pose(s), "geometry_msgs/msg/PoseStamped", "state", "rig", True,
                      f"{s} UR5e tool pose in its base frame"))
        add(TopicSpec(hand_joint_states(s), "sensor_msgs/msg/JointState", "state", "rig", True,
                      f"{s} Ability Hand joint positions (rad, hato.rig order)"))
        add(TopicSpec(hand_touch(s), "hato_msgs/msg/TouchArray", "state", "rig", True,
                      f"{s} Ability Hand 30 touch readings (12-bit raw)"))
        add(TopicSpec(arm_joint_command(s), "sensor_msgs/msg/JointState", "state", "teleop", True,
                      f"{s} UR5e joint targets (rad) that the driver or sim follows"))
        add(TopicSpec(arm_eef_command(s), "geometry_msgs/msg/PoseStamped", "state", "teleop",
                      False, f"{s} UR5e tool pose target for onboard IK (eef mode)"))
        add(TopicSpec(arm_clear_fault(s), "std_msgs/msg/Empty", "state", "system", False,
                      f"clear a latched fault of the {s} UR5e driver (after checking the arm)"))
        add(TopicSpec(hand_joint_command(s), "sensor_msgs/msg/JointState", "state", "teleop",
                      True, f"{s} Ability Hand joint targets (rad, hato.rig order)"))
        add(TopicSpec(quest_pose(s), "geometry_msgs/msg/PoseStamped", "state", "teleop", True,
                      f"{s} Quest controller pose in the headset frame"))
        add(TopicSpec(quest_input(s), "hato_msgs/msg/ControllerInput", "state", "teleop", True,
                      f"{s} Quest controller trigger, grip, thumbstick and buttons"))
    for c in CAMERAS:
        add(TopicSpec(camera_color(c), "sensor_msgs/msg/Image", "sensor", "rig", True,
                      f"{c} camera colour, rgb8"))
        add(TopicSpec(camera_depth(c), "sensor_msgs/msg/Image", "sensor", "rig", True,
                      f"{c} camera depth aligned to colour, 16UC1 millimetres"))
        add(TopicSpec(camera_info(c), "sensor_msgs/msg/CameraInfo", "state", "rig", True,
                      f"{c} camera intrinsics"))
    add(TopicSpec(CLOCK, "rosgraph_msgs/msg/Clock", "clock", "sim", False,
                  "simulated time, followed by nodes with use_sim_time"))
    add(TopicSpec(DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray", "latched", "driver", False,
                  "hardware driver health: faults, holds, stale command streams"))
    add(TopicSpec(SIM_TASK_STATUS, "hato_msgs/msg/TaskStatus", "latched", "sim", True,
                  "task, seed, pickup and success of the current sim episode"))
    add(TopicSpec(SIM_RESET, "hato_msgs/msg/SimReset", "state", "system", False,
                  "request a sim reset (new seed, task or initialisation)"))
    add(TopicSpec(SIM_OBJECTS, "tf2_msgs/msg/TFMessage", "state", "sim", False,
                  "privileged object poses in the world frame (scripted operator, evaluation)"))
    add(TopicSpec(RECORDER_COMMAND, "std_msgs/msg/String", "state", "system", False,
                  "recorder control: start, stop, discard"))
    add(TopicSpec(RECORDER_STATUS, "hato_msgs/msg/RecorderStatus", "latched", "recorder", False,
                  "recorder state and counters"))
    add(TopicSpec(POLICY_OBSERVATION, "hato_msgs/msg/PolicyObservation", "sensor", "policy",
                  False, "observation sent to the inference server"))
    add(TopicSpec(POLICY_ACTION_CHUNK, "hato_msgs/msg/ActionChunk", "state", "policy", False,
                  "action sequences returned by the inference server"))
    add(TopicSpec(POLICY_ACTION, "std_msgs/msg/Float64MultiArray", "state", "policy", True,
                  "the 24-D action executed at each control step (hato.rig.ACTION_LAYOUT)"))
    add(TopicSpec(POLICY_SERVER_STATUS, "diagnostic_msgs/msg/DiagnosticStatus", "latched",
                  "policy", False, "inference server: checkpoint, observation spec, rate, latency"))
    add(TopicSpec(POLICY_STATUS, "diagnostic_msgs/msg/DiagnosticStatus", "latched", "policy",
                  True, "policy node: holding or executing, aggregation, refused chunks"))
    return tuple(rows)


TOPICS: tuple[TopicSpec, ...] = _build()
BY_NAME: dict[str, TopicSpec] = {t.name: t for t in TOPICS}

# What a rig driver (sim bridge or hardware drivers) publishes and subscribes.
RIG_STATE_TOPICS = tuple(t for t in TOPICS if t.group == "rig")
RIG_COMMAND_TOPICS = tuple(
    BY_NAME[f(s)] for s in SIDES for f in (arm_joint_command, hand_joint_command)
)


def spec(name: str) -> TopicSpec:
    """The row for a topic name; a clear error for a name that is not in the table."""
    try:
        return BY_NAME[name]
    except KeyError:
        raise KeyError(f"topic {name!r} is not in the hato topic table") from None


def recorded_topics() -> list[str]:
    return [t.name for t in TOPICS if t.recorded]


def markdown_table() -> str:
    """The topic table as Markdown (docs/architecture.md embeds it; a test keeps them equal)."""
    lines = ["| topic | type | QoS | published by | recorded | what |", "|---|---|---|---|---|---|"]
    for t in TOPICS:
        lines.append(f"| `{t.name}` | `{t.type}` | {t.qos} | {t.group} | "
                     f"{'yes' if t.recorded else ''} | {t.description} |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(markdown_table())
