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
from learners.srnn.train import (
    MODELS,
    build,
    fit,
    forecast,
    one_torch_thread,
    timed,
    zero_velocity,
)

__all__ = ["NOISE_GRID", "PAPER_TABLE_51", "TEST_CLIPS", "motion_config", "nested_config",
           "run_motion", "run_motion_nested", "validation_split"]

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
    with one_torch_thread():
        return _run(config, graph, models, progress)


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


# ---- nested selection of the noise curriculum and the stopping iteration -------------------

NOISE_GRID = (0.0, 0.3, 1.0)  # scales of the chapter's curriculum (0: no noise, 1: as written)


def nested_config(*, quick: bool = False, seed: int = 0) -> dict[str, Any]:
    """``motion_config`` plus the selection: the noise-scale grid, the checkpoints scored,
    how many of the training clips are held out as validation clips (chosen by ``seed``)."""
    config = motion_config(quick=quick, seed=seed)
    its = int(config["iterations"])
    return {**config, "noise_grid": [0.0, 1.0] if quick else list(NOISE_GRID),
            "checkpoints": [its] if quick else [its // 3, 2 * its // 3, its],
            "val_clips": 2 if quick else 3, "val_seeds_per_clip": 2 if quick else 4,
            "score": "mean validation angle error over the five horizons"}


def validation_split(train_names: list[str], count: int, seed: int) -> tuple[list[str],
                                                                            list[str]]:
    """(inner training clips, validation clips): ``count`` of the training clips, drawn by
    ``seed``; the test clips are never among them (the caller passes training clips only)."""
    if not 1 <= count < len(train_names):
        raise ValueError(f"val_clips must be in 1..{len(train_names) - 1} (the training clips "
                         f"less at least one to train on), got {count}")
    pick = np.random.default_rng(seed).choice(len(train_names), count, replace=False)
    val = sorted(train_names[i] for i in pick)
    return [n for n in train_names if n not in val], val


def run_motion_nested(config: Mapping[str, Any], *, graph: STGraph | None = None,
                      models: tuple[str, ...] = MODELS,
                      progress: Callable[[str, int, int], None] | None = None
                      ) -> dict[str, Any]:
    """Table 5.1 analogue with the noise curriculum and the stopping iteration selected per
    model, alike for every model, on validation clips drawn from the training clips: each
    (noise scale, checkpoint) is scored on the validation clips only; the selected net (trained
    on the inner training clips) then forecasts the held-out test clips once."""
    graph = graph or motion_graph()
    with one_torch_thread():
        return _run_nested(config, graph, models, progress)


def _run_nested(config: Mapping[str, Any], graph: STGraph, models: tuple[str, ...],
                progress: Callable[[str, int, int], None] | None) -> dict[str, Any]:
    import copy

    layout = frame_layout(graph)
    test_names = list(config["test_clips"])
    clips = {c.name: c for c in load_clips(graph, length=int(config["train_frames"]))}
    missing = sorted(set(test_names) - set(clips))
    if missing:
        raise ValueError(f"test clips {missing} are not among the clips {sorted(clips)}")
    train_names = [n for n in clips if n not in test_names]
    inner, val = validation_split(train_names, int(config["val_clips"]), int(config["seed"]))
    stacked = np.concatenate([clips[n].frames for n in inner])
    mean, std = stacked.mean(0), stacked.std(0)  # inner training clips only
    s, h = int(config["seed_frames"]), int(config["horizon"])
    steps = [int(round(ms / 1000 * FPS)) - 1 for ms in HORIZONS_MS]

    def windows(names: list[str], count: int, horizon: int) -> np.ndarray:
        return np.concatenate([seed_windows(clips[n], count, s, horizon,
                                            period_frames=int(round(clips[n].seconds * FPS)))
                               for n in names])

    vwin = windows(val, int(config["val_seeds_per_clip"]), steps[-1] + 1)
    twin = windows(test_names, int(config["seeds_per_clip"]), h)

    def errors(net: Any, win: np.ndarray, horizon: int) -> list[float]:
        if net is None:
            pred = zero_velocity(win[:, :s], horizon)
        else:
            pred = forecast(net, win[:, :s], horizon)
        err = euler_error(pred, win[:, s:s + horizon], layout)
        return [round(float(err[i]), 4) for i in steps]

    rows: dict[str, dict[str, Any]] = {"zero_velocity": {
        "error": errors(None, twin, h), "val_error": errors(None, vwin, steps[-1] + 1),
        "wall_s": 0.0, "parameters": 0}}
    its, marks = int(config["iterations"]), [int(c) for c in config["checkpoints"]]

    def select(kind: str) -> dict[str, Any]:
        grid: list[dict[str, Any]] = []
        best: dict[str, Any] = {}
        wall = 0.0
        for scale in config["noise_grid"]:
            torch.manual_seed(int(config["seed"]))
            net = Normalized(build(kind, graph, config["sizes"], bool(config["residual"])),
                             mean, std)

            def score(done: int, net: Any = net, scale: float = float(scale)) -> None:
                v = errors(net, vwin, steps[-1] + 1)
                point = {"noise_scale": scale, "iterations": done, "val_error": v,
                         "val_score": round(float(np.mean(v)), 4)}
                grid.append(point)
                if not best or point["val_score"] < best["point"]["val_score"]:
                    best.update(point=point, state=copy.deepcopy(net.state_dict()))
                if progress is not None:
                    progress(f"srnn motion {kind} noise {scale}", done, its)

            _, w = timed(lambda net=net, scale=scale, score=score: fit(
                net, [clips[n].frames for n in inner], iterations=its,
                batch=int(config["batch"]), bptt=int(config["bptt"]), lr=float(config["lr"]),
                seed=int(config["seed"]), noise_scale=float(scale), checkpoints=marks,
                on_checkpoint=score))
            wall += w
        net.load_state_dict(best["state"])  # the selected (noise, iteration), inner clips
        return {"error": errors(net, twin, h), "val_error": best["point"]["val_error"],
                "selected": {k: best["point"][k] for k in ("noise_scale", "iterations")},
                "grid": grid, "wall_s": round(wall, 2), "parameters": n_parameters(net)}

    for kind in models:
        rows[kind] = select(kind)
    data = {"clips": len(clips), "train_clips": train_names, "inner_train_clips": inner,
            "val_clips": val,
            "test_clips": test_names, "test_sequences": int(len(twin)),
            "val_sequences": int(len(vwin)),
            "seconds_of_motion": round(sum(c.seconds for c in clips.values()), 1), "fps": FPS}
    return {"rows": rows, "horizons_ms": list(HORIZONS_MS), "data": data, "layout": layout}
