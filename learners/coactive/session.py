"""Online sessions (the interaction model of section 2.4) and the chapter's metrics.

``run_online`` plays Steps 1-3 with a learner and a simulated user over a stream of
contexts: rank, show the top, get feedback, update. The learner sees the candidates'
features and the feedback only; the user's expert labels score the ranking it showed
(nDCG@1 / @3, eq. 2.5-2.6), and the user's hidden scores give the regret terms of eq. A.2
(recorded for the analysis, never passed to the learner).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from learners.coactive.algorithms import OnlineLearner, Ranker, ranking
from learners.coactive.users import Feedback, User
from learners.coactive.world import Context

__all__ = ["Session", "evaluate_ranker", "ndcg", "regret_bound", "run_online"]


def ndcg(labels_ranked: np.ndarray, labels_all: np.ndarray, k: int) -> float:
    """nDCG@k (eq. 2.6): DCG of the shown order over DCG of the best order, gains = Likert."""
    disc = 1.0 / np.log2(np.arange(2, k + 2))
    dcg = float(np.sum(np.asarray(labels_ranked[:k], float) * disc[: len(labels_ranked[:k])]))
    ideal = np.sort(np.asarray(labels_all, float))[::-1][:k]
    idcg = float(np.sum(ideal * disc[: len(ideal)]))
    return dcg / idcg if idcg > 0 else 0.0


def evaluate_ranker(ranker: Ranker, contexts: list[Context], user: User) -> dict[str, float]:
    """Mean nDCG@1 and @3 of ``ranker`` on ``contexts`` against ``user``'s expert labels."""
    n1, n3 = [], []
    for ctx in contexts:
        lab = user.labels(ctx)
        order = ranking(ranker, ctx)
        n1.append(ndcg(lab[order], lab, 1))
        n3.append(ndcg(lab[order], lab, 3))
    return {"ndcg@1": float(np.mean(n1)), "ndcg@3": float(np.mean(n3))}


@dataclass
class Session:
    """Per iteration: nDCG of the ranking shown, and the regret terms of eq. A.1."""

    ndcg1: list[float] = field(default_factory=list)
    ndcg3: list[float] = field(default_factory=list)
    regret: list[float] = field(default_factory=list)       # s*(y*) - s*(y_t)
    gain: list[float] = field(default_factory=list)         # s*(ybar_t) - s*(y_t)
    feature_norm: float = 0.0                               # C: max ||phi|| (learner's)
    feedbacks: int = 0
    given: list[Feedback] = field(default_factory=list)     # what the user answered, in order

    def mean(self) -> dict[str, float]:
        return {"ndcg@1": float(np.mean(self.ndcg1)), "ndcg@3": float(np.mean(self.ndcg3))}

    def alpha_slack(self, alpha: float | None = None) -> tuple[float, list[float]]:
        """An alpha for which the feedback is alpha-informative on average (the mean ratio
        of gain to the room left, over iterations with room), and the slacks xi_t."""
        room = np.asarray(self.regret)
        gain = np.asarray(self.gain)
        if alpha is None:
            ok = room > 1e-9
            alpha = float(np.clip(np.mean(gain[ok] / room[ok]) if ok.any() else 1.0, 1e-3, 1))
        xi = np.maximum(0.0, alpha * room - gain)
        return alpha, xi.tolist()


def run_online(learner: OnlineLearner | Ranker, user: User, stream: list[Context], kind: str,
               *, update: bool = True) -> Session:
    """Play the stream: for each context rank, score what was shown, get feedback, update."""
    out = Session()
    for ctx in stream:
        order = ranking(learner, ctx)
        lab = user.labels(ctx)
        out.ndcg1.append(ndcg(lab[order], lab, 1))
        out.ndcg3.append(ndcg(lab[order], lab, 3))
        top = int(order[0])
        fb = user.feedback(ctx, order, kind)
        room, gain, norm = user.regret_terms(ctx, top, fb)
        if hasattr(learner, "expanded"):  # C of eq. A.2 in the learner's own feature space
            norm = float(np.linalg.norm(learner.expanded(ctx), axis=1).max())
        out.regret.append(room)
        out.gain.append(gain)
        out.feature_norm = max(out.feature_norm, norm)
        out.given.append(fb)
        if fb.index is not None or fb.phi is not None:
            out.feedbacks += 1
        if update and hasattr(learner, "update"):
            learner.update(ctx, top, fb)
    return out


def regret_bound(T: int, alpha: float, C: float, w_norm: float, slacks: list[float]) -> float:
    """Eq. A.2: 2 C ||w*|| / (alpha sqrt T) + (1 / (alpha T)) sum_t xi_t."""
    return 2 * C * w_norm / (alpha * math.sqrt(T)) + sum(slacks[:T]) / (alpha * T)
