"""Print the pip requirements of the ROS 2 image: pyproject.toml's dependencies (and extras)
less those the image installs from Ubuntu or ROS packages.

    python3 docker/pip_requirements.py pyproject.toml --extra hw > requirements.txt

Ubuntu's numpy, OpenCV, matplotlib and ROS's pinocchio are built against each other; a second
copy from PyPI would shadow them. cyclonedds is the stand-in for a ROS install and is not needed
where rclpy is.
"""

from __future__ import annotations

import argparse
import re
import sys
import tomllib

# PyPI distribution -> the apt package of the image that provides it (None: not needed there).
FROM_APT = {
    "numpy": "python3-numpy",
    "pyyaml": "python3-yaml",
    "opencv-python-headless": "python3-opencv",
    "matplotlib": "python3-matplotlib",
    "tqdm": "python3-tqdm",
    "pyserial": "python3-serial",
    "catkin-pkg": "python3-catkin-pkg",
    "pin": "ros-jazzy-pinocchio",
    "cyclonedds": None,
}


def distribution(requirement: str) -> str:
    return re.split(r"[<>=!~;\[ ]", requirement, maxsplit=1)[0].strip().lower()


def requirements(pyproject: dict, extras: list[str]) -> list[str]:
    project = pyproject["project"]
    reqs = list(project["dependencies"])
    for extra in extras:
        try:
            reqs += project["optional-dependencies"][extra]
        except KeyError:
            raise SystemExit(f"pyproject.toml has no extra {extra!r}") from None
    return [r for r in reqs if distribution(r) not in FROM_APT]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("pyproject")
    parser.add_argument("--extra", action="append", default=[], help="also an extra's packages")
    args = parser.parse_args(argv)
    with open(args.pyproject, "rb") as f:
        data = tomllib.load(f)
    sys.stdout.write("".join(r + "\n" for r in requirements(data, args.extra)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
