#!/usr/bin/env bash
# Installs the Debian/Ubuntu packages hato needs, only those that are missing:
#   libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6  offscreen MuJoCo rendering without a GPU
#   libusb-1.0-0                                     RealSense cameras (pyrealsense2)
#   python3-venv                                     creating .venv/
#   chromium                                         the browser test of the live view
#                                                    (headless, software WebGL)
#   cmake g++ (python3-dev)                          building hato_msgs with rosidl against
#                                                    the ROS 2 wheels (Python's headers only
#                                                    where python3 lacks them)
set -euo pipefail
pkgs=(libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6 libusb-1.0-0 chromium cmake g++)
if ! python3 -c "import ensurepip" >/dev/null 2>&1; then pkgs+=(python3-venv); fi
if ! python3 -c "import os, sysconfig; assert os.path.exists(os.path.join(sysconfig.get_paths()['include'], 'Python.h'))" >/dev/null 2>&1; then
  pkgs+=(python3-dev)
fi
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
if ! command -v apt-get >/dev/null; then
  echo "hato: please install these system packages: ${missing[*]}" >&2
  exit 1
fi
sudo=""
[ "$(id -u)" -ne 0 ] && sudo="sudo"
echo "hato: installing system packages: ${missing[*]}"
$sudo apt-get update -qq
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
