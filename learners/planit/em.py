"""EM learning of the affordances from bad-labelled waypoints (eqs. 3.6-3.8).

E-step (eq. 3.7): the posterior that a bad waypoint arose from each activity of its scene
(or from the background). M-step: von Mises means in closed form (eq. 3.8), kappa by Sra's
approximation with one Newton step, the Gaussian distance term in closed form, Beta by
moment matching, and the activity priors ``eta`` from the responsibilities.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy.special import i0e, i1e

from learners.planit.model import Affordance, AffordanceModel, activity_features
from planners.navigation.scene import ACTIVITIES, Scene

__all__ = ["EMResult", "fit_em", "initial_model", "recovery_error", "sra_kappa"]

KAPPA_MAX = 50.0
#: Proximity activities are close by definition (eq. 3.2): their distance term's mean is
#: capped at ``dist_max`` (a setting chosen on inner folds, experiments.select_settings;
#: DIST_MAX is only the default) and its spread at STD_MAX.
DIST_MAX, STD_MAX = 0.8, 0.5


def sra_kappa(r_bar: float) -> float:
    """kappa of a 2D von Mises from the mean resultant length (Sra 2012, one Newton step)."""
    r = min(max(r_bar, 1e-6), 1 - 1e-6)
    k = r * (2.0 - r * r) / (1.0 - r * r)
    a = float(i1e(k) / i0e(k))
    denom = 1.0 - a * a - a / k
    if denom > 1e-9:
        k -= (a - r) / denom
    return float(min(max(k, 1e-3), KAPPA_MAX))


def initial_model(eta_0: float = 0.1) -> AffordanceModel:
    """Uninformed start: every activity flat-ish and centred ahead, equal priors."""
    return AffordanceModel({k: Affordance(k) for k in ACTIVITIES}, eta_0=eta_0)


@dataclass(frozen=True)
class EMResult:
    """The learned model, the log-likelihood per iteration and the data size."""

    model: AffordanceModel
    log_likelihood: tuple[float, ...]
    waypoints: int


def _vm_fit(angle: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    c, s = float(w @ np.cos(angle)), float(w @ np.sin(angle))
    total = float(w.sum())
    return math.atan2(s, c), sra_kappa(math.hypot(c, s) / total)


def fit_em(data: Iterable[tuple[Scene, np.ndarray]], *, eta_0: float = 0.1,
           iterations: int = 30, start: AffordanceModel | None = None,
           dist_max: float = DIST_MAX) -> EMResult:
    """Maximise eq. 3.6 over ``data`` (scene, bad waypoints (n, 2)) by EM; the proximity
    activities' distance mean stays within ``dist_max`` m."""
    batches = [(s, np.asarray(p, float)) for s, p in data if len(p)]
    if not batches:
        raise ValueError("fit_em: no bad-labelled waypoints to learn from (label some "
                         "trajectories as bad first)")
    if not dist_max > 0:
        raise ValueError(f"fit_em: dist_max must be > 0 m, got {dist_max!r}")
    model = start or initial_model(eta_0)
    feats = [[activity_features(s, a, p) for a in s.activities] for s, p in batches]
    # every instance's features pooled per activity kind once, in the order of resp below
    per_kind: dict[str, list[Mapping[str, np.ndarray]]] = {k: [] for k in ACTIVITIES}
    for (scene, _), fs in zip(batches, feats, strict=True):
        for act, f in zip(scene.activities, fs, strict=True):
            per_kind[act.kind].append(f)
    pooled = {kind: {k: np.concatenate([f[k] for f in fl]) for k in fl[0]}
              for kind, fl in per_kind.items() if fl}
    history: list[float] = []
    for _ in range(iterations):
        resp: dict[str, list[np.ndarray]] = {k: [] for k in ACTIVITIES}
        ll = 0.0
        for (scene, pts), fs in zip(batches, feats, strict=True):
            p, dens = _components(model, scene, fs, len(pts))
            joint = p[:, None] * dens
            tot = joint.sum(axis=0)
            ll += float(np.log(tot).sum())
            post = joint / tot
            for j, act in enumerate(scene.activities):
                resp[act.kind].append(post[j + 1])
        history.append(ll)
        model = _m_step(model, resp, pooled, dist_max)
    return EMResult(model, tuple(history), sum(len(p) for _, p in batches))


def _components(model: AffordanceModel, scene: Scene, feats: Sequence[Mapping[str, np.ndarray]],
                n: int) -> tuple[np.ndarray, np.ndarray]:
    """``model.components`` on features computed once per fit (EM's inner loop)."""
    priors = [model.eta_0] + [model.affordances[a.kind].eta for a in scene.activities]
    dens = [np.full(n, 1.0 / (scene.width * scene.height))] + [
        model.affordances[a.kind].density(f) for a, f in zip(scene.activities, feats,
                                                              strict=True)]
    p = np.asarray(priors, dtype=float)
    return p / p.sum(), np.vstack(dens)


def _m_step(model: AffordanceModel, resp: Mapping[str, Sequence[np.ndarray]],
            pooled: Mapping[str, Mapping[str, np.ndarray]], dist_max: float = DIST_MAX
            ) -> AffordanceModel:
    """``resp``: per kind, each instance's responsibilities; ``pooled``: their features."""
    affs = dict(model.affordances)
    mass: dict[str, float] = {}
    for kind, items in resp.items():
        if not items:
            continue
        w = np.concatenate(items)
        if w.sum() < 1e-6:
            continue
        f = pooled[kind]
        a = affs[kind]
        mu_h, k_h = _vm_fit(f["angle_h"], w)
        a = replace(a, mu_h=mu_h, kappa_h=k_h)
        if a.distance_class:
            mu_o, k_o = _vm_fit(f["angle_o"], w)
            on = (f["d"] > 0) & (f["d"] < 1)
            wd = w * on
            if wd.sum() > 1e-6:
                m = float(wd @ f["d"] / wd.sum())
                v = float(wd @ (f["d"] - m) ** 2 / wd.sum())
                c = max(m * (1 - m) / max(v, 1e-6) - 1.0, 0.5)
                a = replace(a, alpha=float(np.clip(m * c, 0.5, 50.0)),
                            beta=float(np.clip((1 - m) * c, 0.5, 50.0)))
            a = replace(a, mu_o=mu_o, kappa_o=k_o)
        else:
            m = float(w @ f["r"] / w.sum())
            sd = math.sqrt(float(w @ (f["r"] - m) ** 2 / w.sum()))
            a = replace(a, dist_mean=min(m, dist_max), dist_std=float(np.clip(sd, 0.05, STD_MAX)))
        affs[kind] = a
        mass[kind] = float(w.sum()) / len(items)  # responsibility per instance
    if mass:
        scale = float(np.mean(list(mass.values())))
        for kind, m in mass.items():
            affs[kind] = replace(affs[kind], eta=max(m / scale, 1e-3))
    return AffordanceModel(affs, model.eta_0)


def recovery_error(learned: AffordanceModel, truth: AffordanceModel,
                   kinds: Iterable[str] | None = None) -> dict[str, float]:
    """Mean errors against the simulator's truth: mu in radians, the others as |log ratio|
    (scale-free), over ``kinds`` (default: every activity of ``truth``)."""
    out: dict[str, list[float]] = {"mu": [], "kappa": [], "beta_params": [], "distance": []}
    for kind in kinds or truth.affordances:
        a, t = learned.affordances[kind], truth.affordances[kind]
        wrap = lambda x: abs((x + math.pi) % (2 * math.pi) - math.pi)  # noqa: E731
        out["mu"].append(wrap(a.mu_h - t.mu_h))
        out["kappa"].append(abs(math.log(max(a.kappa_h, 1e-3) / t.kappa_h)))
        if t.distance_class:
            out["mu"].append(wrap(a.mu_o - t.mu_o))
            out["kappa"].append(abs(math.log(max(a.kappa_o, 1e-3) / t.kappa_o)))
            out["beta_params"] += [abs(math.log(a.alpha / t.alpha)),
                                   abs(math.log(a.beta / t.beta))]
        else:
            out["distance"] += [abs(math.log(a.dist_mean / t.dist_mean)),
                                abs(math.log(a.dist_std / t.dist_std))]
    res = {k: float(np.mean(v)) for k, v in out.items() if v}
    res["mean"] = float(np.mean(list(res.values())))
    return res
