"""Diverse candidate trajectories in joint space (section 2.5.3), planned with OMPL.

OMPL's RRT-Connect (and RRT with a random goal bias) searches the arm's 7-D joint space; a
pybullet validity checker (:meth:`World.is_valid`) rejects configurations where the arm or
the held object touches the table, an object, the human or a temporary obstacle. Diversity,
as the section describes: temporary obstacles in the scene and on waypoints of already
sampled candidates, and a randomly initialized goal-sample bias. Every candidate is resampled to ``N_WAYPOINTS``
waypoints equally spaced in joint space. Deterministic under a seed: OMPL's generator is
reseeded per candidate and planning stops after a fixed number of iterations, never on a
clock.
"""

from __future__ import annotations

import atexit
import gc
from dataclasses import dataclass

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from planners.manipulation.world import DOF, World

# engine.perf.gc_paused freezes the heap (gc.freeze) after bulk loads; frozen OMPL bindings
# are then never collected at exit, and nanobind prints a leak report of some 1,600 lines
# over the end of the process's output (pytest's summary included). Unfreezing at exit lets
# the interpreter free them as it would without the freeze.
atexit.register(gc.unfreeze)

#: Waypoints per trajectory (the features split it into thirds of 10).
N_WAYPOINTS = 30
#: Joint-space distance between two collision checks along a motion (rad, L2).
CHECK_STEP = 0.05
#: Planner iterations before the first candidate is given up (deterministic, unlike a
#: timeout), and before a diversity try is (RRT-Connect succeeds within ~10 or the way is
#: blocked; single-tree RRT gets 5 times as many).
MAX_ITERATIONS = 4000
DIVERSITY_ITERATIONS = 60


#: The search box: start and goal joint angles widened by this much (rad), within limits.
#: Without it RRT wanders the whole joint space and the held object flies a metre high.
JOINT_MARGIN = 0.6


class PlanningError(RuntimeError):
    """No candidate could be planned: the start or the goal is in collision, or the planner
    ran out of iterations."""


@dataclass(frozen=True)
class Candidate:
    """A sampled trajectory: ``joints`` (N_WAYPOINTS x 7) and how it was made."""

    joints: np.ndarray
    method: str


def resample(path: np.ndarray, n: int = N_WAYPOINTS) -> np.ndarray:
    """``n`` configurations equally spaced along a piecewise-linear joint path."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        return np.repeat(path[:1], n, axis=0)
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, path[:, j]) for j in range(path.shape[1])], axis=1)


def search_box(world: World) -> tuple[np.ndarray, np.ndarray]:
    """Joint bounds of the search: the box spanned by start and goal, widened by
    ``JOINT_MARGIN`` and clipped to the arm's limits."""
    lo = np.minimum(world.q_start, world.q_goal) - JOINT_MARGIN
    hi = np.maximum(world.q_start, world.q_goal) + JOINT_MARGIN
    return np.maximum(lo, world.lower), np.minimum(hi, world.upper)


def _plan_once(world: World, seed: int, *, goal_bias: float | None,
               max_iterations: int) -> np.ndarray | None:
    """One OMPL query from the world's start to its goal configuration: RRT-Connect, or RRT
    with ``goal_bias``."""
    ou.RNG.setSeed(seed)
    space = ob.RealVectorStateSpace(DOF)
    bounds = ob.RealVectorBounds(DOF)
    lo, hi = search_box(world)
    for j in range(DOF):
        bounds.setLow(j, float(lo[j]))
        bounds.setHigh(j, float(hi[j]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    setup.setStateValidityChecker(lambda s: world.is_valid([s[j] for j in range(DOF)]))
    si = setup.getSpaceInformation()
    si.setStateValidityCheckingResolution(CHECK_STEP / space.getMaximumExtent())
    start, goal = space.allocState(), space.allocState()
    for j in range(DOF):
        start[j] = float(world.q_start[j])
        goal[j] = float(world.q_goal[j])
    setup.setStartAndGoalStates(start, goal)
    if goal_bias is None:
        planner = og.RRTConnect(si)
    else:
        planner = og.RRT(si)
        planner.setGoalBias(goal_bias)
    setup.setPlanner(planner)
    left = [max_iterations]

    def stop() -> bool:
        left[0] -= 1
        return left[0] < 0

    if not setup.solve(ob.PlannerTerminationCondition(stop)) or \
            not setup.haveExactSolutionPath():
        return None
    path = setup.getSolutionPath()
    og.PathSimplifier(si).reduceVertices(path, 40)  # fixed steps: deterministic
    return np.array([[path.getState(i)[j] for j in range(DOF)]
                     for i in range(path.getStateCount())])


#: Diversity methods, cycled after a plain first candidate (section 2.5.3).
MODES = ("blocked-waypoints", "random-obstacles", "goal-bias")


def _add_obstacles(world: World, mode: str, earlier: list[Candidate],
                   rng: np.random.Generator) -> None:
    """Temporary spheres: on middle waypoints of up to two earlier candidates (held object's
    position there), or at random points of the box between start and goal."""
    if mode == "blocked-waypoints" and earlier:
        for prev in rng.choice(len(earlier), size=min(2, len(earlier)), replace=False):
            for k in rng.choice(np.arange(8, N_WAYPOINTS - 8), size=2, replace=False):
                world.set_config(earlier[prev].joints[k])
                _block(world, np.array(world.held_pose().pos), 0.06)
    elif mode == "random-obstacles":
        a, b = np.array(world.start_obj.pos), np.array(world.goal_obj.pos)
        for _ in range(2):
            p = a + rng.uniform(0.25, 0.75) * (b - a)
            p = p + np.array([0.0, rng.uniform(-0.15, 0.15), rng.uniform(0.08, 0.35)])
            _block(world, p, 0.07)


def _block(world: World, center: np.ndarray, radius: float) -> None:
    """Add a temporary sphere unless it would put the start or the goal in collision."""
    body = world.add_temporary_sphere(center, radius)
    if not (world.is_valid(world.q_start) and world.is_valid(world.q_goal)):
        world.remove_temporary(body)


def sample_candidates(world: World, n: int = 10, *, seed: int = 0,
                      max_iterations: int = MAX_ITERATIONS) -> list[Candidate]:
    """``n`` diverse, collision-free candidates for the world's task.

    Candidate 0 is plain RRT-Connect; the next cycle through :data:`MODES`: temporary
    spheres blocking the held object's positions at middle waypoints of earlier candidates,
    temporary spheres at random points between start and goal (both RRT-Connect), and RRT
    with a goal bias drawn uniformly from [0.05, 0.5]. Raises :class:`PlanningError` when the
    start or goal configuration is in collision or nothing could be planned.

    Cost: about ``n`` OMPL queries of a few hundred validity checks (~0.1 ms each).
    """
    if n < 1:
        raise ValueError(f"n must be at least 1, got {n}")
    for label, q in (("start", world.q_start), ("goal", world.q_goal)):
        if not world.is_valid(q):
            raise PlanningError(f"the {label} configuration of context seed "
                                f"{world.context.seed} is in collision; draw another context")
    rng = np.random.default_rng([seed, 7])
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)  # reseeding OMPL logs an error we do on purpose
    out: list[Candidate] = []
    try:
        for i in range(n * 3):
            if len(out) == n:
                break
            mode = "rrt-connect" if i == 0 else MODES[i % len(MODES)]
            bias = float(rng.uniform(0.05, 0.5)) if mode == "goal-bias" else None
            try:
                _add_obstacles(world, mode, out, rng)
                budget = max_iterations if i == 0 else min(
                    max_iterations, DIVERSITY_ITERATIONS * (5 if bias is not None else 1))
                path = _plan_once(world, int(rng.integers(1, 2**31 - 1)), goal_bias=bias,
                                  max_iterations=budget)
            finally:
                world.clear_temporary()
            if path is not None:
                out.append(Candidate(resample(path), mode))
    finally:
        ou.setLogLevel(level)
    if not out:
        raise PlanningError(f"no trajectory found for context seed {world.context.seed} in "
                            f"{max_iterations} iterations per try")
    return out
