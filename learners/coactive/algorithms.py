"""The learners and baselines of section 2.6: TPP, MMP-online, Oracle-SVM, Manual, Geometric.

Every ranker scores the candidates of a context and returns their indices best first.
The online learners (TPP, MMP-online) then receive a ``Feedback`` (an index or a corrected
trajectory's features) and update; nothing else about the user reaches them. The linear
models are per attribute (docs/learners.md): ``s(x, y) = sum over a in A(o) + any_object
of w_a . phi(x, y)``, i.e. a linear model on ``Context.expanded()``, one row of ``W`` per
concept, which is what TPP publishes.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from learners.coactive.users import Feedback
from learners.coactive.world import CONCEPTS, LIFT, N_E, N_O, UPRIGHT, Context

__all__ = ["Geometric", "LinearModel", "MMPOnline", "Manual", "OnlineLearner", "OracleSVM",
           "Ranker", "TPP", "inverse_scale"]

D = N_O + N_E


class Ranker(Protocol):
    name: str

    def scores(self, ctx: Context) -> np.ndarray:
        """One score per candidate (higher is better)."""
        ...


class OnlineLearner(Ranker, Protocol):
    def update(self, ctx: Context, shown: int, feedback: Feedback) -> None:
        """Learn from the user's feedback on the top trajectory ``shown``."""
        ...


def ranking(ranker: Ranker, ctx: Context) -> np.ndarray:
    """Candidate indices, best first (ties broken by index: deterministic)."""
    s = ranker.scores(ctx)
    return np.lexsort((np.arange(ctx.n), -s))


def inverse_scale(scale: np.ndarray | None) -> np.ndarray:
    """1 / scale per feature (0 where the scale is infinite: a feature that never varied in
    training carries no weight); all ones without a scale."""
    if scale is None:
        return np.ones(D)
    s = np.asarray(scale, dtype=float)
    if s.shape != (D,) or np.isnan(s).any() or (s <= 0).any():
        raise ValueError(f"scale must be {D} positive numbers (inf allowed), got shape {s.shape}")
    return np.where(np.isfinite(s), 1.0 / s, 0.0)


class LinearModel:
    """Per-concept linear weights ``W`` (7 x 219) scoring ``(phi / scale) @ (mask @ W)``.

    ``scale`` (each feature's spread on *training* contexts, ``experiments.learner_scale``)
    standardizes the features the learner sees: raw pybullet features span five orders of
    magnitude (spectral powers ~1e-4, angles ~1), and a perceptron on raw features can only
    move the score along the widest ones (eq. A.2's ``C ||w*||`` term, docs/learners.md).
    ``rows()`` gives the weights back in raw feature units, which is what the planner scores.
    """

    name = "linear"

    def __init__(self, weights: np.ndarray | None = None, *, scale: np.ndarray | None = None
                 ) -> None:
        self.W = np.zeros((len(CONCEPTS), D)) if weights is None else np.array(weights, float)
        if self.W.shape != (len(CONCEPTS), D):
            raise ValueError(f"weights must have shape {(len(CONCEPTS), D)}, got {self.W.shape}")
        self.inv = inverse_scale(scale)

    def features(self, ctx: Context) -> np.ndarray:
        """(n, 219): the candidates' features as this learner sees them (standardized)."""
        return ctx.phi * self.inv

    def expanded(self, ctx: Context) -> np.ndarray:
        """(n, 7 * 219): ``outer(mask, features)`` per candidate."""
        return (ctx.mask[None, :, None] * self.features(ctx)[:, None, :]).reshape(ctx.n, -1)

    def scores(self, ctx: Context) -> np.ndarray:
        return self.features(ctx) @ (ctx.mask @ self.W)

    def raw_weights(self) -> np.ndarray:
        """(7, 219) weights on raw features: ``phi @ (mask @ raw) == scores``."""
        return self.W * self.inv[None, :]

    def rows(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Per concept: (w_O with shape (M, M, 4), w_E with shape (75,)) in raw feature
        units, as published."""
        m = int(round((N_O / 4) ** 0.5))
        raw = self.raw_weights()
        return {c: (raw[i, :N_O].reshape(m, m, 4).copy(), raw[i, N_O:].copy())
                for i, c in enumerate(CONCEPTS)}


def _feedback_phi(model: LinearModel, ctx: Context, fb: Feedback) -> np.ndarray | None:
    """The improved trajectory's features as ``model`` sees them (None: top kept)."""
    if fb.phi is not None:
        return np.asarray(fb.phi, dtype=float) * model.inv
    if fb.index is not None:
        return model.features(ctx)[fb.index]
    return None


class TPP(LinearModel):
    """Algorithm 1, the Trajectory Preference Perceptron: ``w += phi(ybar) - phi(y)``."""

    name = "TPP"

    def update(self, ctx: Context, shown: int, feedback: Feedback) -> None:
        better = _feedback_phi(self, ctx, feedback)
        if better is None:
            return  # the user kept the top trajectory: no preference, no update
        self.W += np.outer(ctx.mask, better - self.features(ctx)[shown])


class MMPOnline(LinearModel):
    """Algorithm 2: every feedback is taken as an optimal demonstration; after each one a
    structural SVM (margin rescaled by the L2 distance of features) is retrained on all of
    them by subgradient descent on ``1/2 |w|^2 + C sum_i xi_i``.

    No feedback (the user lets the robot execute the top) is no example: section 2.4's Step 2
    makes feedback an improvement on the top, and section 2.6.1 turns "each feedback" into a
    demonstration (docs/learners.md). ``accept_top=True`` is the other reading of Algorithm
    2, ``ybar_t = y_t``: the accepted top is added as a demonstration."""

    name = "MMP-online"

    def __init__(self, C: float = 1.0, epochs: int = 60, *, scale: np.ndarray | None = None,
                 accept_top: bool = False) -> None:
        super().__init__(scale=scale)
        self.C = C
        self.epochs = epochs
        self.accept_top = accept_top
        self.examples: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    def update(self, ctx: Context, shown: int, feedback: Feedback) -> None:
        phi = self.features(ctx)
        demo = _feedback_phi(self, ctx, feedback)
        if demo is None:
            if not self.accept_top:
                return  # no feedback: T is unchanged, and so is Train-SSVM(T)
            demo = phi[shown]  # accept_top: the accepted top is the demonstration
        expanded = self.expanded(ctx)
        demo_x = (ctx.mask[:, None] * demo[None, :]).ravel()
        loss = np.linalg.norm(phi - demo[None, :], axis=1)
        self.examples.append((expanded, demo_x, loss))
        self._train()

    def _train(self) -> None:
        """Batch subgradient descent, warm-started, ``epochs`` steps of size 1 / (t + n):
        every step takes each example's loss-augmented argmax under the same w."""
        w = self.W.ravel().copy()
        n = len(self.examples)
        k = max(len(loss) for _, _, loss in self.examples)
        cands = np.zeros((n, k, w.size))
        loss = np.full((n, k), -np.inf)  # padding never wins the argmax
        for i, (expanded, _, lo) in enumerate(self.examples):
            cands[i, :len(lo)] = expanded
            loss[i, :len(lo)] = lo
        demos = np.array([d for _, d, _ in self.examples])
        rows = np.arange(n)
        for epoch in range(1, self.epochs + 1):
            aug = cands @ w + loss
            j = np.argmax(aug, axis=1)
            hit = aug[rows, j] - demos @ w > 0
            grad = w + self.C * (cands[rows[hit], j[hit]] - demos[hit]).sum(axis=0)
            w -= grad / (epoch + n)
        self.W = w.reshape(self.W.shape)


class OracleSVM(LinearModel):
    """SVM-rank on expert Likert labels (pairwise differences within a context, scikit-learn
    LinearSVC); it is trained once and does not learn from feedback on new tasks."""

    name = "Oracle-SVM"

    def __init__(self, C: float = 0.1, *, pairs_per_context: int = 80, seed: int = 0,
                 scale: np.ndarray | None = None) -> None:
        super().__init__(scale=scale)
        self.C = C
        self.pairs_per_context = pairs_per_context
        self.seed = seed

    def fit(self, contexts: list[Context], labels: list[np.ndarray]) -> OracleSVM:
        from sklearn.svm import LinearSVC

        rng = np.random.default_rng(self.seed)
        rows, ys = [], []
        for ctx, lab in zip(contexts, labels, strict=True):
            x = self.expanded(ctx)
            pairs = [(i, j) for i in range(ctx.n) for j in range(ctx.n) if lab[i] > lab[j]]
            if len(pairs) > self.pairs_per_context:
                pick = rng.choice(len(pairs), self.pairs_per_context, replace=False)
                pairs = [pairs[k] for k in pick]
            for i, j in pairs:
                sign = 1 if rng.uniform() < 0.5 else -1  # both classes, no mirrored copies
                rows.append(sign * (x[i] - x[j]))
                ys.append(sign)
        if len(set(ys)) < 2:
            raise ValueError("Oracle-SVM needs pairs of trajectories with different labels")
        svm = LinearSVC(C=self.C, fit_intercept=False, dual=len(rows) <= len(rows[0]),
                        max_iter=20000)
        svm.fit(np.asarray(rows), np.asarray(ys))
        self.W = svm.coef_.reshape(self.W.shape)
        return self


class Manual:
    """A planner with hand-coded preferences (section 2.6.1: "keep a glass of water
    upright"), written from task knowledge only, never from the simulated users' weights:
    a liquid's deviation from upright stays within the spill limit the executor checks
    (``SPILL_TILT_DEG``), a fragile object is carried at most ``FRAGILE_LIFT`` above the
    surface below; the shortest candidate meeting them comes first, then the ones that
    violate them least. What it cannot express (heavy over fragile, sharp near a human) it
    leaves to geometry. (The earlier Manual scored ``3.0 x upright - 2.0 x lift - length``:
    the very coefficients of the users' shared structure, a leak of the hidden s*.)"""

    name = "Manual"
    FRAGILE_LIFT = 0.15  # metres above the surface below (pybullet world units)

    def scores(self, ctx: Context) -> np.ndarray:
        from planners.manipulation.execute import SPILL_TILT_DEG

        attrs = set(ctx.obj.attributes)
        excess = np.zeros(ctx.n)
        if "liquid" in attrs:
            limit = np.cos(np.radians(SPILL_TILT_DEG))
            excess += np.maximum(0.0, limit - ctx.phi_E[:, UPRIGHT].min(axis=1)) / limit
        if "fragile" in attrs:
            excess += np.maximum(0.0, ctx.phi_E[:, LIFT].max(axis=1) - self.FRAGILE_LIFT
                                 ) / self.FRAGILE_LIFT
        span = float(np.ptp(ctx.length)) + 1.0
        # lexicographic: (violation, length); a violator never outranks a compliant path
        return -ctx.length - np.where(excess > 0, span * (1.0 + excess), 0.0)


class Geometric:
    """The task-independent planner: the shortest (BiRRT-like) path first."""

    name = "Geometric"

    def scores(self, ctx: Context) -> np.ndarray:
        return -ctx.length
