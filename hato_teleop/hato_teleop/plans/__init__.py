"""One task script per file: the phases a practised operator plays for each sim task.

A plan is a function ``(first observation, seeded rng) -> list[Phase]``; the phases' targets
are computed from what the operator sees when each phase starts (hato_teleop.scripted).
"""

from __future__ import annotations

from collections.abc import Callable

from hato_teleop.plans.block_stacking import plan_block_stacking
from hato_teleop.plans.slippery_handover import plan_slippery_handover
from hato_teleop.plans.steak_serving import plan_steak_serving

PLANS: dict[str, Callable[..., list]] = {
    "slippery_handover": plan_slippery_handover,
    "block_stacking": plan_block_stacking,
    "steak_serving": plan_steak_serving,
}

# Simulated seconds a scripted episode may take before it counts as failed (the plan's nominal
# duration at the slowest pace, with room to spare).
EPISODE_TIME_S: dict[str, float] = {"steak_serving": 40.0}
DEFAULT_EPISODE_TIME_S = 22.0


def episode_time(task: str) -> float:
    return EPISODE_TIME_S.get(task, DEFAULT_EPISODE_TIME_S)


__all__ = ["DEFAULT_EPISODE_TIME_S", "EPISODE_TIME_S", "PLANS", "episode_time"]
