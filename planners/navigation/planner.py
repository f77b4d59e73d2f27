"""The navigation planner of section 6.7 with PlanIt affordances fetched through RQL.

It asks a running server (``api.client.RoboBrainClient``) for the Parameters node of every
activity in the scene (``activity -SpatiallyDistributedAs-> planit.<activity>@...``), reads
the named parameters from the node props (the layout docs/planit.md gives, as the original
PlanIt feeds' ``nodeProps``), builds the planning affordance map (Fig. 3.14) and finds the
cheapest path on an 8-connected grid with networkx's A*. A step's weight is its length times
the eq. 3.5 waypoint cost relative to open space, so a path pays for every activity it
disturbs. The outcome (clearance from every human) goes back as robot feedback on each
Parameters node used.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import networkx as nx
import numpy as np

from api.client import RoboBrainClient
from planners.navigation.affordance import Affordance, AffordanceModel
from planners.navigation.scene import Scene

__all__ = ["PROGRAM", "MissingKnowledge", "NavigationPlanner", "NavPlan", "PlannerError",
           "draw_room", "render"]

#: One RQL program for every activity of the scene, bound as ``$activities``.
PROGRAM = """\
affordances a := fetch ({handle: a}) -> ['SpatiallyDistributedAs'] -> (v:Parameters)
map(λa → affordances a) $activities
"""
ROBOT_RADIUS = 0.2
#: Centre distance to a human the grid keeps free (robot radius plus a human's).
HUMAN_KEEP_OUT = ROBOT_RADIUS + 0.15
#: The clearance from a human below which an executed path counts as a failure (the
#: intimate zone of proxemics: the human has to step aside).
SAFE_CLEARANCE = 0.45


class PlannerError(RuntimeError):
    """The scene or the knowledge the planner got cannot be used."""


class MissingKnowledge(PlannerError):
    """RoboBrain has no affordance parameters for any activity of the scene."""


@dataclass
class NavPlan:
    """A planned path (waypoints (n, 2)), its cost, the Parameters used and the outcome."""

    scene: Scene
    path: np.ndarray
    cost: float
    used: dict[str, str]
    missing: list[str]
    model: AffordanceModel
    timings_ms: dict[str, float]
    outcome: str | None = None
    feedback: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"scene": self.scene.name, "waypoints": len(self.path),
                "length_m": round(float(np.sum(np.hypot(*np.diff(self.path, axis=0).T))), 3),
                "cost": round(self.cost, 3), "parameters": self.used, "missing": self.missing,
                "outcome": self.outcome, "feedback": self.feedback,
                "timings_ms": {k: round(v, 1) for k, v in self.timings_ms.items()}}


def _nodes(value: Any) -> list[dict[str, Any]]:
    if isinstance(value, list):
        return [n for x in value for n in _nodes(x)]
    return [value] if isinstance(value, dict) and value.get("kind") == "node" else []


class NavigationPlanner:
    """Plans among humans with affordances retrieved from a RoboBrain server."""

    def __init__(self, client: RoboBrainClient, *, resolution: float = 0.1) -> None:
        if not 0.02 <= resolution <= 0.5:
            raise PlannerError(f"resolution must be 0.02..0.5 m, got {resolution}")
        self.client = client
        self.resolution = resolution

    def retrieve(self, scene: Scene) -> tuple[AffordanceModel, dict[str, str], list[str]]:
        """The affordance of each activity in the scene: per activity the most believed,
        then newest, Parameters node; activities without one are listed as missing."""
        kinds = scene.activity_kinds()
        answer = self.client.query(PROGRAM, params={"activities": kinds})
        if answer.truncated:
            raise PlannerError(f"RoboBrain truncated the affordance answer ({answer.reason}); "
                               "ask for a larger limit")
        affs: dict[str, Affordance] = {}
        used: dict[str, str] = {}
        eta_0 = 0.1
        for kind, nodes in zip(kinds, answer.value, strict=True):
            best = None
            for node in _nodes(nodes):
                props = node.get("props") or {}
                key = (node.get("belief", 0.0), props.get("trained_at", 0.0))
                if best is None or key > best[0]:
                    best = (key, node)
            if best is None:
                continue
            node = best[1]
            props = node.get("props") or {}
            try:
                affs[kind] = Affordance.from_props(props.get("affordance") or {},
                                                   where=f"parameters {node['handle']}")
            except ValueError as exc:
                raise PlannerError(str(exc)) from None
            used[kind] = node["handle"]
            eta_0 = float(props.get("eta_0", eta_0))
        missing = [k for k in kinds if k not in affs]
        if not affs:
            raise MissingKnowledge(f"RoboBrain has no affordances for {kinds} (edge "
                                   "SpatiallyDistributedAs); publish some, e.g. `robobrain "
                                   "learn planit --publish`")
        return AffordanceModel(affs, eta_0), used, missing

    def plan(self, scene: Scene, start: tuple[float, float], goal: tuple[float, float],
             model: AffordanceModel | None = None, *, snap_m: float | None = None) -> NavPlan:
        """The cheapest path from ``start`` to ``goal`` under the retrieved affordances;
        each end moves to the nearest free cell within ``snap_m`` (default 3 cells)."""
        t0 = time.perf_counter()
        used: dict[str, str] = {}
        missing: list[str] = []
        if model is None:
            model, used, missing = self.retrieve(scene)
        t1 = time.perf_counter()
        res = self.resolution
        xs = np.arange(res / 2, scene.width, res)
        ys = np.arange(res / 2, scene.height, res)
        gx, gy = np.meshgrid(xs, ys)
        pts = np.column_stack([gx.ravel(), gy.ravel()])
        free = np.ones(len(pts), dtype=bool)
        for f in scene.furniture:
            if f.name != "door":
                free &= ~f.contains(pts[:, 0], pts[:, 1], margin=ROBOT_RADIUS)
        for h in scene.humans:
            free &= np.hypot(pts[:, 0] - h.x, pts[:, 1] - h.y) > HUMAN_KEEP_OUT
        p, dens = model.components(scene, pts)
        ratio = (p @ dens) / (p[0] * dens[0])  # eq. 3.5 cost relative to open space
        shape = gy.shape
        graph = nx.Graph()
        idx = np.arange(len(pts)).reshape(shape)
        for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
            j0, j1 = max(0, -dj), shape[1] - max(0, dj)
            a = idx[:shape[0] - di, j0:j1]
            b = idx[di:, j0 + dj:j1 + dj]
            a, b = a.ravel(), b.ravel()
            ok = free[a] & free[b]
            step = res * math.hypot(di, dj)
            w = step * 0.5 * (ratio[a] + ratio[b])
            graph.add_weighted_edges_from(zip(a[ok].tolist(), b[ok].tolist(), w[ok].tolist(),
                                              strict=True))
        snap = 3 * res if snap_m is None else snap_m
        s, g = self._snap(pts, free, start, "start", snap), self._snap(pts, free, goal, "goal",
                                                                       snap)
        heuristic = lambda u, v: float(np.hypot(*(pts[u] - pts[v])))  # noqa: E731
        try:
            nodes = nx.astar_path(graph, s, g, heuristic=heuristic, weight="weight")
        except (nx.NetworkXNoPath, nx.NodeNotFound):
            raise PlannerError(f"no collision-free path from {start} to {goal} in "
                               f"{scene.name!r}") from None
        path = pts[nodes]
        cost = float(nx.path_weight(graph, nodes, weight="weight"))
        t2 = time.perf_counter()
        return NavPlan(scene, path, cost, used, missing, model,
                       {"retrieve": (t1 - t0) * 1e3, "plan": (t2 - t1) * 1e3})

    def _snap(self, pts: np.ndarray, free: np.ndarray, xy: tuple[float, float], what: str,
              snap: float) -> int:
        d = np.hypot(pts[:, 0] - xy[0], pts[:, 1] - xy[1])
        d[~free] = np.inf
        i = int(np.argmin(d))
        if not math.isfinite(d[i]) or d[i] > snap:
            raise PlannerError(f"{what} {xy} is not in free space (inside furniture, next to "
                               "a human or outside the room); pick another point")
        return i

    def act(self, plan: NavPlan) -> NavPlan:
        """Execute (check clearance from every human) and post the outcome as robot
        feedback on every Parameters node the plan used."""
        clear = min((float(np.min(np.hypot(*(plan.path - [h.x, h.y]).T)))
                     for h in plan.scene.humans), default=math.inf)
        plan.outcome = "success" if clear >= SAFE_CLEARANCE else "failure"
        for handle in plan.used.values():
            written = self.client.feedback(verdict=plan.outcome, node=handle,
                                           user="planners.navigation")
            if written.node is not None:
                plan.feedback[handle] = written.node.belief
        return plan


def draw_room(ax: Any, scene: Scene) -> None:
    """Furniture outlines with names and humans with their facing, in white, on ``ax``
    (the planner's PNG and the PlanIt labelling images draw rooms the same way)."""
    from matplotlib.patches import Rectangle

    for f in scene.furniture:
        hw, hd = f.half
        c, si = math.cos(f.yaw), math.sin(f.yaw)
        corner = (f.x - c * hw + si * hd, f.y - si * hw - c * hd)
        ax.add_patch(Rectangle(corner, 2 * hw, 2 * hd, angle=math.degrees(f.yaw),
                               fill=False, edgecolor="white"))
        ax.text(f.x, f.y, f.name, color="white", ha="center", va="center", fontsize=7)
    for h in scene.humans:
        ax.plot(h.x, h.y, "wo")
        ax.arrow(h.x, h.y, 0.3 * math.cos(h.yaw), 0.3 * math.sin(h.yaw), color="white",
                 head_width=0.08)


def render(plan: NavPlan, path: Any) -> None:
    """The path over the planning affordance map (Fig. 3.14) as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = plan.scene
    heat = plan.model.activity_map(s, 0.05)
    fig, ax = plt.subplots(figsize=(6, 6 * s.height / s.width))
    ax.imshow(heat, origin="lower", extent=(0, s.width, 0, s.height), cmap="jet")
    draw_room(ax, s)
    ax.plot(plan.path[:, 0], plan.path[:, 1], "w-", lw=2)
    ax.set_title(f"{s.name}: {plan.outcome or 'planned'}")
    fig.savefig(path, dpi=90)
    plt.close(fig)
