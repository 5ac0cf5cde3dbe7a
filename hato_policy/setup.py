"""ament_python build of the hato_policy ROS 2 package (colcon build / ros2 run)."""

from setuptools import find_packages, setup

PACKAGE = "hato_policy"
# ros2 run hato_policy <executable>: executable -> module with main()
NODES = {
    "inference_server": "hato_policy.inference_server",
    "policy_node": "hato_policy.policy_node",
}

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, PACKAGE + ".*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
    ],
    package_data={PACKAGE: ["presets/*.yaml"]},
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="hato maintainers",
    description="Diffusion policy training and deployment for HATO: inference server and policy node with a temporal ensemble.",
    license="Apache-2.0",
    entry_points={"console_scripts": [f"{exe} = {mod}:main" for exe, mod in NODES.items()]},
)
