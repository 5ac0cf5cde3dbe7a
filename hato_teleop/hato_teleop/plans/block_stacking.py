"""block_stacking: two flat hands squeeze the red+blue pile and set it on the yellow block."""

from __future__ import annotations

import numpy as np

from hato import rig
from hato.robot import ability_hand
from hato_teleop.scripted import (
    ArmAction,
    OperatorObservation,
    Phase,
    Target,
    grasp_in_hand,
    hand_frame,
    position,
)


def _squeeze_pose(side: str, center: np.ndarray, half_width: float, gap: float) -> np.ndarray:
    """Grasp pose with the fingers down and the palm facing ``center`` from the arm's side, the
    palm ``gap`` away from the object's side face; the palm centre sits at ``center``'s height."""
    sgn = 1.0 if side == "left" else -1.0  # the left hand works from +x
    hand = hand_frame([0.0, 0.0, -1.0], [-sgn, 0.0, 0.0], np.zeros(3))
    palm_half, palm_mid = ability_hand.PALM_HALF[1], ability_hand.PALM_Z0 + ability_hand.PALM_HALF[2]
    hand[:3, 3] = (center + np.array([sgn * (half_width + gap), 0.0, 0.0])
                   - hand[:3, 1] * palm_half - hand[:3, 2] * palm_mid)
    return hand @ grasp_in_hand()


def plan_block_stacking(obs: OperatorObservation, rng: np.random.Generator) -> list[Phase]:
    """Both hands squeeze the red+blue pile between the fingers of two flat hands (fingers
    down, palms facing), lift it, carry it over the yellow block, set it down, open, back off."""
    from hato_sim.tasks import BlockStacking

    h = BlockStacking.HALF
    reach_down = 0.075 + rng.uniform(-0.005, 0.005)  # palm centre above the pile's middle
    squeeze = 0.008 + rng.uniform(0.0, 0.003)
    gap = 0.06 + rng.uniform(-0.01, 0.01)
    lift = 0.12 + rng.uniform(-0.01, 0.02)
    grip = float(rng.uniform(0.15, 0.25))

    def at_pile(dz: float, g: float) -> dict[str, ArmAction]:
        def make(side: str) -> Target:
            def f(o: OperatorObservation) -> np.ndarray:
                c = position(o.objects["red_block"]) + [0.0, 0.0, h + reach_down + dz]
                return _squeeze_pose(side, c, h, g)
            return f
        return {s: ArmAction(make(s), correct=g > 0 and dz > 0.05) for s in rig.SIDES}

    def at_target(dz: float, g: float) -> dict[str, ArmAction]:
        def make(side: str) -> Target:
            def f(o: OperatorObservation) -> np.ndarray:
                c = position(o.objects["yellow_block"]) + [0.0, 0.0, 3 * h + reach_down + dz]
                return _squeeze_pose(side, c, h, g)
            return f
        return {s: ArmAction(make(s), correct=False) for s in rig.SIDES}

    def with_hand(acts: dict[str, ArmAction], grip_to: float | None) -> dict[str, ArmAction]:
        for a in acts.values():
            a.grip = grip_to
            a.thumb = (0.3, 0.0)
        return acts

    return [
        Phase("reach", 2.0, with_hand(at_pile(lift, gap), 0.0)),
        Phase("lower", 1.0, at_pile(0.0, gap), settle=0.1),
        Phase("squeeze", 0.8, at_pile(0.0, -squeeze), settle=0.1),
        Phase("grip", 0.3, with_hand(at_pile(0.0, -squeeze), grip)),
        Phase("lift", 1.5, at_pile(lift, -squeeze)),
        Phase("carry", 2.0, at_target(0.06, -squeeze)),
        Phase("set_down", 1.0, at_target(0.004, -squeeze), settle=0.2),
        Phase("release", 0.8, with_hand(at_target(0.004, 0.05), 0.0)),
        Phase("back_off", 1.0, at_target(0.15, 0.05), settle=1.0),
    ]
