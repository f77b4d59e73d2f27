"""Fig. 5.9 analogue: hybrid motion by swapping the leg nodeRNN between two trained S-RNNs.

    .venv/bin/python bench/srnn_hybrid.py                  # bench/out/srnn_hybrid.png
    .venv/bin/python bench/srnn_hybrid.py --iterations 50  # a quick look

Trains one S-RNN on the walk clip and one on the run clip (same st-graph, sizes and frame
standardization: the two clips' mean and std), builds
the walking model with the running model's leg nodeRNN (``learners.srnn.model.hybrid``) and
forecasts 100 frames from a walking seed with all three. The PNG strip shows the ground
truth, the walking S-RNN, the hybrid and the running S-RNN (from a running seed) every
320 ms; the script prints each forecast's mean leg and arm joint speed (rad/s), so the swap's
effect is also a number.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from learners.srnn.model import Normalized, hybrid  # noqa: E402
from learners.srnn.motion import FPS, frame_layout, load_clips  # noqa: E402
from learners.srnn.render import strip  # noqa: E402
from learners.srnn.stgraph import motion_graph  # noqa: E402
from learners.srnn.train import build, fit, forecast  # noqa: E402

SIZES = {"edge_fc": 16, "edge_hidden": 16, "node_hidden": 32, "node_fc": 16}


def speed(frames: np.ndarray, layout: list[tuple[str, str, int]], part: str) -> float:
    cols, at = [], 0
    for node, _, dims in layout:
        if part in node:
            cols += list(range(at, at + dims))
        at += dims
    return float(np.abs(np.diff(frames[:, cols], axis=0)).sum(1).mean() * FPS)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("bench/out/srnn_hybrid.png"))
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    graph = motion_graph()
    layout = frame_layout(graph)
    walk, run = load_clips(graph, ["walk", "run"], length=300)
    started = time.perf_counter()
    both = np.concatenate([walk.frames, run.frames])  # one standardization for both models,
    mean, std = both.mean(0), both.std(0)             # so a nodeRNN means the same in each
    nets = {}
    for clip in (walk, run):
        net = Normalized(build("srnn", graph, SIZES, residual=True), mean, std)
        fit(net, [clip.frames], iterations=args.iterations, batch=16, bptt=40, lr=1e-3,
            seed=args.seed)
        nets[clip.name] = net
    mixed = Normalized(hybrid(nets["walk"].net, nets["run"].net, "leg"), mean, std)
    seed, truth = walk.frames[:50], walk.frames[50:150]
    rows = {"ground truth (walk)": truth,
            "S-RNN walk": forecast(nets["walk"], seed[None], 100)[0],
            "hybrid: walk + run legs": forecast(mixed, seed[None], 100)[0],
            "S-RNN run (run seed)": forecast(nets["run"], run.frames[None, :50], 100)[0]}
    wall = time.perf_counter() - started
    print(f"sizes {SIZES}, {args.iterations} iterations per model, seed {args.seed}; "
          f"training + forecasts {wall:.1f} s")
    print(f"{'sequence':<26}{'leg speed':>10}{'arm speed':>10}  (mean |d angle| rad/s)")
    for name, frames in rows.items():
        print(f"{name:<26}{speed(frames, layout, 'leg'):>10.2f}"
              f"{speed(frames, layout, 'arm'):>10.2f}")
    path = strip(rows, layout, list(range(0, 100, 8)), args.out, fps=FPS)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
