"""The chapter's non-RNN baselines behind the RNNs' interface (section 4.9.2).

Every anticipator has ``fit(X, y)`` on (augmented) training sequences and
``predict_steps(X) -> (N, T, C)``: the maneuver probabilities after each observed step, so
one evaluation (Algorithm 3, ``learners.anticipation.evaluate``) serves them all. SVM and
random forest see the flattened, left zero-padded context up to the step; the HMMs score
the observed prefix under one Gaussian HMM per maneuver (hmmlearn) and apply Bayes' rule.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

__all__ = ["Anticipator", "Chance", "FlatClassifier", "HMMAnticipator", "prefix_windows"]


class Anticipator(Protocol):
    """What the evaluation needs from a model."""

    def fit(self, X: np.ndarray, y: np.ndarray) -> Any: ...

    def predict_steps(self, X: np.ndarray) -> np.ndarray: ...


def prefix_windows(X: np.ndarray) -> np.ndarray:
    """(N * T, T * D): for each event and step t, steps 1..t at the end, zeros before."""
    n, t, d = X.shape
    out = np.zeros((n, t, t, d), dtype=np.float32)
    for s in range(t):
        out[:, s, t - 1 - s:] = X[:, :s + 1]
    return out.reshape(n * t, t * d)


@dataclass
class Chance:
    """Uniformly random anticipation: a random maneuver (or straight) at every step."""

    classes: int
    seed: int = 0

    def fit(self, X: np.ndarray, y: np.ndarray) -> Chance:
        return self

    def predict_steps(self, X: np.ndarray) -> np.ndarray:
        rng = np.random.default_rng(self.seed)
        pick = rng.integers(self.classes, size=X.shape[:2])
        return np.eye(self.classes, dtype=np.float32)[pick]


@dataclass
class FlatClassifier:
    """SVM (RBF, calibrated probabilities) or random forest (150 trees, depth 10) on contexts."""

    kind: str
    classes: int
    C: float = 1.0
    seed: int = 0
    model: Any = None

    def fit(self, X: np.ndarray, y: np.ndarray) -> FlatClassifier:
        if self.kind == "svm":
            from sklearn.calibration import CalibratedClassifierCV
            from sklearn.svm import SVC

            self.model = CalibratedClassifierCV(SVC(C=self.C, kernel="rbf"), ensemble=False)
        elif self.kind == "random_forest":
            from sklearn.ensemble import RandomForestClassifier

            self.model = RandomForestClassifier(n_estimators=150, max_depth=10,
                                                random_state=self.seed, n_jobs=1)
        else:
            raise ValueError(f"unknown flat classifier {self.kind!r}: 'svm' or 'random_forest'")
        # augmented sequences already are zero-padded contexts of every length
        self.model.fit(X.reshape(X.shape[0], -1), y)
        return self

    def predict_steps(self, X: np.ndarray) -> np.ndarray:
        n, t, _ = X.shape
        p = self.model.predict_proba(prefix_windows(X))
        out = np.zeros((n * t, self.classes), dtype=np.float32)
        out[:, self.model.classes_] = p
        return out.reshape(n, t, self.classes)


@dataclass
class HMMAnticipator:
    """HMM E / F / E+F: a diagonal Gaussian HMM per maneuver on the chosen columns."""

    columns: Sequence[int]
    classes: int
    states: int = 3
    seed: int = 0
    models: list[Any] = field(default_factory=list)
    log_prior: np.ndarray | None = None

    def fit(self, X: np.ndarray, y: np.ndarray) -> HMMAnticipator:
        from hmmlearn.hmm import GaussianHMM

        cols = list(self.columns)
        self.models = []
        full = (np.abs(X).sum(-1) > 0).all(1)  # generative models learn from whole events
        if full.any():
            X, y = X[full], y[full]
        for c in range(self.classes):
            seqs = [x[:, cols] for x in X[y == c]]
            m = GaussianHMM(n_components=self.states, covariance_type="diag", n_iter=25,
                            random_state=self.seed, min_covar=1e-2)
            m.fit(np.concatenate(seqs), [len(s) for s in seqs])
            self.models.append(m)
        counts = np.bincount(y, minlength=self.classes).astype(float)
        self.log_prior = np.log(counts / counts.sum())
        return self

    def predict_steps(self, X: np.ndarray) -> np.ndarray:
        cols = list(self.columns)
        n, t, _ = X.shape
        ll = np.zeros((n, t, self.classes))
        for i in range(n):
            for c, m in enumerate(self.models):
                ll[i, :, c] = _prefix_loglik(m, X[i][:, cols])
        assert self.log_prior is not None
        z = ll + self.log_prior
        z -= z.max(-1, keepdims=True)
        p = np.exp(z)
        return (p / p.sum(-1, keepdims=True)).astype(np.float32)


def _prefix_loglik(model: Any, seq: np.ndarray) -> np.ndarray:
    """log p(x_1..t) for every prefix t: one forward pass in log space."""
    var = np.stack([np.diagonal(c) for c in model.covars_])  # (K, D) of the diagonal model
    diff = seq[:, None, :] - model.means_[None]  # (T, K, D)
    emis = -0.5 * ((diff ** 2 / var).sum(-1) + np.log(2 * np.pi * var).sum(-1))
    log_a = np.log(np.maximum(model.transmat_, 1e-300))
    alpha = np.log(np.maximum(model.startprob_, 1e-300)) + emis[0]
    out = np.empty(len(seq))
    out[0] = np.logaddexp.reduce(alpha)
    for s in range(1, len(seq)):
        alpha = np.logaddexp.reduce(alpha[:, None] + log_a, axis=0) + emis[s]
        out[s] = np.logaddexp.reduce(alpha)
    return out
