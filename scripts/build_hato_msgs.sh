#!/usr/bin/env bash
# Builds hato_msgs with rosidl (colcon, settings from colcon.meta) against the ROS 2 Jazzy wheels
# in a venv and installs it into the venv's own prefix: the wheels' loader puts <venv>/lib on the
# library path and <venv>/lib/pythonX.Y/site-packages is already on sys.path, so rclpy finds the
# generated messages with nothing sourced.  With a sourced apt install of Jazzy (ROS_DISTRO=jazzy,
# rclpy from /opt/ros/jazzy) it builds into install/ instead, the usual colcon workspace, for
# `source install/setup.bash`.  Usage: scripts/build_hato_msgs.sh VENV
set -euo pipefail
venv=$(cd "${1:?usage: build_hato_msgs.sh VENV}" && pwd)
py="$venv/bin/python"
fail() { echo "hato: building hato_msgs failed: $*" >&2; exit 1; }

if ! "$py" -c "import rclpy" >/dev/null 2>&1; then
  if [ "$(uname -s)-$(uname -m)" != "Linux-x86_64" ]; then
    echo "hato: no ROS 2 Jazzy wheels for $(uname -s)-$(uname -m); hato runs on its Cyclone DDS backend"
    exit 0
  fi
  fail "rclpy does not import in $venv (pip install -e '.[ros]' installs it)"
fi
for tool in cmake c++; do
  command -v "$tool" >/dev/null || fail "$tool is missing (scripts/install_system_deps.sh installs it)"
done
[ -x "$venv/bin/colcon" ] || fail "colcon is missing in $venv (pip install -e '.[dev,ros]')"

export PATH="$venv/bin:$PATH"
install_base="$venv"
if [ "${ROS_DISTRO:-}" = jazzy ] && ! "$py" -c "import rclpy, sys; assert rclpy.__file__.startswith(sys.prefix)" 2>/dev/null; then
  install_base=install
else
  export CMAKE_PREFIX_PATH="$venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
  export AMENT_PREFIX_PATH="$venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
fi
mkdir -p build
touch build/COLCON_IGNORE  # a `colcon build` of the workspace must not find the generated package
# The wheels have no tf2_msgs, whose TFMessage carries /tf: where it is missing, build that one
# message (its definition is a single field, so its type hash equals a ROS install's).
base_paths=(hato_msgs)
if ! "$py" -c "import tf2_msgs.msg" >/dev/null 2>&1; then
  compat=build/compat/tf2_msgs
  mkdir -p "$compat/msg"
  echo "geometry_msgs/TransformStamped[] transforms" >"$compat/msg/TFMessage.msg"
  cat >"$compat/package.xml" <<'XML'
<?xml version="1.0"?>
<package format="3">
  <name>tf2_msgs</name>
  <version>0.36.0</version>
  <description>tf2_msgs/msg/TFMessage alone, for ROS 2 installs that lack tf2_msgs.</description>
  <maintainer email="maintainers@hato.dev">hato maintainers</maintainer>
  <license>Apache-2.0</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>geometry_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>
  <export><build_type>ament_cmake</build_type></export>
</package>
XML
  cat >"$compat/CMakeLists.txt" <<'CMAKE'
cmake_minimum_required(VERSION 3.8)
project(tf2_msgs)
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)
rosidl_generate_interfaces(${PROJECT_NAME} "msg/TFMessage.msg" DEPENDENCIES geometry_msgs)
include("${HATO_MSGS_DIR}/cmake/wheel_include_dirs.cmake")
ament_export_dependencies(rosidl_default_runtime)
ament_package()
CMAKE
  base_paths+=("$compat")
fi
log=build/colcon-log
if ! colcon --log-base "$log" build --base-paths "${base_paths[@]}" --metas colcon.meta \
    --build-base build/colcon --install-base "$install_base" --merge-install \
    --cmake-args "-DPython3_EXECUTABLE=$py" "-DHATO_MSGS_DIR=$PWD/hato_msgs" >build/hato_msgs-build.txt 2>&1; then
  tail -n 40 build/hato_msgs-build.txt >&2
  fail "colcon build (whole output: build/hato_msgs-build.txt, logs: $log/latest_build)"
fi
if [ "$install_base" = install ]; then
  echo "hato: built hato_msgs (rosidl) into install/: source install/setup.bash beside /opt/ros/jazzy"
  exit 0
fi
"$py" -c "
from rclpy.serialization import deserialize_message, serialize_message
from hato_msgs.msg import TouchArray
from tf2_msgs.msg import TFMessage
for msg in (TouchArray(values=[1, 2]), TFMessage()):
    assert deserialize_message(serialize_message(msg), type(msg)) == msg
" || fail "the generated hato_msgs does not import or round-trip through rclpy"
echo "hato: built hato_msgs (rosidl) into $venv"
