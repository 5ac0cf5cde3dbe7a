"""The ROS 2 packages: valid package.xml files whose declared dependencies match what the code
imports and which message packages it uses; executables that exist; colcon finds them all."""

from __future__ import annotations

import ast
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from catkin_pkg.package import parse_package

REPO = Path(__file__).resolve().parents[1]
PACKAGES = {  # package name -> (folder, python package folder or None)
    "hato": (REPO / "src", REPO / "src" / "hato"),
    "hato_msgs": (REPO / "hato_msgs", None),
    "hato_teleop": (REPO / "hato_teleop", REPO / "hato_teleop" / "hato_teleop"),
    "hato_drivers": (REPO / "hato_drivers", REPO / "hato_drivers" / "hato_drivers"),
    "hato_sim": (REPO / "hato_sim", REPO / "hato_sim" / "hato_sim"),
    "hato_policy": (REPO / "hato_policy", REPO / "hato_policy" / "hato_policy"),
}
# Python import -> rosdep key. Imports missing here fail the test, so a new dependency must be
# given a key (and declared) on purpose.
ROSDEP = {
    "numpy": "python3-numpy", "yaml": "python3-yaml", "cv2": "python3-opencv",
    "matplotlib": "python3-matplotlib", "tqdm": "python3-tqdm", "torch": "python3-torch",
    "pinocchio": "pinocchio", "serial": "python3-serial", "rosbags": "python3-rosbags-pip",
    "mcap": "python3-mcap-pip", "mcap_ros2": "python3-mcap-pip", "mujoco": "python3-mujoco-pip",
    "rtde_control": "python3-ur-rtde-pip", "rtde_receive": "python3-ur-rtde-pip",
    "pyrealsense2": "python3-pyrealsense2-pip", "cyclonedds": None, "rclpy": "rclpy",
    "rosidl_runtime_py": "rclpy", "rcl_interfaces": "rcl_interfaces", "safetensors": "python3-safetensors-pip",
    "diffusers": "python3-diffusers-pip", "ppadb": "python3-pure-python-adb-pip",
    "rerun": "python3-rerun-sdk-pip", "onnx": "python3-onnx-pip",
    "onnxruntime": "python3-onnxruntime-pip", "onnxscript": "python3-onnx-pip",
    "pyarrow": "python3-pyarrow", "av": "python3-av",
}
# The Cyclone DDS backend stands in for a ROS install and is not a ROS dependency.
NOT_ROS = {"cyclonedds"}
_MSG = re.compile(r"[\"']([a-z0-9_]+)/msg/[A-Z][A-Za-z0-9]*[\"']")
_STDLIB = set(__import__("sys").stdlib_module_names)


_TOPIC_USE = re.compile(r"\btopics\.([A-Za-z_][A-Za-z0-9_]*)")


def _topic_table_msg_pkgs(attr: str) -> set[str]:
    """Message packages of the topic-table rows that ``hato.topics.<attr>`` names."""
    from hato import rig, topics

    value = getattr(topics, attr, None)
    names: list[str] = []
    if callable(value) and attr not in ("spec", "recorded_topics", "TopicSpec"):
        for arg in rig.SIDES + rig.CAMERAS:
            try:
                names.append(value(arg))
            except Exception:  # noqa: BLE001 - a side given to a camera function and so on
                continue
    elif isinstance(value, str):
        names.append(value)
    elif isinstance(value, tuple):
        names.extend(t.name for t in value)
    return {topics.BY_NAME[n].type.split("/")[0] for n in names if n in topics.BY_NAME}


def _imports_and_msgs(folder: Path) -> tuple[set[str], set[str]]:
    imports, msg_pkgs = set(), set()
    for path in folder.rglob("*.py"):
        text = path.read_text()
        msg_pkgs.update(p for p in _MSG.findall(text) if p != "pkg")
        for attr in set(_TOPIC_USE.findall(text)):
            msg_pkgs.update(_topic_table_msg_pkgs(attr))
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.Import):
                imports.update(a.name.split(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                imports.add(node.module.split(".")[0])
    return imports - _STDLIB, msg_pkgs


@pytest.mark.parametrize("name", sorted(PACKAGES))
def test_package_xml_is_valid_format_3(name):
    folder, _ = PACKAGES[name]
    pkg = parse_package(str(folder / "package.xml"))
    pkg.validate()
    assert pkg.name == name and pkg.package_format == 3
    assert pkg.get_build_type() == ("ament_cmake" if name == "hato_msgs" else "ament_python")


@pytest.mark.parametrize("name", sorted(n for n, (_, py) in PACKAGES.items() if py))
def test_declared_dependencies_match_the_code(name):
    folder, pyfolder = PACKAGES[name]
    pkg = parse_package(str(folder / "package.xml"))
    declared = {d.name for d in pkg.exec_depends + pkg.build_export_depends + pkg.build_depends}
    imports, msg_pkgs = _imports_and_msgs(pyfolder)
    needed = {"rclpy"} | msg_pkgs - {name}
    for mod in imports:
        if mod in PACKAGES or mod == name:
            if mod != name:
                needed.add(mod)
            continue
        assert mod in ROSDEP, f"{name} imports {mod!r}, which has no rosdep key in this test"
        if ROSDEP[mod] and mod not in NOT_ROS:
            needed.add(ROSDEP[mod])
    missing = needed - declared
    assert not missing, f"{name}/package.xml does not declare {sorted(missing)}"
    unused = declared - needed - {"python3-pytest"}
    assert not unused, f"{name}/package.xml declares {sorted(unused)}, which its code does not use"


def test_hato_msgs_builds_every_msg_file():
    cmake = (REPO / "hato_msgs" / "CMakeLists.txt").read_text()
    assert "rosidl_generate_interfaces" in cmake and "msg/*.msg" in cmake
    deps = {d.name for d in parse_package(str(REPO / "hato_msgs" / "package.xml")).build_depends}
    used = set()
    for f in (REPO / "hato_msgs" / "msg").glob("*.msg"):
        used.update(re.findall(r"^([a-z_]+)/[A-Z]", f.read_text(), re.M))
    assert used <= deps | {"hato_msgs"}, f"hato_msgs uses {used - deps} without depending on it"


def _setup_nodes(folder: Path) -> dict[str, str]:
    tree = ast.parse((folder / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "NODES":
            return ast.literal_eval(node.value)
    raise AssertionError(f"{folder}/setup.py has no NODES table")


def test_every_role_node_is_a_ros2_run_executable():
    import importlib.util

    from hato import roles

    executables = {}
    for name, (folder, py) in PACKAGES.items():
        if py:
            for exe, module in _setup_nodes(folder).items():
                executables[module] = (name, exe)
    from hato_teleop.quest_reader import SOURCES

    # The combinations a user can start: every role on every driver, with every Quest source
    # that driver takes; only the sim role on hardware is refused (it is the simulation).
    refused = {("sim", "hw")}
    checked = set()
    for role in roles.ROLES:
        for driver in roles.DRIVERS:
            built = 0
            for source in SOURCES:
                o = roles.RoleOptions(driver=driver, source=source, record=True,
                                      checkpoint="runs/x/checkpoint")
                try:
                    specs = roles.build(role, o)
                except ValueError as e:
                    if (driver, source) == ("hw", "scripted") or (role, driver) in refused:
                        continue
                    raise AssertionError(f"role {role} driver {driver} source {source}: "
                                         f"{e}") from e
                built += 1
                for spec in specs:
                    assert spec.module in executables, \
                        f"{spec.module} is not in any setup.py NODES"
                    checked.add(spec.module)
            assert (built == 0) == ((role, driver) in refused), (role, driver, built)
    for needed in ("hato_drivers.ur5e_driver", "hato_drivers.ability_hand_driver",
                   "hato_drivers.realsense_camera", "hato_sim.sim_bridge"):
        assert needed in checked, f"no role start was checked for {needed}"
    for module in executables:
        spec = importlib.util.find_spec(module)
        assert spec is not None, f"setup.py names {module}, which does not exist"
        assert "def main(" in Path(spec.origin).read_text(), f"{module} has no main()"


@pytest.mark.skipif(shutil.which("colcon") is None and not (REPO / ".venv/bin/colcon").exists(),
                    reason="colcon is not installed")
def test_colcon_finds_every_package_with_its_build_type():
    colcon = shutil.which("colcon") or str(REPO / ".venv/bin/colcon")
    out = subprocess.run([colcon, "list"], cwd=REPO, capture_output=True, text=True, check=True)
    found = {line.split()[0]: line.split()[-1] for line in out.stdout.splitlines() if line.strip()}
    assert set(found) == set(PACKAGES)
    assert found["hato_msgs"] == "(ros.ament_cmake)"
    assert all(found[n] == "(ros.ament_python)" for n in PACKAGES if n != "hato_msgs")
