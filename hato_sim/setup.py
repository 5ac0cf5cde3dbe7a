"""ament_python build of the hato_sim ROS 2 package (colcon build / ros2 run)."""

from setuptools import find_packages, setup

PACKAGE = "hato_sim"
# ros2 run hato_sim <executable>: executable -> module with main()
NODES = {
    "sim_bridge": "hato_sim.sim_bridge",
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
    description="MuJoCo twin of the HATO rig: two UR5e arms, two Ability Hands with touch, three RGB-D cameras, four tasks, and a sim bridge node.",
    license="Apache-2.0",
    entry_points={"console_scripts": [f"{exe} = {mod}:main" for exe, mod in NODES.items()]},
)
