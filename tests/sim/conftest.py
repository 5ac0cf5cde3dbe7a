"""Fixtures of the sim tests: one simulator per task, reset before each use."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="module")
def stacking_sim():
    from hato_sim.sim import Sim

    sim = Sim("block_stacking", 0, camera_height=120, camera_width=160)
    yield sim
    sim.close()
