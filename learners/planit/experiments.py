"""Table 3.1's protocol: baselines, misclassification rate and nDCG, within- and cross-env.

Data: scenes, crowd-labelled trajectories per scene (one labeller each, as on PlanIt). Every
method gives each trajectory a cost (lower is better); metrics compare costs within a test
scene against the crowd's scores. "Ours" is EM on the bad-labelled waypoints of the training
scenes only; its two settings (the background weight ``eta_0`` and the proximity distance cap
``dist_max``) are chosen by k-fold cross-validation over those training scenes only
(:func:`select_settings`), from grids fixed in advance, so no test scene takes part.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from learners.planit.crowd import Crowd, Labelled, sample_trajectories
from learners.planit.em import DIST_MAX, fit_em
from learners.planit.model import AffordanceModel
from planners.navigation.scene import DISTANCE_ACTIVITIES, Scene

__all__ = ["BASELINES", "DIST_MAX_GRID", "ETA_0_GRID", "INNER_FOLDS", "Labelled", "PUBLISHED",
           "Scored", "Selection", "TPPBaseline", "hic", "label_dataset", "learn",
           "misclassification", "ndcg", "resample", "run_table", "select_settings",
           "tpp_features"]

Cost = Callable[[Scene, np.ndarray], float]
#: Table 3.1 (misclassification rate, standard error) of the dissertation.
PUBLISHED = {
    "Chance": ((.52, None), (.48, None)), "MCP": ((.46, .04), (.42, .06)),
    "MCC": ((.44, .03), (.42, .06)), "HIC": ((.30, .04), (.23, .06)),
    "HICMCC": ((.32, .04), (.29, .05)), "TPP": ((.33, .03), (.34, .05)),
    "Ours within-env": ((.32, .05), (.19, .03)), "Ours cross-env": ((.27, .04), (.17, .05)),
}
#: The settings' grids, log-spaced and fixed before any run; the nested selection picks from
#: them on inner folds of the training scenes (a test fold never takes part).
ETA_0_GRID = (0.01, 0.05, 0.2, 1.0, 5.0)
DIST_MAX_GRID = (0.5, 0.8, 1.2, 2.0)
INNER_FOLDS = 3


def _obstacles(scene: Scene) -> np.ndarray:
    return np.array([[f.x, f.y] for f in scene.furniture] + [[h.x, h.y] for h in scene.humans])


def _nearest(scene: Scene, pts: np.ndarray) -> np.ndarray:
    obs = _obstacles(scene)
    return np.min(np.hypot(pts[:, None, 0] - obs[None, :, 0], pts[:, None, 1] - obs[None, :, 1]),
                  axis=1)


def mcp(scene: Scene, pts: np.ndarray) -> float:
    """Maximum clearance (Sisbot et al.): negated RMS distance to the nearest object."""
    return -float(np.sqrt(np.mean(_nearest(scene, pts) ** 2)))


def mcc(scene: Scene, pts: np.ndarray) -> float:
    """Metropolis criterion costmap (Mainprice et al.): mean of exp(-c) within 1 m."""
    c = _nearest(scene, pts)
    return float(np.mean(np.where(c < 1.0, np.exp(-c), 0.0)))


def hic(scene: Scene, pts: np.ndarray) -> float:
    """Human interference count: entries into hand-designed interference zones (within
    0.4 m of a human-object edge of a distance activity, 0.7 m of a close-proximity human)."""
    inside = np.zeros(len(pts), dtype=bool)
    for act in scene.activities:
        h, o = scene.human_xy(act), scene.object_xy(act)
        if act.kind in DISTANCE_ACTIVITIES:
            e = o - h
            t = np.clip(((pts - h) @ e) / max(float(e @ e), 1e-9), 0.0, 1.0)
            d = np.hypot(*(pts - (h + t[:, None] * e)).T)
            inside |= d < 0.4
        else:
            inside |= np.hypot(*(pts - h).T) < 0.7
    return float(np.sum(inside[1:] & ~inside[:-1]) + inside[0])


def hicmcc(scene: Scene, pts: np.ndarray) -> float:
    """HIC scaled by MCC."""
    return hic(scene, pts) * mcc(scene, pts)


BASELINES: dict[str, Cost] = {"MCP": mcp, "MCC": mcc, "HIC": hic, "HICMCC": hicmcc}
#: Distance bins (m) of the TPP features.
_BINS = (0.5, 1.0, 1.5, 2.0)


def tpp_features(scene: Scene, pts: np.ndarray) -> np.ndarray:
    """Chapter-2-style trajectory features for the TPP baseline: histograms of the distance
    to the nearest human and to the nearest object, the share of waypoints near a distance
    activity's edge by position along it, and ahead of / behind a close-proximity human."""
    hs = np.array([[h.x, h.y] for h in scene.humans]) if scene.humans else np.zeros((0, 2))
    near_h = np.min(np.hypot(pts[:, None, 0] - hs[None, :, 0], pts[:, None, 1] - hs[None, :, 1]),
                    axis=1) if len(hs) else np.full(len(pts), 9.0)
    near_o = _nearest(scene, pts)
    hist = lambda d: np.bincount(np.digitize(d, _BINS), minlength=len(_BINS) + 1) / len(d)  # noqa: E731
    edge = np.zeros(3)
    prox = np.zeros(2)
    for act in scene.activities:
        h, o = scene.human_xy(act), scene.object_xy(act)
        if act.kind in DISTANCE_ACTIVITIES:
            e = o - h
            t = ((pts - h) @ e) / max(float(e @ e), 1e-9)
            d = np.hypot(*(pts - (h + np.clip(t, 0, 1)[:, None] * e)).T)
            on = (d < 0.5) & (t > 0) & (t < 1)
            edge += np.bincount(np.minimum((t[on] * 3).astype(int), 2), minlength=3) / len(pts)
        else:
            yaw = scene.humans[act.human].yaw
            v = pts - h
            close = np.hypot(*v.T) < 1.0
            ahead = (v @ np.array([math.cos(yaw), math.sin(yaw)])) > 0
            prox += [float(np.mean(close & ahead)), float(np.mean(close & ~ahead))]
    return np.concatenate([hist(near_h), hist(near_o), edge, prox, [1.0]])


class TPPBaseline:
    """The Trajectory Preference Perceptron (Alg. 1 of ch. 2, ``w += phi(ybar) - phi(y)``)
    on :func:`tpp_features`, from coactive feedback in a few training rooms: the robot shows
    its best candidate, the simulated user answers with one the crowd scored better."""

    def __init__(self, rooms: Sequence[Scene], labels: Mapping[str, Sequence[Labelled]], *,
                 rounds: int = 3, seed: int = 0) -> None:
        rng = np.random.default_rng([seed, 5])
        self.w = np.zeros(len(_BINS) * 2 + 2 + 3 + 2 + 1)
        for s in rooms:
            labs = labels[s.name]
            phis = np.array([tpp_features(s, resample(lab.trajectory.points)) for lab in labs])
            scores = np.array([lab.score for lab in labs])
            for _ in range(rounds):
                shown = int(np.argmax(phis @ self.w + 1e-9 * rng.random(len(labs))))
                better = np.flatnonzero(scores > scores[shown])
                if len(better):
                    self.w += phis[int(rng.choice(better))] - phis[shown]

    def cost(self, scene: Scene, pts: np.ndarray) -> float:
        """Lower is better: the negated learned score."""
        return -float(self.w @ tpp_features(scene, pts))


def label_dataset(scenes: Sequence[Scene], per_scene: int, crowd: Crowd, seed: int
                  ) -> dict[str, list[Labelled]]:
    """``per_scene`` trajectories per scene, each labelled by one random labeller."""
    return {s.name: [crowd.label(s, t) for t in sample_trajectories(s, per_scene, seed)]
            for s in scenes}


def learn(scenes: Sequence[Scene], labels: Mapping[str, Sequence[Labelled]], eta_0: float,
          iterations: int = 25, dist_max: float = DIST_MAX) -> AffordanceModel:
    """EM on the bad waypoints of ``scenes`` (eq. 3.6)."""
    data = [(s, np.vstack([lab.bad_points() for lab in labels[s.name]])) for s in scenes]
    return fit_em(data, eta_0=eta_0, iterations=iterations, dist_max=dist_max).model


def resample(pts: np.ndarray, k: int = 40) -> np.ndarray:
    idx = np.linspace(0, len(pts) - 1, k).round().astype(int)
    return pts[idx]


def misclassification(costs: Sequence[float], scores: Sequence[int]) -> float | None:
    """Share of better-scored trajectories given a higher cost (ties count half), averaged
    over the trajectories that have better ones; None when all scores are equal."""
    c, s = np.asarray(costs, float), np.asarray(scores)
    rates = []
    for i in range(len(c)):
        better = s > s[i]
        if better.any():
            rates.append(float(np.mean((c[better] > c[i]) + 0.5 * (c[better] == c[i]))))
    return float(np.mean(rates)) if rates else None


def ndcg(costs: Sequence[float], scores: Sequence[int], k: int) -> float | None:
    """nDCG@k of the ranking by ascending cost, gains the crowd's scores."""
    c, s = np.asarray(costs, float), np.asarray(scores, float)
    if len(c) < 2 or s.max() == s.min():
        return None
    disc = 1.0 / np.log2(np.arange(2, min(k, len(c)) + 2))
    dcg = float(s[np.argsort(c, kind="stable")][:k] @ disc)
    ideal = float(np.sort(s)[::-1][:k] @ disc)
    return dcg / ideal


@dataclass(frozen=True)
class Scored:
    """Per method: per-test-scene misclassification and nDCG@1 / @3."""

    miscls: dict[str, list[float]]
    ndcg1: dict[str, list[float]]
    ndcg3: dict[str, list[float]]
    chosen: list[Selection] = field(default_factory=list)


def _score(methods: dict[str, Cost | None], test: Sequence[Scene], labels: Mapping[str, Sequence[Labelled]],
           out: Scored, rng: np.random.Generator) -> None:
    for s in test:
        labs = labels[s.name]
        scores = [lab.score for lab in labs]
        for name, cost in methods.items():
            if cost is None:
                costs = list(rng.random(len(labs)))
            else:
                costs = [cost(s, resample(lab.trajectory.points)) for lab in labs]
            for metric, value in ((out.miscls, misclassification(costs, scores)),
                                  (out.ndcg1, ndcg(costs, scores, 1)),
                                  (out.ndcg3, ndcg(costs, scores, 3))):
                if value is not None:
                    metric.setdefault(name, []).append(value)


@dataclass(frozen=True)
class Selection:
    """The settings chosen on inner folds and their mean inner-validation misclassification."""

    eta_0: float
    dist_max: float
    inner_miscls: float


def select_settings(train: Sequence[Scene], labels: Mapping[str, Sequence[Labelled]], *,
                    folds: int = INNER_FOLDS, iterations: int = 25,
                    eta_0_grid: Sequence[float] = ETA_0_GRID,
                    dist_max_grid: Sequence[float] = DIST_MAX_GRID) -> Selection:
    """Nested model selection: the (eta_0, dist_max) with the lowest mean misclassification
    over ``folds`` interleaved folds of the training scenes; reads no other scene's labels.

    Cost: ``folds x |grids|`` EM fits on about (folds-1)/folds of ``train``.
    """
    if len(train) < 2:
        raise ValueError(f"select_settings: need at least 2 training scenes, got {len(train)}")
    k = max(2, min(folds, len(train)))
    splits = [([s for j, s in enumerate(train) if j % k != f], train[f::k]) for f in range(k)]
    best = Selection(eta_0_grid[0], dist_max_grid[0], math.inf)
    stacked = {s.name: (np.vstack([resample(lab.trajectory.points) for lab in labels[s.name]]),
                        [lab.score for lab in labels[s.name]]) for s in train}
    for dist_max in dist_max_grid:
        for eta_0 in eta_0_grid:
            rates: list[float] = []
            for fit, val in splits:
                model = learn(fit, labels, eta_0, iterations, dist_max)
                for s in val:
                    pts, scores = stacked[s.name]
                    # every trajectory's resampled waypoints in one call: eq. 3.1 per row
                    costs = np.log(model.waypoint_cost(s, pts)).reshape(len(scores), -1)
                    r = misclassification(list(costs.sum(axis=1)), scores)
                    if r is not None:
                        rates.append(r)
            rate = float(np.mean(rates)) if rates else 1.0
            if rate < best.inner_miscls:
                best = Selection(eta_0, dist_max, rate)
    return best


def run_table(scenes: Sequence[Scene], labels: Mapping[str, Sequence[Labelled]], *,
              folds: int = 5, seed: int = 0, inner_folds: int = INNER_FOLDS
              ) -> dict[str, dict[str, Scored]]:
    """Per room kind, per setting ('within': ``folds``-fold over the rooms of that kind;
    'cross': train on the other kind, test on every room of this kind), every method's
    scores on the test scenes; the learned model's settings come from
    :func:`select_settings` on each training set (``Scored.chosen``)."""
    rng = np.random.default_rng([seed, 7])
    out: dict[str, dict[str, Scored]] = {}
    kinds = sorted({s.kind for s in scenes})

    def fold(train: Sequence[Scene], test: Sequence[Scene], into: Scored, tpp_seed: int) -> None:
        sel = select_settings(train, labels, folds=inner_folds)
        model = learn(train, labels, sel.eta_0, dist_max=sel.dist_max)
        tpp = TPPBaseline(train[:max(1, len(train) // 4)], labels, seed=tpp_seed)
        base: dict[str, Cost | None] = {"Chance": None, **BASELINES}  # None: random costs
        _score({**base, "TPP": tpp.cost, "Ours": model.log_cost}, test, labels, into, rng)
        into.chosen.append(sel)

    for kind in kinds:
        mine = [s for s in scenes if s.kind == kind]
        other = [s for s in scenes if s.kind != kind]
        within = Scored({}, {}, {})
        order = [mine[i] for i in rng.permutation(len(mine))]
        for f in range(folds):
            test = order[f::folds]
            train = [s for s in order if s not in test]
            if test and len(train) >= 2:
                fold(train, test, within, seed + f)
        cross = Scored({}, {}, {})
        if len(other) >= 2:
            fold(other, mine, cross, seed + folds)
        out[kind] = {"within": within, "cross": cross}
    return out
