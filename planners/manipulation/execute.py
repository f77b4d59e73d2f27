"""Executing a trajectory in the pybullet world and judging the outcome (section 6.7's loop).

The replay is kinematic and finer than the plan (``SUBSTEPS`` configurations per segment).
The outcome uses the objects' true attributes (the catalog), never what the planner was
told, so wrong knowledge shows up as failures:

- collision: the arm or the held object touches the table, an object or the human, or the
  arm touches itself (or the held object its upper arm);
- spill: a liquid container tilted more than ``SPILL_TILT_DEG`` from upright;
- danger: a sharp object came closer than ``HUMAN_SAFE_DISTANCE`` to the human.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planners.manipulation.catalog import CATALOG, HUMAN
from planners.manipulation.features import z_axis
from planners.manipulation.world import World

SUBSTEPS = 4
SPILL_TILT_DEG = 30.0
HUMAN_SAFE_DISTANCE = 0.25


@dataclass(frozen=True)
class Outcome:
    """What happened: ``success``, and if not, ``reason`` in words; measured extremes."""

    success: bool
    reason: str
    max_tilt_deg: float
    min_human_distance: float | None

    @property
    def verdict(self) -> str:
        """The robot feedback verdict for the parameters used (``POST /feedback``)."""
        return "success" if self.success else "failure"


def _touching(world: World) -> str | None:
    names = {b: n for n, b in world.bodies.items()} | {world.table: "table"}
    for body, name in names.items():
        if world.closest(world.held, body, 0.0) is not None:
            return name
    return None


def execute(world: World, joints: np.ndarray, *, spill_tilt_deg: float = SPILL_TILT_DEG,
            human_safe_distance: float = HUMAN_SAFE_DISTANCE) -> Outcome:
    """Replay ``joints`` (waypoints x 7) in ``world`` and judge it (see the module doc)."""
    held = CATALOG[world.context.held]
    liquid, sharp = "liquid" in held.attributes, "sharp" in held.attributes
    human = world.bodies.get(HUMAN.name)
    path = np.asarray(joints, dtype=float)
    fine = [path[0]] + [a + (b - a) * t for a, b in zip(path[:-1], path[1:], strict=True)
                        for t in np.linspace(0, 1, SUBSTEPS + 1)[1:]]
    max_tilt, min_human = 0.0, math.inf
    failure = ""
    for q in fine:
        if not world.is_valid(q):
            pair = world.self_collision()
            what = (f"itself (arm links {pair[0]} and {pair[1]})" if pair is not None
                    else _touching(world) or "an object (arm)")
            failure = failure or f"collision with {what}"
        pose = world.held_pose()
        tilt = math.degrees(math.acos(float(np.clip(z_axis(pose.orn)[2], -1.0, 1.0))))
        max_tilt = max(max_tilt, tilt)
        if liquid and tilt > spill_tilt_deg:
            failure = failure or (f"spill: the {held.name} tilted {tilt:.0f}° > "
                                  f"{spill_tilt_deg:.0f}°")
        if human is not None:
            hit = world.closest(world.held, human, 2.0)
            d = hit[0] if hit is not None else 2.0
            min_human = min(min_human, d)
            if sharp and d < human_safe_distance:
                failure = failure or (f"danger: the sharp {held.name} passed {d:.2f} m from "
                                      f"the human (< {human_safe_distance} m)")
    return Outcome(not failure, failure or "ok", round(max_tilt, 2),
                   round(min_human, 3) if human is not None else None)
