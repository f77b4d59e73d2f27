"""Simulated users with hidden score functions s*(x, y) = w* . phi(x, y) (section 2.4).

The weights live in a closure: a ``User`` object exposes no weights, only what a person
could give a robot: which trajectory they prefer (``feedback``), and, as an expert, Likert
labels 1-5 (``labels``, used for evaluation and by Oracle-SVM only). Learners never receive
a ``User``: the session (``learners.coactive.session``) passes them the feedback index or
the corrected trajectory's features, nothing else.

A population shares structure (what most people prefer: keep liquids upright, fragile
things low, sharp and hot things away from humans, heavy things off fragile ones) and
each user adds a personal perturbation. Feedback is noisy (a user perceives s* plus noise),
so it is alpha-informative in expectation with slack, as section 2.4 defines it: how a user
judges "better than the top" is the user's ``judgment`` (``JUDGMENTS``, docs/learners.md).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from learners.coactive.world import (
    ATTRIBUTES,
    CLEAR,
    CONCEPTS,
    LIFT,
    N_E,
    N_O,
    OSC_HIGH,
    UPRIGHT,
    Context,
)

__all__ = ["FEEDBACK_KINDS", "JUDGMENTS", "Feedback", "User", "feature_scale", "likert",
           "population"]

FEEDBACK_KINDS: tuple[str, ...] = (
    "click-one-to-replace-top", "click-one-from-5", "approximate-argmax", "waypoint-correction",
    "re-rank-or-zero-g",
)
#: How a user judges that a trajectory is better than the top (docs/learners.md, "User
#: models"). ``noisy`` (the default): by their perception of s* (s* plus Gaussian noise), as a
#: person who cannot read s* does, so a click or a correction is now and then truly worse
#: than the top: alpha-informative in expectation with slack xi_t (section 2.4).
#: ``truthful``: perception picks which one, but only truly better ones are ever given.
#: ``likert``: by the expert Likert labels 1-5 of the candidates (the paper's labelled
#: datasets): a higher label than the top's, equal labels are no improvement.
JUDGMENTS: tuple[str, ...] = ("noisy", "truthful", "likert")
#: How many of the top trajectories the re-rank screen shows (Fig. 2.1: the top three).
SHOWN = 3
D = N_O + N_E


def _o(p: str, q: str, k: int) -> int:
    """Index of phi_O[p, q, k] in the flat phi."""
    return (ATTRIBUTES.index(p) * len(ATTRIBUTES) + ATTRIBUTES.index(q)) * 4 + k


def shared_structure() -> np.ndarray:
    """(7, 219) the preferences most users share, one row per CONCEPTS entry."""
    w = np.zeros((len(CONCEPTS), D))
    row = {c: i for i, c in enumerate(CONCEPTS)}
    e = N_O  # offset of phi_E in phi
    base = w[row["any_object"]]
    base[[e + i for i in OSC_HIGH]] = -0.6          # smooth motion
    base[[e + i for i in CLEAR]] = 0.5              # keep clear of obstacles
    w[row["liquid"], [e + i for i in UPRIGHT]] = 3.0      # keep it upright
    w[row["liquid"], [e + i for i in OSC_HIGH]] = -1.5
    for p in ("electronic", "fragile"):
        w[row["liquid"], _o(p, "liquid", 3)] = -2.5       # never above electronics / glass
    w[row["fragile"], [e + i for i in LIFT]] = -2.0       # keep low, near the surface
    w[row["fragile"], [e + i for i in OSC_HIGH]] = -1.0
    w[row["heavy"], _o("fragile", "heavy", 3)] = -3.0     # not over fragile things
    w[row["heavy"], _o("electronic", "heavy", 3)] = -2.0
    w[row["heavy"], [e + i for i in LIFT]] = -1.0
    for q in ("sharp", "hot"):
        for k in range(3):
            w[row[q], _o("fragile", q, k)] = 1.5          # given a close pass, farther is better
        w[row[q], _o("fragile", q, 3)] = -2.0
        w[row[q], [e + i for i in CLEAR]] = 1.5
    w[row["hot"], [e + i for i in UPRIGHT]] = 1.0
    w[row["electronic"], [e + i for i in OSC_HIGH]] = -1.0
    return w


@dataclass(frozen=True)
class Feedback:
    """What a learner receives: the improved trajectory's index (re-rank) or, for a
    waypoint correction, its features (flat phi); ``None`` index means 'top is fine'."""

    kind: str
    index: int | None
    phi: np.ndarray | None = None


class User:
    """A user whose s* the learner cannot read: only feedback and expert labels come out."""

    __slots__ = ("name", "_score", "_rng", "_norm", "_seed", "noise", "judgment")

    def __init__(self, name: str, weights: np.ndarray, *, noise: float = 0.3,
                 seed: int = 0, task_specific: float = 0.0,
                 feature_scale: np.ndarray | None = None, judgment: str = "noisy",
                 unexplained: float = 0.0) -> None:
        if judgment not in JUDGMENTS:
            raise ValueError(f"unknown judgment {judgment!r} for user {name!r}: use one of "
                             f"{', '.join(JUDGMENTS)}")
        unit = np.ones(weights.shape[1]) if feature_scale is None else np.asarray(
            feature_scale, dtype=float)
        w = np.array(weights, dtype=float, copy=True)
        scale = task_specific * float(np.abs(w).max() or 1.0) / 4
        w = w / unit[None, :]  # preferences in units of each feature's spread
        w.setflags(write=False)
        extra: dict[str, np.ndarray] = {}

        def specific(key: str) -> np.ndarray:
            """A preference about this object or place that its attributes do not explain
            (drawn once per key, deterministically)."""
            if key not in extra:
                r = np.random.default_rng([seed, *key.encode()])
                extra[key] = r.normal(0.0, scale, w.shape[1]) * (r.uniform(0, 1, w.shape[1])
                                                                 < 0.2) / unit
            return extra[key]

        def score(ctx: Context, phi: np.ndarray | None = None) -> np.ndarray:
            feats = ctx.phi if phi is None else np.atleast_2d(phi)
            wx = ctx.mask @ w
            if scale:
                wx = wx + specific("object:" + ctx.obj.name) + 0.5 * specific(
                    "environment:" + ctx.environment)
            s = feats @ wx
            if unexplained:  # a taste for the trajectory itself, the same at every showing
                spread = float(np.std(ctx.phi @ wx)) or 1.0
                s = s + unexplained * spread * np.array([_taste(seed, f) for f in feats])
            return s

        def norm(scale: np.ndarray | None) -> float:
            if scale is None:
                return float(np.linalg.norm(w))
            sc = np.asarray(scale, dtype=float)
            return float(np.linalg.norm(w * np.where(np.isfinite(sc), sc, 0.0)))

        self.name = name
        self._norm: Callable[[np.ndarray | None], float] = norm
        self._score: Callable[..., np.ndarray] = score
        self._rng = np.random.default_rng(seed)
        self._seed = int(seed)
        self.noise = noise
        self.judgment = judgment

    def __repr__(self) -> str:
        return f"User({self.name!r})"

    def fork(self, key: tuple[int, ...] | int) -> User:
        """The same user (same hidden s*, same labels) with a fresh noise stream seeded
        from the user's seed and ``key`` only: common random numbers, so every learner
        given ``user.fork(key)`` meets the same perceptions whichever learner ran before."""
        parts = (key,) if isinstance(key, int) else tuple(key)
        if not parts or any(not isinstance(k, int) or k < 0 for k in parts):
            raise ValueError(f"User.fork key must be non-negative integers, got {key!r}: "
                             "e.g. (class index, task index)")
        twin = object.__new__(User)
        for slot in User.__slots__:
            object.__setattr__(twin, slot, getattr(self, slot))
        twin._rng = np.random.default_rng([self._seed, *parts])
        return twin

    # -- what a person can give ------------------------------------------------------------
    def feedback(self, ctx: Context, ranking: np.ndarray, kind: str) -> Feedback:
        """Feedback of ``kind`` on the robot's ``ranking`` (indices, best first)."""
        true = self._score(ctx)
        perceived = true + self._rng.normal(0.0, self.noise * self._spread(ctx), ctx.n)
        top = int(ranking[0])
        # Step 2 of section 2.4: feedback *indicates* s*(ybar) > s*(y); whether it is true
        # depends on the judgment. noisy: the user goes by what they perceive, and a
        # perceived improvement may be truly worse (the slack xi_t of section 2.4); truthful:
        # noise only picks which truly better one; likert: the expert's grades decide.
        if self.judgment == "likert":
            perceived = likert(true).astype(float)
            better = perceived > perceived[top]
        elif self.judgment == "truthful":
            better = true > true[top]
        else:
            better = perceived > perceived[top]
        if kind == "click-one-to-replace-top":
            for i in ranking[1:]:
                if better[i] and perceived[i] > perceived[top]:
                    return Feedback(kind, int(i))
            return Feedback(kind, None)
        if kind == "click-one-from-5":
            shown = ranking[:5]
            best = int(shown[np.argmax(perceived[shown])])
            return Feedback(kind, best if better[best] else None)
        if kind == "approximate-argmax":
            shown = self._rng.choice(ctx.n, size=min(5, ctx.n), replace=False)
            best = int(shown[np.argmax(perceived[shown])])
            return Feedback(kind, None if best == top else best)
        if kind == "waypoint-correction":
            return self._correction(ctx, kind, true, perceived, better, top)
        if kind == "re-rank-or-zero-g":
            # section 2.3.2: the user re-ranks when one of the top three shown is better;
            # zero-G "for avoiding local maxima where the top trajectories in the ranked
            # list are all bad but ordered correctly": else one waypoint of the top moved
            for i in ranking[1:SHOWN]:
                if better[i] and perceived[i] > perceived[top]:
                    return Feedback(kind, int(i))
            return self._correction(ctx, kind, true, perceived, better, top)
        raise ValueError(f"unknown feedback kind {kind!r}: use one of {', '.join(FEEDBACK_KINDS)}")

    def _correction(self, ctx: Context, kind: str, true: np.ndarray, perceived: np.ndarray,
                    better: np.ndarray, top: int) -> Feedback:
        """Moving one waypoint improves the trajectory part of the way towards what the
        user has in mind (the best better candidate they perceive), never all the way."""
        if not better.any():
            return Feedback(kind, None)
        target = int(np.argmax(np.where(better, perceived, -np.inf)))
        step = float(np.clip(self._rng.normal(0.45, 0.15), 0.1, 0.9))
        if ctx.correct is None:  # no trajectories to edit: the edit in feature space
            phi = ctx.phi[top] + step * (ctx.phi[target] - ctx.phi[top])
            return Feedback(kind, None, phi)
        # a real joint-space edit: of the waypoints tried, the one the user perceives
        # best, if it improves on the top as the user judges (noisy: perceived better;
        # truthful: truly better; likert: a higher grade), else no feedback
        options = ctx.correct(top, target, step)
        if not options:
            return Feedback(kind, None)
        s_opt = self._score(ctx, np.array(options))
        seen = s_opt + self._rng.normal(0.0, self.noise * self._spread(ctx), len(options))
        if self.judgment == "likert":  # graded on the context's own scale
            seen = likert(s_opt, reference=true).astype(float)
        best = int(np.argmax(seen))
        worse = (s_opt[best] <= true[top] if self.judgment == "truthful"
                 else seen[best] <= perceived[top])
        if worse:
            return Feedback(kind, None)
        return Feedback(kind, None, np.asarray(options[best], dtype=float))

    def labels(self, ctx: Context) -> np.ndarray:
        """Expert Likert labels 1-5 of every candidate (evaluation and Oracle-SVM only)."""
        return likert(self._score(ctx))

    # -- for the regret analysis (scores of what was shown; never given to a learner) ------
    def regret_terms(self, ctx: Context, shown: int, fb: Feedback) -> tuple[float, float, float]:
        """(s*(y*) - s*(y_t), s*(ybar_t) - s*(y_t), ||phi||max): the terms of eq. A.1 / A.2."""
        s = self._score(ctx)
        if fb.phi is not None:
            s_bar = float(self._score(ctx, fb.phi)[0])
        else:
            s_bar = float(s[fb.index if fb.index is not None else shown])
        return float(s.max() - s[shown]), s_bar - float(s[shown]), float(
            np.linalg.norm(ctx.expanded(), axis=1).max())

    def weight_norm(self, scale: np.ndarray | None = None) -> float:
        """||w*|| (for the bound of eq. A.2 only), in the coordinates of a learner that
        standardizes features by ``scale`` (``phi / scale``: w* becomes ``w* * scale``)."""
        return self._norm(scale)

    def _spread(self, ctx: Context) -> float:
        return float(np.std(self._score(ctx))) or 1.0


def _taste(seed: int, phi: np.ndarray) -> float:
    """A standard normal drawn from the trajectory's features (the same trajectory, the same
    draw): what a user likes about it that no linear function of phi explains."""
    digest = hashlib.blake2b(np.round(np.asarray(phi, float), 9).tobytes(), digest_size=8)
    return float(np.random.default_rng([seed, int.from_bytes(digest.digest(), "little")])
                 .standard_normal())


def likert(scores: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
    """Likert 1-5 from scores within one context (z-score thresholds: few 5s, many 1-2s);
    ``reference``: the context's candidates' scores, to grade other trajectories (an edit)
    on the same scale."""
    ref = scores if reference is None else np.asarray(reference, dtype=float)
    z = (scores - ref.mean()) / (ref.std() or 1.0)
    return 1 + np.searchsorted(np.array([-0.3, 0.5, 1.2, 1.8]), z, side="right")


def feature_scale(contexts: list[Context]) -> np.ndarray:
    """Spread (standard deviation) of every feature over the candidates of ``contexts``;
    a feature that never varies gets an infinite scale (no user cares about it)."""
    phi = np.concatenate([c.phi for c in contexts])
    std = phi.std(axis=0)
    return np.where(std > 1e-9, std, np.inf)


def population(n_users: int, *, seed: int = 0, personal: float = 0.35, noise: float = 0.3,
               task_specific: float = 3.0, scale: np.ndarray | None = None,
               judgment: str = "noisy", unexplained: float = 0.0) -> list[User]:
    """``n_users`` users: the shared structure plus a personal perturbation each, and
    preferences specific to objects and environments (``task_specific``: their scale
    relative to the shared weights; what attributes alone cannot transfer to a new task).
    ``scale`` (``feature_scale`` of the world's contexts) expresses the preferences in units
    of each feature's spread, so they mean the same on worlds with other feature units.
    ``judgment``: how they judge "better than the top" (``JUDGMENTS``). ``unexplained``
    (0 by default: s* = w* . phi exactly, as the issue asks) adds a taste for each
    trajectory that no linear model in phi can learn, of that size relative to the linear
    score's spread in the context: the realizability probe of bench/coactive_why.py."""
    rng = np.random.default_rng(seed)
    shared = shared_structure()
    top = np.abs(shared).max()
    users = []
    for u in range(n_users):
        perturb = rng.normal(0.0, personal * top / 4, shared.shape)
        perturb *= rng.uniform(0, 1, shared.shape) < 0.25  # sparse personal quirks
        users.append(User(f"user{u}", shared + perturb, noise=noise, seed=seed * 1000 + u,
                          task_specific=task_specific, feature_scale=scale,
                          judgment=judgment, unexplained=unexplained))
    return users
