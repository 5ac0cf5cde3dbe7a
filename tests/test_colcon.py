"""`colcon build` of the workspace's Python packages, the way a ROS 2 machine builds them, and
colcon.meta's settings. hato_msgs (rosidl, ament_cmake) needs a ROS install and is built in the
Docker image only."""

from __future__ import annotations

import ast
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
EXPECTED_PYTHON_PACKAGES = {"hato", "hato_teleop", "hato_drivers", "hato_sim", "hato_policy"}


def _colcon() -> str:
    colcon = shutil.which("colcon") or str(Path(sys.executable).parent / "colcon")
    assert Path(colcon).exists(), "colcon is not installed: pip install -e '.[dev]'"
    return colcon


def _nodes(folder: Path) -> dict[str, str]:
    tree = ast.parse((folder / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "NODES":
            return ast.literal_eval(node.value)
    return {}


def _package_options(help_text: str) -> dict[str, set[str]]:
    """Per package type, the options `colcon build` takes per package ("Arguments for ...")."""
    sections: dict[str, set[str]] = {}
    current = None
    for line in help_text.splitlines():
        head = re.match(r"Arguments for '([\w.]+)' packages:", line)
        if head:
            current = sections.setdefault(head.group(1), set())
        elif re.match(r"\S", line):
            current = None
        elif current is not None:
            current.update(re.findall(r"^\s+--([\w-]+)", line))
    return sections


def test_colcon_meta_settings_are_per_package_options_colcon_applies():
    help_text = subprocess.run([_colcon(), "build", "--help"], capture_output=True, text=True,
                               check=True).stdout
    assert "--metas" in help_text, "colcon-metadata is missing: colcon would ignore colcon.meta"
    listed = subprocess.run([_colcon(), "list"], cwd=REPO, capture_output=True, text=True,
                            check=True).stdout
    types = {line.split()[0]: line.split()[-1].strip("()") for line in listed.splitlines()}
    options = _package_options(help_text)
    meta = json.loads((REPO / "colcon.meta").read_text())
    assert set(meta) == {"names"}
    for package, settings in meta["names"].items():
        assert package in types, f"colcon.meta configures {package!r}, which is not a package"
        kind = types[package]
        accepted = set().union(*(options.get(k, set()) for k in (kind, kind.split(".")[-1].split("_")[-1])))
        for key in settings:
            # Verb options such as symlink-install are not applied from colcon.meta.
            assert key in accepted, (f"colcon.meta gives {package} {key!r}, which colcon build "
                                     f"does not apply to {kind} packages (it takes {sorted(accepted)})")
    assert "-DBUILD_TESTING=OFF" in meta["names"]["hato_msgs"]["cmake-args"]


def _python_packages() -> dict[str, str]:
    """name -> folder of every ament_python package colcon finds in the repository."""
    out = subprocess.run([_colcon(), "list"], cwd=REPO, capture_output=True, text=True,
                         check=True).stdout
    rows = [line.split() for line in out.splitlines() if line.strip()]
    return {name: path for name, path, kind in rows if kind == "(ros.ament_python)"}


@pytest.mark.slow
def test_colcon_builds_and_installs_every_python_package(tmp_path):
    packages = _python_packages()
    assert EXPECTED_PYTHON_PACKAGES <= set(packages)
    cmd = [_colcon(), "--log-base", str(tmp_path / "log"), "build",
           "--build-base", str(tmp_path / "build"), "--install-base", str(tmp_path / "install"),
           "--paths", *packages.values()]
    out = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    for name in packages:
        assert f"Finished <<< {name}" in out.stdout, f"colcon did not build {name}"
    install = tmp_path / "install"
    site = f"lib/python{sys.version_info.major}.{sys.version_info.minor}/site-packages"
    paths = []
    for name, folder in packages.items():
        prefix = install / name
        assert (prefix / "share" / name / "package.xml").is_file(), name
        assert (prefix / "share/ament_index/resource_index/packages" / name).is_file(), name
        paths.append(str(prefix / site))
        for exe, module in _nodes(REPO / folder).items():
            script = prefix / "lib" / name / exe  # where `ros2 run <package> <exe>` looks
            assert script.is_file() and os.access(script, os.X_OK), f"no executable {script}"
            assert module in script.read_text() or exe in script.read_text()
    # The installed packages import from the install prefix alone, without the source tree.
    modules = [m for name, folder in packages.items()
               for m in [name, *_nodes(REPO / folder).values()]]
    # hato_msgs' own install (rosidl, not built here) puts its .msg files in share/hato_msgs/msg,
    # where the Cyclone DDS backend reads them through AMENT_PREFIX_PATH.
    msgs = install / "hato_msgs" / "share" / "hato_msgs" / "msg"
    msgs.mkdir(parents=True)
    for f in (REPO / "hato_msgs" / "msg").glob("*.msg"):
        shutil.copy(f, msgs / f.name)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "HATO_MSGS_DIR")}
    env["PYTHONPATH"] = os.pathsep.join(paths)
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(str(install / n) for n in [*packages, "hato_msgs"])
    probe = ("import importlib, json, sys; "
             "print(json.dumps({m: importlib.import_module(m).__file__ for m in sys.argv[1:]}))")
    got = subprocess.run([sys.executable, "-c", probe, *modules], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=120)
    assert got.returncode == 0, got.stderr[-2000:]
    files = json.loads(got.stdout)
    for module, path in files.items():
        assert Path(path).resolve().is_relative_to(install.resolve()), (
            f"{module} was imported from {path}, not from the colcon install")
