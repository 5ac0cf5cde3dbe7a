"""The docs name what the code does: the generated sections of README.md and
docs/architecture.md (roles, node graphs, topic table, node interfaces, parameters) equal what
``python -m hato.docs`` makes from the code, and the README shows the two first commands."""

from __future__ import annotations

import shutil
from functools import cache
from pathlib import Path

import pytest

from hato import docs, roles, topics

REPO = Path(__file__).resolve().parents[1]


@cache
def _inventory() -> dict:
    return docs.inventory()


@pytest.mark.slow
def test_generated_doc_sections_are_up_to_date():
    stale = docs.stale(inv=_inventory())
    assert not stale, (f"generated sections of {', '.join(sorted(stale))} differ from the code: "
                       f"run `{docs.COMMAND}` and commit the result")


@pytest.mark.slow
def test_the_check_notices_a_stale_section(tmp_path):
    for rel in ("README.md", "docs/architecture.md"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(REPO / rel, tmp_path / rel)
    assert docs.stale(tmp_path, _inventory()) == {}
    arch = tmp_path / "docs" / "architecture.md"
    arch.write_text(arch.read_text().replace("| `rate_hz` | double", "| `rate_hz` | integer", 1))
    assert list(docs.stale(tmp_path, _inventory())) == ["docs/architecture.md"]


@pytest.mark.slow
def test_readme_draws_every_role_with_all_its_nodes():
    text = (REPO / "README.md").read_text()
    inv = _inventory()
    for role in roles.ROLES:
        assert f"#### `hato up {role}`" in text, f"README has no graph of role {role}"
        section = text[text.index(f"#### `hato up {role}`"):]
        section = section[:section.index("```\n") + 4]
        nodes = inv["roles"].get(f"{role}:sim") or inv["roles"][f"{role}:hw"]
        for n in nodes:
            assert f'{n["name"]}["' in section, f"{n['name']} missing from the {role} graph"
    teleop = next(n for n in inv["roles"]["teleop:sim"] if n["name"] == "left_arm_ik_controller")
    assert topics.arm_joint_command("left") in teleop["publishers"]
    assert "left_arm_ik_controller -->|\"/left_arm/joint_command\"| sim_bridge" in text


def test_every_parameter_table_row_has_a_description():
    text = (REPO / "docs" / "architecture.md").read_text()
    section = text[text.index("<!-- BEGIN generated: parameters"):]
    rows = [r for r in section.splitlines() if r.startswith("| `")]
    assert len(rows) > 50
    assert all(r.rstrip(" |").split("|")[-1].strip() for r in rows)


def test_architecture_topic_table_is_the_generated_one():
    text = (REPO / "docs" / "architecture.md").read_text()
    assert topics.markdown_table() in text, (
        f"docs/architecture.md's topic table is stale: run `{docs.COMMAND}`")


def test_readme_quick_start_shows_make_demo_and_make_test_first():
    text = (REPO / "README.md").read_text()
    quick = text[text.index("## Quick start"):]
    assert quick.index("make demo") < quick.index("make test") < quick.index("##", 3)


def test_docs_link_to_files_that_exist():
    import re

    for rel in ("README.md", "docs/architecture.md", "docs/hardware.md", "docs/data.md"):
        path = REPO / rel
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", path.read_text()):
            if "://" not in target:
                assert (path.parent / target).exists(), f"{rel} links to missing {target}"
