"""The ROS 2 image and the compose file, checked statically (no Docker engine runs here): the
base image, that every file the image copies exists, that every command it names exists, and that
each compose service starts a real role with options `hato up` accepts."""

from __future__ import annotations

import ast
import os
import re
import shlex
import stat
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import yaml

from hato import roles

REPO = Path(__file__).resolve().parents[1]
DOCKER = REPO / "docker"
sys.path.insert(0, str(DOCKER))
import pip_requirements  # noqa: E402


def _instructions() -> list[tuple[str, str]]:
    """(INSTRUCTION, arguments) of docker/Dockerfile, continuation lines joined."""
    text = (DOCKER / "Dockerfile").read_text().replace("\\\n", " ")
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            word, _, rest = line.partition(" ")
            out.append((word.upper(), rest.strip()))
    return out


def _compose() -> dict:
    return yaml.safe_load((DOCKER / "compose.yaml").read_text())


def _expand(word: str) -> str:
    """Compose's ${VAR:-default} with the defaults (the environment of a fresh shell)."""
    return re.sub(r"\$\{[A-Z_]+:-([^}]*)\}", r"\1", word)


def test_image_is_built_from_the_official_ros_jazzy_image():
    froms = [args for word, args in _instructions() if word == "FROM"]
    assert froms == ["ros:jazzy"], froms


def test_every_file_the_image_copies_exists():
    copies = [args for word, args in _instructions() if word in ("COPY", "ADD")]
    assert copies, "the Dockerfile copies nothing"
    for args in copies:
        words = [w for w in shlex.split(args) if not w.startswith("--")]
        for source in words[:-1]:
            assert (REPO / source).exists(), f"Dockerfile copies {source!r}, which does not exist"
    ignored = (REPO / ".dockerignore").read_text().split()
    for needed in ("pyproject.toml", "docker", "src", "hato_msgs", "colcon.meta"):
        assert needed not in ignored, f".dockerignore leaves out {needed}, which the image needs"


def test_the_workspace_build_reads_colcon_meta_and_the_entrypoint_sources_it():
    runs = " ".join(args for word, args in _instructions() if word == "RUN")
    build = re.search(r"colcon build ([^&]*)", runs)
    assert build, "the image does not run colcon build"
    metas = re.search(r"--metas (\S+)", build.group(1))
    assert metas and metas.group(1) == "src/hato/colcon.meta", (
        "colcon only reads ./colcon.meta of the workspace root: pass the repository's with --metas")
    assert (REPO / "colcon.meta").is_file()
    entry = DOCKER / "entrypoint.sh"
    assert os.stat(entry).st_mode & stat.S_IXUSR, "docker/entrypoint.sh is not executable"
    text = entry.read_text()
    assert ". /opt/ros/jazzy/setup.bash" in text and ". /ws/install/setup.bash" in text
    entrypoint = [args for word, args in _instructions() if word == "ENTRYPOINT"]
    assert entrypoint == ['["/entrypoint.sh"]']


def _setup_executables(package_dir: Path) -> dict[str, str]:
    tree = ast.parse((package_dir / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "NODES":
            return ast.literal_eval(node.value)
    return {}


def test_every_command_the_image_names_exists():
    # `hato` on PATH comes from the hato package's lib folder (entrypoint.sh): it must be one of
    # that package's executables, and the module behind it must have a main().
    text = (DOCKER / "entrypoint.sh").read_text()
    lib = re.search(r"/ws/install/(\w+)/lib/(\w+)", text)
    assert lib and lib.group(1) == lib.group(2) == "hato"
    executables = _setup_executables(REPO / "src")
    cmd = [args for word, args in _instructions() if word == "CMD"][-1]
    commands = [ast.literal_eval(cmd)[0]] + [
        s["command"][0] for s in _compose()["services"].values()]
    import importlib.util

    for name in commands:
        assert name in executables, f"{name!r} is not an executable of the hato package"
        spec = importlib.util.find_spec(executables[name])
        assert spec and "def main(" in Path(spec.origin).read_text()


def test_apt_provides_what_pip_leaves_out():
    apt = " ".join(args for word, args in _instructions() if word == "RUN" and "apt-get" in args)
    for dist, package in pip_requirements.FROM_APT.items():
        assert package is None or re.search(rf"\b{re.escape(package)}\b", apt), (
            f"pip_requirements.py leaves {dist} to apt, but the image does not install {package}")
    data = tomllib.loads((REPO / "pyproject.toml").read_text())
    reqs = pip_requirements.requirements(data, ["hw"])
    names = {pip_requirements.distribution(r) for r in reqs}
    assert {"torch", "mujoco", "rosbags", "ur-rtde"} <= names
    assert not names & set(pip_requirements.FROM_APT)


def test_compose_has_one_service_per_role():
    services = _compose()["services"]
    started = {}
    for name, service in services.items():
        cmd = [_expand(w) for w in service["command"]]
        assert cmd[:2] == ["hato", "up"], f"service {name} does not start a role: {cmd}"
        started[name] = cmd[2]
        assert name == cmd[2], f"service {name} starts role {cmd[2]}: name it after the role"
        assert service.get("network_mode") == "host", f"{name}: DDS discovery needs the host network"
    assert set(started.values()) == set(roles.ROLES), (
        f"compose services {sorted(started.values())} differ from the roles "
        f"{sorted(roles.ROLES)} of src/hato/roles.py: add or remove a service in "
        "docker/compose.yaml")


@pytest.mark.parametrize("service", sorted(yaml.safe_load(
    (DOCKER / "compose.yaml").read_text())["services"]))
def test_compose_commands_are_accepted_by_hato_up(service, tmp_path):
    cmd = [_expand(w) for w in _compose()["services"][service]["command"]]
    if "--params-file" in cmd:  # the rig's file lives on the robot PC; any params file parses
        i = cmd.index("--params-file") + 1
        (tmp_path / "rig_hw.yaml").write_text("/**:\n  ros__parameters: {}\n")
        cmd[i] = str(tmp_path / "rig_hw.yaml")
    out = subprocess.run([sys.executable, "-m", "hato.cli.main", *cmd[1:], "--list"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, f"`{' '.join(cmd)}` fails: {out.stderr.strip()[-500:]}"
    assert out.stdout.strip(), f"`{' '.join(cmd)} --list` printed no nodes"


def test_robot_pc_services_get_the_rig_devices_and_the_gpu_service_a_gpu():
    services = _compose()["services"]
    for name, service in services.items():
        cmd = service["command"]
        if "--driver" in cmd and cmd[cmd.index("--driver") + 1] == "hw":
            devices = " ".join(service.get("devices", []))
            assert "/dev/hato_left_hand" in devices and "/dev/hato_right_hand" in devices, name
            assert any(v.startswith("/dev/bus/usb") for v in service["volumes"]), name
            assert "c 189:* rmw" in service.get("device_cgroup_rules", []), name
            assert "SYS_NICE" in service.get("cap_add", []), name
    gpu = services["inference-server"]["deploy"]["resources"]["reservations"]["devices"]
    assert gpu[0]["capabilities"] == ["gpu"]
