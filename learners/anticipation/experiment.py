"""Cross-validated anticipation runs: nested selection beside the authors' protocol.

For each of the stratified outer folds, the training events are split again (stratified,
20 %) into a fit part, which is augmented and trains the model, and a validation part. The
**nested** numbers take the epoch and p_th with the best F1 on the validation part and
report the test fold; the **authors' protocol** (their released scripts) takes the epoch and
p_th with the best F1 on the test fold itself, which is optimistic. Both come from the same
trained model, so their difference is the selection alone. **released** goes one step
further to the authors' released scripts (``generateBestResults.py``): chosen on the test
fold by the per-maneuver (macro) F1 and reported with the macro precision / recall.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from learners.anticipation.baselines import Chance, FlatClassifier, HMMAnticipator
from learners.anticipation.data import Dataset, augment, stratified_folds, validation_split
from learners.anticipation.evaluate import anticipate, best_threshold, confusion, scores

__all__ = ["BASELINES", "METHODS", "CVResult", "make_model", "run_cv", "summarize"]

BASELINES = ("chance", "svm", "random_forest", "hmm_e", "hmm_f", "hmm_ef", "iohmm", "aio_hmm")
METHODS = (*BASELINES, "simple_rnn", "frnn_ul", "frnn_el")
METRICS = ("precision", "recall", "f1", "time_to_maneuver_s", "fpp", "fpp_rate",
           "macro_precision", "macro_recall", "macro_f1", "macro_time_s")


def make_model(method: str, ds: Dataset, config: Mapping[str, Any], seed: int) -> Any:
    """A fresh anticipator of ``method`` (one of METHODS) for dataset ``ds``."""
    c = len(ds.classes)
    if method == "chance":
        return Chance(c, seed)
    if method in ("svm", "random_forest"):
        return FlatClassifier(method, c, seed=seed)
    if method.startswith("hmm_"):
        cols = {"hmm_e": ds.outside, "hmm_f": ds.inside,
                "hmm_ef": (*ds.inside, *ds.outside)}[method]
        return HMMAnticipator(cols, c, states=int(config.get("hmm_states", 3)), seed=seed)
    if method in ("iohmm", "aio_hmm"):
        from learners.anticipation.iohmm import IOHMMAnticipator

        return IOHMMAnticipator(ds.inside, ds.outside, c, autoregressive=method == "aio_hmm",
                                states=tuple(config.get("iohmm_states", (2, 3, 4))),
                                iters=int(config.get("iohmm_iters", 40)), seed=seed,
                                covariance=str(config.get("iohmm_covariance", "full")),
                                min_vars=tuple(config.get("iohmm_min_vars",
                                                          (0.01, 0.03, 0.1, 0.3))))
    if method in ("simple_rnn", "frnn_ul", "frnn_el"):
        from learners.anticipation.models import RNNAnticipator

        return RNNAnticipator(method, ds.X.shape[2], c, ds.inside, ds.outside,
                              hidden=int(config.get("hidden", 64)),
                              fusion=int(config.get("fusion", 64)),
                              road_hidden=int(config.get("road_hidden", 0)),
                              epochs=int(config.get("epochs", 60)),
                              lr=float(config.get("lr", 1e-3)),
                              eval_every=int(config.get("eval_every", 5)), seed=seed)
    raise ValueError(f"unknown method {method!r}; one of {', '.join(METHODS)}")


@dataclass
class CVResult:
    """Per-fold metrics under both protocols, pooled test probabilities, wall time."""

    method: str
    dataset: str
    seed: int
    nested: list[dict[str, float]] = field(default_factory=list)
    authors: list[dict[str, float]] = field(default_factory=list)
    released: list[dict[str, float]] = field(default_factory=list)
    test_probs: list[np.ndarray] = field(default_factory=list)
    test_y: list[np.ndarray] = field(default_factory=list)
    confusion: np.ndarray | None = None
    wall_s: float = 0.0


def _snapshots(model: Any, Xa: np.ndarray, ya: np.ndarray, Xv: np.ndarray,
               Xt: np.ndarray) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """{epoch: (validation probs, test probs)}; one entry (epoch 0) for fixed models.

    A model with ``checkpoints`` reports several candidates while it fits: an RNN its
    epochs, the (A)IO-HMM its variants (key ``10 * states + road prior``); the nested
    selection treats both alike.
    """
    snaps: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def keep(epoch: int, m: Any) -> None:
        snaps[epoch] = (m.predict_steps(Xv), m.predict_steps(Xt))

    if hasattr(model, "checkpoints"):
        model.fit(Xa, ya, on_checkpoint=keep)
    else:
        model.fit(Xa, ya)
        keep(0, model)
    return snaps


def run_cv(ds: Dataset, method: str, config: Mapping[str, Any], seed: int = 0,
           progress: Callable[[str, int, int], None] | None = None) -> CVResult:
    """``config['folds']``-fold CV of ``method`` on ``ds`` (fold seed = ``seed``)."""
    t0 = time.perf_counter()
    k = int(config.get("folds", 5))
    folds = stratified_folds(ds.y, k, seed)
    out = CVResult(method, ds.name, seed)
    conf = np.zeros((len(ds.classes), len(ds.classes)), dtype=np.int64)
    for f, test in enumerate(folds):
        train = np.setdiff1d(np.arange(ds.y.size), test)
        fit, val = validation_split(train, ds.y, 0.2, seed=seed * 100 + f)
        Xa, ya = augment(ds.X[fit], ds.y[fit], copies=int(config.get("copies", 4)),
                         seed=seed * 100 + f, scheme=str(config.get("augment", "window")))
        model = make_model(method, ds, config, seed * 100 + f)
        snaps = _snapshots(model, Xa, ya, ds.X[val], ds.X[test])
        yv, yt = ds.y[val], ds.y[test]
        # nested: epoch and threshold from the validation events only
        (ep, (p_th, _)) = max(((e, best_threshold(pv, yv)) for e, (pv, _) in snaps.items()),
                              key=lambda item: (item[1][1], -item[0]))
        pred, first = anticipate(snaps[ep][1], p_th)
        out.nested.append({**scores(yt, pred, first), "p_th": p_th, "epoch": ep})
        conf += confusion(yt, pred, len(ds.classes))
        out.test_probs.append(snaps[ep][1])
        out.test_y.append(yt)
        # the authors' protocol: both chosen on the test fold
        (ea, (pa, _)) = max(((e, best_threshold(pt, yt)) for e, (_, pt) in snaps.items()),
                            key=lambda item: (item[1][1], -item[0]))
        pred, first = anticipate(snaps[ea][1], pa)
        out.authors.append({**scores(yt, pred, first), "p_th": pa, "epoch": ea})
        # the released scripts: chosen on the test fold by the macro F1 they report
        (er, (pr, _)) = max(((e, best_threshold(pt, yt, metric="macro_f1"))
                             for e, (_, pt) in snaps.items()),
                            key=lambda item: (item[1][1], -item[0]))
        pred, first = anticipate(snaps[er][1], pr)
        out.released.append({**scores(yt, pred, first), "p_th": pr, "epoch": er})
        if progress is not None:
            progress(f"{method} folds", f + 1, k)
    out.confusion = conf
    out.wall_s = time.perf_counter() - t0
    return out


def summarize(rows: list[dict[str, float]]) -> dict[str, tuple[float, float]]:
    """Mean and standard error over folds (or fold x seed runs) of each metric."""
    out: dict[str, tuple[float, float]] = {}
    for m in METRICS:
        v = np.array([r[m] for r in rows], dtype=float)
        se = float(v.std(ddof=1) / np.sqrt(v.size)) if v.size > 1 else 0.0
        out[m] = (float(v.mean()), se)
    return out
