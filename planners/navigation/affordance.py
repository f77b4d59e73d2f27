"""The planning affordances of chapter 3 (eqs. 3.1-3.5): per activity a cost over 2D points.

The equations live beside the planner that uses them (a planner never imports a learner,
docs/learners.md); ``learners.planit.model`` is the learner's name for the same model.

Each activity instance (a human-object pair of a scene) defines a local frame (Fig. 3.6): the
human's x axis points at the object (distance activities) or along the human's facing
(proximity activities); the object's x axis points back at the human. A waypoint's cost under
activity ``a`` is (eq. 3.2)

* distance activities: ``vM(angle_h; mu_h, kappa_h) * vM(angle_o; mu_o, kappa_o) *
  Beta(d; alpha, beta)`` with ``d`` the waypoint's projection on the human-object edge
  normalised by its length (eq. 3.4; zero off the edge, d outside [0, 1]);
* proximity activities: ``vM(angle_h; mu_h, kappa_h) * N(r; dist_mean, dist_std)`` with
  ``r`` the distance to the human.

A trajectory's cost is the product over its waypoints (eq. 3.1) of the activity-marginalised
waypoint cost ``sum_a eta_a Psi_a(t)`` (eq. 3.5), with a uniform background term (weight
``eta_0``) for waypoints that disturb no activity (labellers mark some of those bad too).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
from scipy.special import betaln, i0e

from planners.navigation.scene import ACTIVITIES, DISTANCE_ACTIVITIES, Activity, Scene

__all__ = ["Affordance", "AffordanceModel", "THETA_FIELDS", "activity_features", "canonical_heatmap",
           "vonmises_pdf"]

#: The order of an affordance's parameters in its published ``theta`` array.
THETA_FIELDS = ("mu_h", "kappa_h", "mu_o", "kappa_o", "alpha", "beta", "dist_mean",
                "dist_std", "eta")


def vonmises_pdf(theta: np.ndarray, mu: float, kappa: float) -> np.ndarray:
    """Eq. 3.3 on angles: ``exp(kappa cos(theta - mu)) / (2 pi I0(kappa))`` (stable form)."""
    return np.exp(kappa * (np.cos(theta - mu) - 1.0)) / (2.0 * math.pi * i0e(kappa))


def beta_pdf(d: np.ndarray, alpha: float, beta: float) -> np.ndarray:
    """Eq. 3.4: Beta density on [0, 1], zero outside (the waypoint is off the edge)."""
    inside = (d > 0.0) & (d < 1.0)
    dc = np.clip(d, 1e-9, 1 - 1e-9)
    logp = (alpha - 1) * np.log(dc) + (beta - 1) * np.log1p(-dc) - betaln(alpha, beta)
    return np.where(inside, np.exp(logp), 0.0)


@dataclass(frozen=True)
class Affordance:
    """The parameters of one activity's cost (eq. 3.2) and its prior weight ``eta``."""

    kind: str
    mu_h: float = 0.0
    kappa_h: float = 1.0
    mu_o: float = 0.0
    kappa_o: float = 1.0
    alpha: float = 2.0
    beta: float = 2.0
    dist_mean: float = 0.6
    dist_std: float = 0.4
    eta: float = 1.0

    @property
    def distance_class(self) -> bool:
        return self.kind in DISTANCE_ACTIVITIES

    def theta(self) -> np.ndarray:
        """The parameters as a float64 vector in :data:`THETA_FIELDS` order."""
        return np.array([getattr(self, f) for f in THETA_FIELDS], dtype=np.float64)

    def props(self) -> dict[str, Any]:
        """Named parameters for node props (what RQL shows and the planner reads)."""
        d = {k: round(float(v), 6) for k, v in asdict(self).items() if k != "kind"}
        return {"activity": self.kind,
                "class": "distance" if self.distance_class else "proximity", **d}

    @classmethod
    def from_props(cls, props: Mapping[str, Any], where: str = "affordance") -> Affordance:
        """Read :meth:`props` back; a missing or non-finite parameter is named."""
        kind = props.get("activity")
        if kind not in ACTIVITIES:
            raise ValueError(f"{where}: activity {kind!r} is not one of {list(ACTIVITIES)}")
        values: dict[str, float] = {}
        for f in THETA_FIELDS:
            v = props.get(f)
            if not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"{where}: parameter {f!r} must be a finite number, got {v!r}")
            values[f] = float(v)
        if min(values["kappa_h"], values["kappa_o"]) < 0 or min(
                values["alpha"], values["beta"], values["dist_std"]) <= 0 or values["eta"] < 0:
            raise ValueError(f"{where}: kappa must be >= 0, alpha, beta, dist_std > 0 and "
                             f"eta >= 0; got {values}")
        return cls(str(kind), **values)

    def density(self, f: Mapping[str, np.ndarray]) -> np.ndarray:
        """Psi_a (eq. 3.2) at points described by :func:`activity_features`."""
        ang = vonmises_pdf(f["angle_h"], self.mu_h, self.kappa_h)
        if self.distance_class:
            return ang * vonmises_pdf(f["angle_o"], self.mu_o, self.kappa_o) * \
                beta_pdf(f["d"], self.alpha, self.beta)
        r = f["r"]
        return ang * np.exp(-0.5 * ((r - self.dist_mean) / self.dist_std) ** 2) / (
            self.dist_std * math.sqrt(2 * math.pi))


def activity_features(scene: Scene, act: Activity, pts: np.ndarray) -> dict[str, np.ndarray]:
    """Points ``(n, 2)`` in the activity's local frames (Fig. 3.6): the angle at the human
    and at the object, the normalised edge projection ``d`` and the distance ``r``."""
    h, o = scene.human_xy(act), scene.object_xy(act)
    v = pts - h
    r = np.hypot(v[:, 0], v[:, 1])
    if act.kind in DISTANCE_ACTIVITIES:
        e = o - h
        d_ho = max(float(np.hypot(*e)), 1e-6)
        axis = math.atan2(e[1], e[0])
        w = pts - o
        angle_o = np.arctan2(w[:, 1], w[:, 0]) - (axis + math.pi)
        d = (v @ e) / d_ho**2
    else:
        axis = scene.humans[act.human].yaw
        angle_o = np.zeros(len(pts))
        d = np.zeros(len(pts))
    angle_h = np.arctan2(v[:, 1], v[:, 0]) - axis
    wrap = lambda a: (a + math.pi) % (2 * math.pi) - math.pi  # noqa: E731
    return {"angle_h": wrap(angle_h), "angle_o": wrap(angle_o), "d": d, "r": r}


@dataclass(frozen=True)
class AffordanceModel:
    """One affordance per activity kind plus the background weight ``eta_0`` (eq. 3.5)."""

    affordances: Mapping[str, Affordance]
    eta_0: float = 0.1

    def with_affordance(self, a: Affordance) -> AffordanceModel:
        return replace(self, affordances={**self.affordances, a.kind: a})

    def components(self, scene: Scene, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per component (background first, then each activity instance of the scene) the
        prior p(z_a | E) and the density at ``pts``: shapes (A+1,) and (A+1, n)."""
        area = scene.width * scene.height
        priors = [self.eta_0]
        dens = [np.full(len(pts), 1.0 / area)]
        for act in scene.activities:
            a = self.affordances.get(act.kind)
            if a is None:
                continue
            priors.append(a.eta)
            dens.append(a.density(activity_features(scene, act, pts)))
        p = np.asarray(priors, dtype=float)
        return p / p.sum(), np.vstack(dens)

    def waypoint_cost(self, scene: Scene, pts: np.ndarray) -> np.ndarray:
        """Eq. 3.5 inside the product: ``sum_a p(z_a|E) Psi_a(t)`` for each point."""
        p, dens = self.components(scene, pts)
        return p @ dens

    def log_cost(self, scene: Scene, pts: np.ndarray) -> float:
        """log Psi(T | E) of a trajectory's waypoints (eq. 3.1 as a sum of logs)."""
        return float(np.sum(np.log(self.waypoint_cost(scene, pts))))

    def activity_map(self, scene: Scene, resolution: float = 0.05) -> np.ndarray:
        """The planning affordance map (Fig. 3.14): activity cost on a grid over the room,
        rows along y; background excluded (it is flat)."""
        xs = np.arange(resolution / 2, scene.width, resolution)
        ys = np.arange(resolution / 2, scene.height, resolution)
        gx, gy = np.meshgrid(xs, ys)
        pts = np.column_stack([gx.ravel(), gy.ravel()])
        p, dens = self.components(scene, pts)
        return (p[1:] @ dens[1:]).reshape(gy.shape) if len(p) > 1 else np.zeros(gy.shape)


def canonical_heatmap(aff: Affordance, cells: int = 64, extent: float = 2.0) -> np.ndarray:
    """Fig. 3.5's view of one affordance: ``extent`` x ``extent`` m, the human at the centre
    facing +x and the object 1 m ahead; rows along y, float32 densities."""
    from planners.navigation.scene import ACTIVITY_OBJECT, Furniture, Human

    c = extent / 2
    other = ACTIVITY_OBJECT[aff.kind]
    humans = (Human(c, c, 0.0),) + ((Human(c + 1.0, c, math.pi),) if other == "human" else ())
    furniture = () if other == "human" else (Furniture(other, c + 1.0, c, math.pi / 2),)
    scene = Scene("canonical", "living_room", max(extent, 1.0), max(extent, 1.0), furniture,
                  humans, (Activity(aff.kind, 0, 1 if other == "human" else 0),))
    xs = (np.arange(cells) + 0.5) * extent / cells
    gx, gy = np.meshgrid(xs, xs)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    act = scene.activities[0]
    return aff.density(activity_features(scene, act, pts)).reshape(cells, cells).astype(
        np.float32)
