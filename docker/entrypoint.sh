#!/usr/bin/env bash
# Source ROS 2 Jazzy and the hato workspace, then run the command (any role: `hato up <role>`).
set -e
. /opt/ros/jazzy/setup.bash
. /ws/install/setup.bash
# `hato` is installed as the hato package's executable (ros2 run hato hato); put it on PATH.
export PATH="/ws/install/hato/lib/hato:$PATH"
exec "$@"
