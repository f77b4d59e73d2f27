"""The driver st-graph (Fig. 5.5c) built by the S-RNN builder, trained on Brain4Cars with
the anticipation learner's own protocol, next to its Fusion-RNN (section 5.4.3).

``SRNNAnticipator`` is ``learners.anticipation.models.RNNAnticipator`` with one change: its
network is the S-RNN of ``driver_graph`` (edgeRNN LSTM(64) per observation, nodeRNN
FC(64)-softmax(5)), so both models are trained, selected and scored the same way: one
stratified held-out fold, epoch and p_th chosen on a validation part of the training folds
(nested), Algorithm 3's precision / recall / time-to-maneuver on the held-out fold.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from learners.anticipation.data import augment, load, stratified_folds, validation_split
from learners.anticipation.evaluate import anticipate, best_threshold, scores
from learners.anticipation.models import RNNAnticipator
from learners.srnn.model import SRNN
from learners.srnn.stgraph import STGraphError, driver_graph

__all__ = ["SRNNAnticipator", "driver_config", "run_driver"]


@dataclass
class SRNNAnticipator(RNNAnticipator):
    """The anticipation learner's trainer on the driver st-graph's S-RNN."""

    def _new_net(self) -> nn.Module:
        if tuple(self.inside) + tuple(self.outside) != tuple(range(self.dims)):
            raise STGraphError("the driver S-RNN reads the inside features first, then the "
                               f"outside ones; got columns {self.inside} and {self.outside}")
        torch.manual_seed(self.seed)
        return SRNN(driver_graph(len(self.inside), len(self.outside)),
                    outputs={"driver": self.classes}, edge_fc=0, edge_hidden=self.hidden,
                    node_hidden=0, node_fc=self.fusion)


def driver_config(*, quick: bool = False, seed: int = 0) -> dict[str, Any]:
    """Section 4.9.2 / 5.4.3 sizes; quick: a tiny net for 2 epochs."""
    return {"seed": seed, "hidden": 8 if quick else 64, "fusion": 8 if quick else 64,
            "epochs": 2 if quick else 60, "eval_every": 1 if quick else 5,
            "copies": 1 if quick else 4, "batch": 128 if quick else 64, "lr": 1e-3}


def run_driver(config: dict[str, Any]) -> dict[str, dict[str, float]]:
    """F-RNN-EL (with a road LSTM of the same size) and the driver S-RNN, same protocol."""
    seed = int(config["seed"])
    ds = load("all", 13)
    test = stratified_folds(ds.y, 5, seed)[0]
    train = np.setdiff1d(np.arange(ds.y.size), test)
    fit, val = validation_split(train, ds.y, 0.2, seed=seed)
    Xa, ya = augment(ds.X[fit], ds.y[fit], copies=int(config["copies"]), seed=seed)
    out = {}
    for name, cls in (("frnn_el", RNNAnticipator), ("srnn_driver", SRNNAnticipator)):
        net = cls("frnn_el", ds.X.shape[2], len(ds.classes), ds.inside, ds.outside,
                  hidden=int(config["hidden"]), fusion=int(config["fusion"]),
                  road_hidden=int(config["hidden"]), epochs=int(config["epochs"]),
                  lr=float(config["lr"]), batch=int(config["batch"]),
                  eval_every=int(config["eval_every"]), seed=seed)
        chosen: dict[int, tuple[float, float]] = {}

        def on_checkpoint(epoch: int, m: RNNAnticipator,
                          chosen: dict[int, tuple[float, float]] = chosen) -> None:
            chosen[epoch] = best_threshold(m.predict_steps(ds.X[val]), ds.y[val])

        net.fit(Xa, ya, on_checkpoint=on_checkpoint)
        epoch = max(chosen, key=lambda e: (chosen[e][1], -e))
        net.select(epoch)
        pred, first = anticipate(net.predict_steps(ds.X[test]), chosen[epoch][0])
        s = scores(ds.y[test], pred, first)
        out[name] = {k: round(float(s[k]), 4) for k in ("precision", "recall", "f1",
                                                       "time_to_maneuver_s")}
        out[name]["parameters"] = float(sum(p.numel() for p in net.net.parameters()))
    return out
