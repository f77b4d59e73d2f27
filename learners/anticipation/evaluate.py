"""Algorithm 3 and the metrics of section 4.9.3, with nested threshold selection.

Each event is the 6 s before a maneuver (or a stretch of driving straight). Algorithm 3
walks its steps and predicts the first maneuver whose probability exceeds ``p_th`` (and is
the argmax, not driving straight); the 5 s lock-out then covers the rest of the event, so an
event has at most one prediction. Time-to-maneuver of a prediction after step t (1-based)
is ``6.0 - 0.8 t`` seconds (the window's steps end 0.4 s before the maneuver).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from learners.anticipation.data import STEP_S

__all__ = ["THRESHOLDS", "WINDOW_S", "anticipate", "best_threshold", "confusion",
           "macro_scores", "scores"]

WINDOW_S = 6.0
THRESHOLDS = (*(round(float(v), 2) for v in np.arange(0.30, 0.96, 0.05)),
              0.97, 0.98, 0.99, 0.995, 0.999)
"""The grid of p_th the nested selection (and Fig. 4.13) scans. It reaches 0.999: the
first version stopped at 0.95, which F-RNN-EL on the 16-dim features chose in 5 of 15 runs
even on the test fold and AIO-HMM in 7 of 10 nested, so their best threshold was cut off."""


def anticipate(probs: np.ndarray, p_th: float) -> tuple[np.ndarray, np.ndarray]:
    """Algorithm 3 on (N, T, C) step probabilities: (predicted class, step index or -1)."""
    n, t, _ = probs.shape
    best = probs.argmax(-1)
    conf = probs.max(-1)
    fire = (best != 0) & (conf > p_th)
    first = np.where(fire.any(1), fire.argmax(1), -1)
    pred = np.where(first >= 0, best[np.arange(n), np.maximum(first, 0)], 0)
    return pred, first


def scores(y: np.ndarray, pred: np.ndarray, first: np.ndarray) -> dict[str, float]:
    """Precision, recall, F1, time-to-maneuver (s) and counts of section 4.9.3.

    ``fpp_rate`` is Table 4.2's false positive predictions: the share of the driving
    straight events for which a maneuver was predicted (0 when there are none).
    """
    maneuver = y != 0
    predicted = pred != 0
    tp = int((maneuver & predicted & (pred == y)).sum())
    fp = int((maneuver & predicted & (pred != y)).sum())
    fpp = int((~maneuver & predicted).sum())
    mp = int((maneuver & ~predicted).sum())
    pr = tp / (tp + fp + fpp) if tp + fp + fpp else 0.0
    re = tp / (tp + fp + mp) if tp + fp + mp else 0.0
    f1 = 2 * pr * re / (pr + re) if pr + re else 0.0
    hit = maneuver & predicted & (pred == y)
    ttm = float(np.mean(WINDOW_S - STEP_S * (first[hit] + 1))) if hit.any() else 0.0
    straight = int((~maneuver).sum())
    return {"precision": pr, "recall": re, "f1": f1, "time_to_maneuver_s": ttm,
            "tp": tp, "fp": fp, "fpp": fpp, "mp": mp,
            "fpp_rate": fpp / straight if straight else 0.0, **macro_scores(y, pred, first)}


def macro_scores(y: np.ndarray, pred: np.ndarray, first: np.ndarray) -> dict[str, float]:
    """The released scripts' metric: per-maneuver precision / recall / time, averaged.

    The authors' ``generateBestResults.py`` averages the diagonal of the per-class
    precision and recall matrices over the maneuvers (``np.mean(np.diag(p_mat)[1:])``)
    instead of section 4.9.3's pooled counts, so rare maneuvers (turns) weigh as much as
    lane changes. A maneuver never predicted has precision 0 here (NaN in their script).
    """
    prs, res, times = [], [], []
    for c in np.unique(y[y != 0]):
        hit = (pred == c) & (y == c)
        called = int((pred == c).sum())
        prs.append(hit.sum() / called if called else 0.0)
        res.append(hit.sum() / int((y == c).sum()))
        times.append(float(np.mean(WINDOW_S - STEP_S * (first[hit] + 1))) if hit.any() else 0.0)
    pr = float(np.mean(prs)) if prs else 0.0
    re = float(np.mean(res)) if res else 0.0
    return {"macro_precision": pr, "macro_recall": re,
            "macro_f1": 2 * pr * re / (pr + re) if pr + re else 0.0,
            "macro_time_s": float(np.mean(times)) if times else 0.0}


def best_threshold(probs: np.ndarray, y: np.ndarray, grid: Sequence[float] = THRESHOLDS,
                   metric: str = "f1") -> tuple[float, float]:
    """(p_th, score) with the highest ``metric`` (``f1``, or ``macro_f1`` as the released
    scripts chose) on these events; ties go to the lower threshold."""
    best = (float(grid[0]), -1.0)
    for p_th in grid:
        pred, first = anticipate(probs, p_th)
        f1 = scores(y, pred, first)[metric]
        if f1 > best[1] + 1e-12:
            best = (float(p_th), f1)
    return best


def confusion(y: np.ndarray, pred: np.ndarray, classes: int) -> np.ndarray:
    """Counts [true, predicted] (Fig. 4.12; predicted 0 = no maneuver predicted)."""
    out = np.zeros((classes, classes), dtype=np.int64)
    np.add.at(out, (y, pred), 1)
    return out
