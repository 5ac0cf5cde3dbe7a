# hato on ROS 2 Jazzy: the same nodes on real rclpy (rmw_cyclonedds_cpp) with the message classes
# that rosidl generates for hato_msgs, built as a colcon workspace.
#
#   docker build -f docker/Dockerfile -t hato:jazzy .
#   docker run --rm -it --net=host hato:jazzy hato up sim --task slippery_handover
#   docker compose -f docker/compose.yaml up teleop        # one service per role
#
# --net=host lets the container's nodes discover the host's (and the lab's) ROS 2 nodes.
FROM ros:jazzy

ENV DEBIAN_FRONTEND=noninteractive \
    RMW_IMPLEMENTATION=rmw_cyclonedds_cpp \
    HATO_GRAPH_BACKEND=rclpy \
    MUJOCO_GL=egl \
    PYOPENGL_PLATFORM=egl \
    PIP_BREAK_SYSTEM_PACKAGES=1 \
    PIP_NO_CACHE_DIR=1

# ROS and Ubuntu packages: the middleware, pinocchio, the Python libraries Ubuntu packages
# (docker/pip_requirements.py leaves these out of the pip install), EGL/OSMesa for offscreen
# MuJoCo rendering, libusb for the RealSense cameras and adb for the Quest.
RUN apt-get update && apt-get install -y --no-install-recommends \
        ros-jazzy-rmw-cyclonedds-cpp ros-jazzy-pinocchio ros-jazzy-rosidl-default-generators \
        python3-pip python3-numpy python3-yaml python3-opencv python3-matplotlib python3-tqdm \
        python3-serial python3-catkin-pkg python3-colcon-common-extensions \
        libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6 libusb-1.0-0 adb \
    && rm -rf /var/lib/apt/lists/*

# Python dependencies from pyproject.toml (core and the hardware extra), less what apt installed.
# TORCH_PIP_ARGS picks the torch build, e.g. "--index-url https://download.pytorch.org/whl/cpu"
# for a small CPU-only image; the default takes PyPI's torch (CUDA on x86_64).
ARG TORCH_PIP_ARGS=""
COPY pyproject.toml /tmp/hato/pyproject.toml
COPY docker/pip_requirements.py /tmp/hato/pip_requirements.py
RUN python3 /tmp/hato/pip_requirements.py /tmp/hato/pyproject.toml --extra hw \
        > /tmp/hato/requirements.txt \
    && pip3 install ${TORCH_PIP_ARGS} "$(grep -E '^torch([<>=!~ ]|$)' /tmp/hato/requirements.txt)" \
    && pip3 install -r /tmp/hato/requirements.txt

# The workspace: hato_msgs through rosidl (ament_cmake), the Python packages through ament_python.
# colcon.meta holds the per-package settings; colcon reads it from the workspace root by default,
# so it is named explicitly here.
WORKDIR /ws/src/hato
COPY . .
WORKDIR /ws
RUN . /opt/ros/jazzy/setup.sh \
    && colcon build --symlink-install --base-paths src --metas src/hato/colcon.meta \
    && rm -rf build/hato_msgs/CMakeFiles log

COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["hato", "--help"]
