"""Fixtures of the data tests: the shared type store and synthetic episode bags."""

from __future__ import annotations

from pathlib import Path

import pytest

from hato.data import synthetic
from hato.data.typestore import get_typestore


@pytest.fixture(scope="session")
def typestore():
    return get_typestore()


@pytest.fixture
def make_episode(tmp_path: Path, typestore):
    """Write a synthetic episode bag under tmp_path/bags and return its directory."""
    counter = {"n": 0}

    def make(name: str | None = None, **spec) -> Path:
        counter["n"] += 1
        path = tmp_path / "bags" / (name or f"ep{counter['n']:03d}")
        synthetic.write_episode(path, typestore, synthetic.SynthSpec(**spec))
        return path

    return make
