"""ament_python build of the hato_drivers ROS 2 package (colcon build / ros2 run)."""

from setuptools import find_packages, setup

PACKAGE = "hato_drivers"
# ros2 run hato_drivers <executable>: executable -> module with main()
NODES = {
    "ur5e_driver": "hato_drivers.ur5e_driver",
    "ability_hand_driver": "hato_drivers.ability_hand_driver",
    "realsense_camera": "hato_drivers.realsense_camera",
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
    description="UR5e (ur_rtde), Psyonic Ability Hand (serial) and RealSense driver nodes for the HATO rig.",
    license="Apache-2.0",
    entry_points={"console_scripts": [f"{exe} = {mod}:main" for exe, mod in NODES.items()]},
)
