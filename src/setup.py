"""ament_python build of the hato ROS 2 package (colcon build / ros2 run)."""

from setuptools import find_packages, setup

PACKAGE = "hato"
# ros2 run hato <executable>: executable -> module with main()
NODES = {
    "recorder": "hato.recording.recorder_node",
    "viewer": "hato.viewer.viewer_node",
    "hato": "hato.cli.main",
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
    description="hato shared library: the graph runtime, rig and topic tables, robot model, recording, datasets and the hato command line.",
    license="Apache-2.0",
    entry_points={"console_scripts": [f"{exe} = {mod}:main" for exe, mod in NODES.items()]},
)
