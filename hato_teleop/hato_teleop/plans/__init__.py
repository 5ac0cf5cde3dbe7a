"""One task script per file: the phases a practised operator plays for each sim task.

A plan is a function ``(first observation, seeded rng) -> list[Phase]``; the phases' targets
are computed from what the operator sees when each phase starts (hato_teleop.scripted).
"""

from __future__ import annotations

from collections.abc import Callable

from hato_teleop.plans.block_stacking import plan_block_stacking
from hato_teleop.plans.slippery_handover import plan_slippery_handover

PLANS: dict[str, Callable[..., list]] = {
    "slippery_handover": plan_slippery_handover,
    "block_stacking": plan_block_stacking,
}

__all__ = ["PLANS"]
