"""Interactive waypoint correction (zero-G / Fig. 2.4) as a joint-space edit checked in pybullet.

The user grabs one waypoint of the robot's trajectory and moves it (on the robot in zero-G
mode, or with an interactive marker); the neighbouring waypoints follow with a smooth
falloff so the path does not kink, the start and the goal stay where they are. The edited
trajectory is a new trajectory: it is re-checked for collisions along every motion and its
features are recomputed from the pybullet geometry (``features``), so what the learner
receives is phi(x, ybar) of a trajectory the arm can actually execute.
"""

from __future__ import annotations

import numpy as np

from planners.manipulation.sampler import CHECK_STEP
from planners.manipulation.world import DOF, World

__all__ = ["CorrectionError", "correct_waypoint", "path_is_valid"]

#: Waypoints on each side of the moved one that follow it (cosine falloff).
FOLLOW = 4


class CorrectionError(ValueError):
    """The edit is not a trajectory the arm can execute (bad index or configuration, a joint
    limit, or a collision along the edited path)."""


def path_is_valid(world: World, joints: np.ndarray, step: float = CHECK_STEP, *,
                  segments: range | None = None) -> bool:
    """Every waypoint and every ``step`` (rad, L2) of the motion between two is collision-free
    (the same check the sampler's planner makes); ``segments``: only the motions starting at
    these waypoint indices (an edit leaves the others as they were checked)."""
    todo = range(len(joints) - 1) if segments is None else segments
    for i in todo:
        a, b = joints[i], joints[i + 1]
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        for t in np.linspace(0.0, 1.0, n + 1)[int(i != todo[0]):]:
            if not world.is_valid(a + t * (b - a)):
                return False
    return True


def correct_waypoint(world: World, joints: np.ndarray, index: int, q: np.ndarray, *,
                     follow: int = FOLLOW) -> np.ndarray:
    """``joints`` (waypoints x 7) with waypoint ``index`` moved to configuration ``q``; the
    ``follow`` waypoints on each side move by the same displacement scaled by a cosine
    falloff, the first and last waypoints never move. Raises :class:`CorrectionError`
    (what, and why) when the index or ``q`` is bad or the edited path collides."""
    path = np.asarray(joints, dtype=float)
    if path.ndim != 2 or path.shape[1] != DOF:
        raise CorrectionError(f"joints must be waypoints x {DOF}, got shape {path.shape}")
    if not 0 < index < len(path) - 1:
        raise CorrectionError(f"waypoint index {index} cannot be moved: use 1..{len(path) - 2}"
                              " (the start and the goal stay)")
    target = np.asarray(q, dtype=float)
    if target.shape != (DOF,) or not np.isfinite(target).all():
        raise CorrectionError(f"q must be {DOF} finite joint angles, got {target.tolist()}")
    outside = np.flatnonzero((target < world.lower - 1e-9) | (target > world.upper + 1e-9))
    if outside.size:
        j = int(outside[0])
        raise CorrectionError(f"q[{j}] = {target[j]:.3f} rad is outside joint {j}'s limits "
                              f"[{world.lower[j]:.3f}, {world.upper[j]:.3f}]")
    delta = target - path[index]
    out = path.copy()
    lo, hi = max(1, index - follow), min(len(path) - 1, index + follow + 1)
    for k in range(lo, hi):
        weight = 0.5 * (1.0 + np.cos(np.pi * abs(k - index) / (follow + 1)))
        out[k] = np.clip(path[k] + weight * delta, world.lower, world.upper)
    if not path_is_valid(world, out, segments=range(lo - 1, hi)):
        raise CorrectionError(f"moving waypoint {index} there puts the arm or the held object "
                              "in collision along the path")
    return out
