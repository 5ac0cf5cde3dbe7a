"""One task script per file: the phases a practised operator plays for each sim task.

A plan is a function ``(first observation, seeded rng) -> list[Phase]``; the phases' targets
are computed from what the operator sees when each phase starts (hato_teleop.scripted).
"""

from __future__ import annotations

from collections.abc import Callable

from hato_teleop.plans.block_stacking import plan_block_stacking
from hato_teleop.plans.slippery_handover import plan_slippery_handover
from hato_teleop.plans.steak_serving import plan_steak_serving
from hato_teleop.plans.wine_pouring import plan_wine_pouring

PLANS: dict[str, Callable[..., list]] = {
    "slippery_handover": plan_slippery_handover,
    "block_stacking": plan_block_stacking,
    "steak_serving": plan_steak_serving,
    "wine_pouring": plan_wine_pouring,
}

# The thumb models (hato.robot.ability_hand.THUMB_MODELS) each plan's grasps are tuned for. The
# earlier, shorter thumb cannot hold the wine bottle at all (bench/bottle_grasp.py).
THUMBS: dict[str, tuple[str, ...]] = {"slippery_handover": ("ability", "psyonic"),
                                      "block_stacking": ("ability", "psyonic"),
                                      "steak_serving": ("ability", "psyonic"),
                                      "wine_pouring": ("psyonic",)}


def check_thumb(task: str, thumb: str) -> None:
    """Refuse, naming the thumb to use, a thumb model the task's operator is not tuned for (the
    scripted quest_reader then stops at start with this message)."""
    tuned = THUMBS.get(task, (thumb,))
    if thumb not in tuned:
        raise ValueError(f"the {task} operator's grasps need --thumb {' or '.join(tuned)} "
                         f"(the sim's thumb parameter), not {thumb!r}")


# Simulated seconds a scripted episode may take before it counts as failed (the plan's nominal
# duration at the slowest pace, with room to spare).
EPISODE_TIME_S: dict[str, float] = {"steak_serving": 40.0, "wine_pouring": 36.0}
DEFAULT_EPISODE_TIME_S = 22.0


def episode_time(task: str) -> float:
    return EPISODE_TIME_S.get(task, DEFAULT_EPISODE_TIME_S)


__all__ = ["DEFAULT_EPISODE_TIME_S", "EPISODE_TIME_S", "PLANS", "THUMBS", "check_thumb",
           "episode_time"]
