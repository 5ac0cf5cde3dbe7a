"""The docs name what the code does: the topic table is the one in hato.topics, and the README
shows the two commands a new user runs first."""

from __future__ import annotations

from pathlib import Path

from hato import topics

REPO = Path(__file__).resolve().parents[1]


def test_architecture_topic_table_is_the_generated_one():
    text = (REPO / "docs" / "architecture.md").read_text()
    assert topics.markdown_table() in text, (
        "docs/architecture.md's topic table is stale: paste the output of `python -m hato.topics`"
    )


def test_readme_quick_start_shows_make_demo_and_make_test_first():
    text = (REPO / "README.md").read_text()
    quick = text[text.index("## Quick start"):]
    assert quick.index("make demo") < quick.index("make test") < quick.index("##", 3)
