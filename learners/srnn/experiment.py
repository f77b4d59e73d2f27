"""The Table 5.1 analogue: S-RNN, S-RNN without edgeRNNs, LSTM-3LR, ERD and zero-velocity on
held-out DeepMimic clips (split by clip), angle error at 80 / 160 / 320 / 560 / 1000 ms.

No choice is made on the test clips: sizes, iterations and the learning rate are fixed in
the config before the run (nothing is tuned here), and the test clips only give the table.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import torch

from learners.srnn.model import Normalized, n_parameters
from learners.srnn.motion import (
    FPS,
    HORIZONS_MS,
    euler_error,
    frame_layout,
    load_clips,
    seed_windows,
)
from learners.srnn.stgraph import STGraph, motion_graph
from learners.srnn.train import MODELS, build, fit, forecast, timed, zero_velocity

__all__ = ["PAPER_TABLE_51", "TEST_CLIPS", "motion_config", "run_motion"]

TEST_CLIPS = ("walk", "run", "dance_b", "punch")
# Table 5.1, walking activity (H3.6m, test subject S5): 80, 160, 320, 560, 1000 ms
PAPER_TABLE_51 = {"erd": (1.30, 1.56, 1.84, 2.00, 2.38),
                  "lstm3lr": (1.18, 1.50, 1.67, 1.81, 2.20),
                  "srnn": (1.08, 1.34, 1.60, 1.90, 2.13)}


def motion_config(*, quick: bool = False, seed: int = 0) -> dict[str, Any]:
    """The reduced sizes (the chapter's in comments) and the training schedule."""
    return {"seed": seed, "test_clips": list(TEST_CLIPS), "seed_frames": 50,
            "horizon": 25 if quick else 100, "seeds_per_clip": 2 if quick else 8,
            "train_frames": 300,
            "sizes": {"edge_fc": 8 if quick else 32,        # paper FC(256)-FC(256)
                      "edge_hidden": 8 if quick else 32,    # paper LSTM(512)
                      "node_hidden": 8 if quick else 64,    # paper LSTM(512)
                      "node_fc": 8 if quick else 32,        # paper FC(256)-FC(100)
                      "lstm_hidden": 8 if quick else 64,    # paper LSTM(1000) x 3
                      "erd_fc": 8 if quick else 64,         # paper FC(500)-FC(500)
                      "erd_hidden": 8 if quick else 64},    # paper LSTM(1000) x 2
            "iterations": 3 if quick else 600, "batch": 4 if quick else 32,
            "bptt": 20 if quick else 40, "lr": 1e-3, "residual": True, "normalize": True,
            "noise_scale": 1.0}


def run_motion(config: Mapping[str, Any], *, graph: STGraph | None = None,
               models: tuple[str, ...] = MODELS,
               progress: Callable[[str, int, int], None] | None = None) -> dict[str, Any]:
    """Train each model on the training clips, forecast the held-out ones; errors, sizes,
    wall times and the trained nets (``nets``, for publishing and the hybrid demo)."""
    graph = graph or motion_graph()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return _run(config, graph, models, progress)
    finally:
        torch.set_num_threads(threads)


def _run(config: Mapping[str, Any], graph: STGraph, models: tuple[str, ...],
         progress: Callable[[str, int, int], None] | None) -> dict[str, Any]:
    layout = frame_layout(graph)
    test_names = list(config["test_clips"])
    clips = load_clips(graph, length=int(config["train_frames"]))
    train = [c for c in clips if c.name not in test_names]
    test = [c for c in clips if c.name in test_names]
    missing = sorted(set(test_names) - {c.name for c in test})
    if missing or not train:
        raise ValueError(f"test clips {missing} are not among the clips, or no clip is left "
                         "to train on")
    stacked = np.concatenate([c.frames for c in train])
    mean, std = stacked.mean(0), stacked.std(0)  # training clips only
    s, h = int(config["seed_frames"]), int(config["horizon"])
    windows = np.concatenate([seed_windows(c, int(config["seeds_per_clip"]), s, h,
                                           period_frames=int(round(c.seconds * FPS)))
                              for c in test])
    seeds, truth = windows[:, :s], windows[:, s:]
    steps = [int(round(ms / 1000 * FPS)) - 1 for ms in HORIZONS_MS]  # 80 ms: 2nd frame
    rows: dict[str, dict[str, Any]] = {}
    nets: dict[str, Any] = {}

    def row(pred: np.ndarray, wall: float, params: int) -> dict[str, Any]:
        err = euler_error(pred, truth, layout)
        return {"error": [round(float(err[i]), 4) for i in steps], "wall_s": round(wall, 2),
                "parameters": params}

    rows["zero_velocity"] = row(zero_velocity(seeds, h), 0.0, 0)
    for kind in models:
        net = build(kind, graph, config["sizes"], bool(config["residual"]))
        if config.get("normalize", True):
            net = Normalized(net, mean, std)

        def report(done: int, total: int, kind: str = kind) -> None:
            if progress is not None:
                progress(f"srnn motion {kind}", done, total)

        _, wall = timed(lambda net=net, report=report: fit(
            net, [c.frames for c in train], iterations=int(config["iterations"]),
            batch=int(config["batch"]), bptt=int(config["bptt"]), lr=float(config["lr"]),
            seed=int(config["seed"]), noise_scale=float(config["noise_scale"]),
            progress=report))
        rows[kind] = row(forecast(net, seeds, h), wall, n_parameters(net))
        nets[kind] = net
    data = {"clips": len(clips), "train_clips": [c.name for c in train],
            "test_clips": [c.name for c in test], "test_sequences": int(len(windows)),
            "seconds_of_motion": round(sum(c.seconds for c in clips), 1), "fps": FPS}
    return {"rows": rows, "horizons_ms": list(HORIZONS_MS), "data": data, "nets": nets,
            "layout": layout}
