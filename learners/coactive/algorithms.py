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
           "Ranker", "TPP"]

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


class LinearModel:
    """Per-concept linear weights ``W`` (7 x 219) scoring ``phi @ (mask @ W)``."""

    name = "linear"

    def __init__(self, weights: np.ndarray | None = None) -> None:
        self.W = np.zeros((len(CONCEPTS), D)) if weights is None else np.array(weights, float)
        if self.W.shape != (len(CONCEPTS), D):
            raise ValueError(f"weights must have shape {(len(CONCEPTS), D)}, got {self.W.shape}")

    def scores(self, ctx: Context) -> np.ndarray:
        return ctx.phi @ (ctx.mask @ self.W)

    def rows(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Per concept: (w_O with shape (M, M, 4), w_E with shape (75,)), as published."""
        m = int(round((N_O / 4) ** 0.5))
        return {c: (self.W[i, :N_O].reshape(m, m, 4).copy(), self.W[i, N_O:].copy())
                for i, c in enumerate(CONCEPTS)}


def _feedback_phi(ctx: Context, fb: Feedback) -> np.ndarray | None:
    if fb.phi is not None:
        return np.asarray(fb.phi, dtype=float)
    if fb.index is not None:
        return ctx.phi[fb.index]
    return None


class TPP(LinearModel):
    """Algorithm 1, the Trajectory Preference Perceptron: ``w += phi(ybar) - phi(y)``."""

    name = "TPP"

    def update(self, ctx: Context, shown: int, feedback: Feedback) -> None:
        better = _feedback_phi(ctx, feedback)
        if better is None:
            return  # the user kept the top trajectory: no preference, no update
        self.W += np.outer(ctx.mask, better - ctx.phi[shown])


class MMPOnline(LinearModel):
    """Algorithm 2: every feedback is taken as an optimal demonstration; after each one a
    structural SVM (margin rescaled by the L2 distance of features) is retrained on all of
    them by subgradient descent on ``1/2 |w|^2 + C sum_i xi_i``."""

    name = "MMP-online"

    def __init__(self, C: float = 1.0, epochs: int = 60) -> None:
        super().__init__()
        self.C = C
        self.epochs = epochs
        self.examples: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    def update(self, ctx: Context, shown: int, feedback: Feedback) -> None:
        demo = _feedback_phi(ctx, feedback)
        if demo is None:
            demo = ctx.phi[shown]  # the user accepted the top: it is the demonstration
        expanded = ctx.expanded()
        demo_x = (ctx.mask[:, None] * demo[None, :]).ravel()
        loss = np.linalg.norm(ctx.phi - demo[None, :], axis=1)
        self.examples.append((expanded, demo_x, loss))
        self._train()

    def _train(self) -> None:
        w = self.W.ravel().copy()
        n = len(self.examples)
        for epoch in range(1, self.epochs + 1):
            grad = w.copy()
            for expanded, demo_x, loss in self.examples:
                aug = expanded @ w + loss
                j = int(np.argmax(aug))
                if aug[j] - demo_x @ w > 0:
                    grad += self.C * (expanded[j] - demo_x)
            w -= grad / (epoch + n)
        self.W = w.reshape(self.W.shape)


class OracleSVM(LinearModel):
    """SVM-rank on expert Likert labels (pairwise differences within a context, scikit-learn
    LinearSVC); it is trained once and does not learn from feedback on new tasks."""

    name = "Oracle-SVM"

    def __init__(self, C: float = 0.1, *, pairs_per_context: int = 80, seed: int = 0) -> None:
        super().__init__()
        self.C = C
        self.pairs_per_context = pairs_per_context
        self.seed = seed

    def fit(self, contexts: list[Context], labels: list[np.ndarray]) -> OracleSVM:
        from sklearn.svm import LinearSVC

        rng = np.random.default_rng(self.seed)
        rows, ys = [], []
        for ctx, lab in zip(contexts, labels, strict=True):
            x = ctx.expanded()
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
    """A planner with hand-coded preferences (keep liquids upright, fragile things low),
    shortest path otherwise; what it cannot express (heavy over fragile, sharp near a
    human) it leaves to geometry."""

    name = "Manual"

    def scores(self, ctx: Context) -> np.ndarray:
        s = -ctx.length.copy()
        attrs = set(ctx.obj.attributes)
        if "liquid" in attrs:
            s += 3.0 * ctx.phi_E[:, UPRIGHT].sum(axis=1)
        if "fragile" in attrs:
            s -= 2.0 * ctx.phi_E[:, LIFT].sum(axis=1)
        return s


class Geometric:
    """The task-independent planner: the shortest (BiRRT-like) path first."""

    name = "Geometric"

    def scores(self, ctx: Context) -> np.ndarray:
        return -ctx.length
