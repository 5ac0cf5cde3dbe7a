# hato on ROS 2 Jazzy: the same nodes on real rclpy (rmw_cyclonedds_cpp), built with colcon.
#
#   docker build -f docker/Dockerfile -t hato:jazzy .
#   docker run --rm -it --net=host hato:jazzy hato up sim --task slippery_handover
#
# --net=host lets the container's nodes discover the host's (and the lab's) ROS 2 nodes.
FROM ros:jazzy-ros-base

ENV DEBIAN_FRONTEND=noninteractive \
    RMW_IMPLEMENTATION=rmw_cyclonedds_cpp \
    HATO_GRAPH_BACKEND=rclpy \
    MUJOCO_GL=egl \
    PIP_BREAK_SYSTEM_PACKAGES=1

RUN apt-get update && apt-get install -y --no-install-recommends \
        ros-jazzy-rmw-cyclonedds-cpp ros-jazzy-pinocchio \
        python3-pip python3-numpy python3-yaml python3-opencv python3-matplotlib python3-tqdm \
        python3-serial libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6 libusb-1.0-0 adb \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /ws/src/hato
COPY . .

# Python dependencies that Ubuntu does not package. TORCH_PIP_ARGS picks the torch build, e.g. a
# CPU-only wheel index for a small image (the default takes PyPI's torch).
ARG TORCH_PIP_ARGS=""
RUN pip3 install --no-cache-dir ${TORCH_PIP_ARGS} torch \
    && pip3 install --no-cache-dir rosbags mujoco diffusers safetensors mcap mcap-ros2-support \
       ur-rtde pyrealsense2 pure-python-adb \
    && pip3 install --no-cache-dir --no-deps -e .

WORKDIR /ws
RUN . /opt/ros/jazzy/setup.sh && colcon build --symlink-install --base-paths src/hato

COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["bash"]
