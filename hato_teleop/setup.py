"""ament_python build of the hato_teleop ROS 2 package (colcon build / ros2 run)."""

from setuptools import find_packages, setup

PACKAGE = "hato_teleop"
# ros2 run hato_teleop <executable>: executable -> module with main()
NODES = {
    "quest_reader": "hato_teleop.quest_reader",
    "arm_ik_controller": "hato_teleop.arm_ik_controller",
    "hand_controller": "hato_teleop.hand_controller",
}

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, PACKAGE + ".*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="hato maintainers",
    description="Quest reader, IK arm controller and hand controller nodes for HATO teleoperation, with a scripted operator for simulation.",
    license="Apache-2.0",
    entry_points={"console_scripts": [f"{exe} = {mod}:main" for exe, mod in NODES.items()]},
)
