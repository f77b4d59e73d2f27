"""A simulated PlanIt crowd: trajectories in each scene, labelled bad / neutral / good.

The crowd has hidden ground-truth affordances (``TRUE_MODEL``, never given to a learner): a
segment is bad when its worst waypoint's true activity cost is high, good when low. Each
labeller adds noise; a share of them are careless and label at random. As on the PlanIt
site, a labeller marks segments of a trajectory, not the reason (the activity) for a label.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from learners.planit.model import Affordance, AffordanceModel
from planners.navigation.scene import Scene

__all__ = ["LABEL_SCORES", "TRUE_MODEL", "Crowd", "Labelled", "Trajectory", "sample_trajectories"]

#: The chapter's scores of the three labels.
LABEL_SCORES = {"bad": 1, "neutral": 3, "good": 5}
_PI = math.pi
#: The crowd's hidden preferences (the simulator's truth; learners never read it).
TRUE_MODEL = AffordanceModel({
    "walking": Affordance("walking", 0.0, 6.0, 0.0, 2.0, 1.2, 2.5, eta=1.0),
    "watching": Affordance("watching", 0.0, 4.0, 0.0, 4.0, 1.4, 2.5, eta=1.5),
    "interacting": Affordance("interacting", 0.0, 5.0, 0.0, 5.0, 2.5, 2.5, eta=1.2),
    "dancing": Affordance("dancing", 0.0, 2.5, 0.0, 2.5, 1.6, 1.6, eta=1.0),
    "reaching": Affordance("reaching", _PI, 1.5, dist_mean=0.5, dist_std=0.25, eta=0.8),
    "sitting": Affordance("sitting", 0.0, 2.0, dist_mean=0.5, dist_std=0.25, eta=0.8),
    "working": Affordance("working", _PI, 3.0, dist_mean=0.45, dist_std=0.2, eta=1.0),
    "relaxing": Affordance("relaxing", 0.0, 1.0, dist_mean=0.9, dist_std=0.35, eta=0.6),
}, eta_0=0.05)


@dataclass(frozen=True)
class Trajectory:
    """A navigation trajectory in one scene: waypoints (n, 2), 0.1 m apart."""

    scene: str
    index: int
    points: np.ndarray


@dataclass(frozen=True)
class Labelled:
    """One labeller's labels of a trajectory's segments (``segments`` index ranges)."""

    trajectory: Trajectory
    labeller: int
    segments: tuple[tuple[int, int], ...]
    labels: tuple[str, ...]

    @property
    def score(self) -> int:
        """The ground-truth score: the minimum label score (one bad part makes it bad)."""
        return min(LABEL_SCORES[lab] for lab in self.labels)

    def bad_points(self) -> np.ndarray:
        """The waypoints of the segments labelled bad (the learner's data, eq. 3.6)."""
        parts = [self.trajectory.points[a:b] for (a, b), lab in
                 zip(self.segments, self.labels, strict=True) if lab == "bad"]
        return np.vstack(parts) if parts else np.zeros((0, 2))


def _blocked(scene: Scene, pts: np.ndarray) -> bool:
    px, py = pts[:, 0], pts[:, 1]
    if ((px < 0.15) | (px > scene.width - 0.15) | (py < 0.15) | (py > scene.height - 0.15)).any():
        return True
    for f in scene.furniture:
        if f.name != "door" and f.contains(px, py, margin=0.15).any():
            return True
    return any((np.hypot(px - h.x, py - h.y) < 0.3).any() for h in scene.humans)


def sample_trajectories(scene: Scene, n: int, seed: int, step: float = 0.1
                        ) -> list[Trajectory]:
    """``n`` collision-free polylines across the room through 0-2 random via points."""
    rng = np.random.default_rng([seed, sum(map(ord, scene.name))])
    out: list[Trajectory] = []
    for _ in range(200 * n):
        if len(out) >= n:
            break
        side = rng.integers(2)
        ends = [np.array([0.3, rng.uniform(0.3, scene.height - 0.3)]),
                np.array([scene.width - 0.3, rng.uniform(0.3, scene.height - 0.3)])]
        if side:
            ends = [np.array([rng.uniform(0.3, scene.width - 0.3), 0.3]),
                    np.array([rng.uniform(0.3, scene.width - 0.3), scene.height - 0.3])]
        vias = [np.array([rng.uniform(0.5, scene.width - 0.5), rng.uniform(0.5, scene.height - 0.5)])
                for _ in range(int(rng.integers(3)))]
        corners = [ends[0], *vias, ends[1]]
        pts = [corners[0]]
        for a, b in zip(corners, corners[1:], strict=False):
            k = max(1, int(np.linalg.norm(b - a) / step))
            pts += [a + (b - a) * (i / k) for i in range(1, k + 1)]
        arr = np.asarray(pts)
        if not _blocked(scene, arr):
            out.append(Trajectory(scene.name, len(out), arr))
    return out


class Crowd:
    """Labellers with hidden preferences: ``careless`` of them label at random."""

    def __init__(self, n_labellers: int = 20, careless: float = 0.2, noise: float = 0.3,
                 seed: int = 0, truth: AffordanceModel = TRUE_MODEL,
                 bad_above: float = 0.15, good_below: float = 0.02) -> None:
        if not 0.0 <= careless <= 1.0 or n_labellers < 1:
            raise ValueError(f"crowd: need n_labellers >= 1 and careless in [0, 1], got "
                             f"{n_labellers}, {careless}")
        rng = np.random.default_rng([seed, 11])
        self.careless = rng.random(n_labellers) < careless
        self.noise = noise
        self.truth = truth
        self.bad_above, self.good_below = bad_above, good_below
        self.seed = seed

    def label(self, scene: Scene, traj: Trajectory, segments: int = 5) -> Labelled:
        """One random labeller's labels of ``segments`` equal parts of ``traj``."""
        rng = np.random.default_rng([self.seed, traj.index, sum(map(ord, scene.name))])
        who = int(rng.integers(len(self.careless)))
        n = len(traj.points)
        cuts = np.linspace(0, n, min(segments, n) + 1).astype(int)
        segs = tuple((int(a), int(b)) for a, b in zip(cuts, cuts[1:], strict=False) if b > a)
        p, dens = self.truth.components(scene, traj.points)
        activity = p[1:] @ dens[1:] if len(p) > 1 else np.zeros(n)
        labels = []
        for a, b in segs:
            if self.careless[who]:
                labels.append(str(rng.choice(list(LABEL_SCORES))))
                continue
            worst = float(activity[a:b].max()) * float(np.exp(rng.normal(0.0, self.noise)))
            labels.append("bad" if worst > self.bad_above else
                          "good" if worst < self.good_below else "neutral")
        return Labelled(traj, who, segs, tuple(labels))
