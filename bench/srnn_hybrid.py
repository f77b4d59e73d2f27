"""Fig. 5.9 analogue: hybrid motion by swapping a leg nodeRNN between two trained S-RNNs.

    .venv/bin/python bench/srnn_hybrid.py                  # bench/out/srnn_hybrid.png
    .venv/bin/python bench/srnn_hybrid.py --iterations 50  # a quick look
    .venv/bin/python bench/srnn_hybrid.py --mode speeds --init same   # the chapter's setup

``--mode motions`` (default) trains one S-RNN on the walk clip and one on the run clip (same
st-graph, sizes and frame standardization: the two clips' mean and std) and builds the
walking model with the running model's leg nodeRNN (``learners.srnn.model.hybrid``).
``--mode speeds`` is the chapter's setup: the st-graph with a nodeRNN per leg
(``motion_graph(split_legs=True)``), one S-RNN on a clip as it is (slow), one on the same
clip at twice the speed (every other frame: fast), and the fast model with the slow model's
left-leg nodeRNN. ``--init same`` starts both models from the same initial weights
(``independent``: each its own), so the two models' edgeRNN outputs can mean the same thing
to a swapped nodeRNN. The PNG strip shows the sequences (every 320 ms; 120 ms in speeds mode); the script prints
each forecast's mean joint speed (rad/s) per leg and for the arms, so the swap's effect is
also a number.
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
from learners.srnn.stgraph import STGraph, motion_graph  # noqa: E402
from learners.srnn.train import build, fit, forecast  # noqa: E402

SIZES = {"edge_fc": 16, "edge_hidden": 16, "node_hidden": 32, "node_fc": 16}


def speed(frames: np.ndarray, layout: list[tuple[str, str, int]], part: str) -> float:
    """Mean absolute joint-angle change per second of the nodes whose name holds ``part``."""
    cols, at = [], 0
    for node, _, dims in layout:
        if part in node:
            cols += list(range(at, at + dims))
        at += dims
    return float(np.abs(np.diff(frames[:, cols], axis=0)).sum(1).mean() * FPS)


def train_pair(graph: STGraph, seqs: dict[str, np.ndarray], *, iterations: int, seed: int,
               same_init: bool) -> dict[str, Normalized]:
    """One S-RNN per sequence, on one standardization (so a nodeRNN means the same in each);
    from the same initial weights when ``same_init``."""
    both = np.concatenate(list(seqs.values()))
    mean, std = both.mean(0), both.std(0)
    nets = {}
    for i, (name, frames) in enumerate(seqs.items()):
        torch.manual_seed(seed if same_init else seed + 1000 * (i + 1))
        net = Normalized(build("srnn", graph, SIZES, residual=True), mean, std)
        fit(net, [frames], iterations=iterations, batch=16, bptt=40, lr=1e-3, seed=seed)
        nets[name] = net
    return nets


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--mode", choices=("motions", "speeds"), default="motions")
    ap.add_argument("--clip", default="walk", help="--mode speeds: the clip")
    ap.add_argument("--init", choices=("independent", "same"), default="independent")
    ap.add_argument("--out", type=Path, default=None, help="the PNG (default bench/out/"
                    "srnn_hybrid[_speeds].png)")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    started = time.perf_counter()
    same = args.init == "same"
    if args.mode == "motions":
        graph = motion_graph()
        walk, run = load_clips(graph, ["walk", "run"], length=300)
        nets = train_pair(graph, {"walk": walk.frames, "run": run.frames},
                          iterations=args.iterations, seed=args.seed, same_init=same)
        mixed = Normalized(hybrid(nets["walk"].net, nets["run"].net, "leg"),
                           nets["walk"].mean.numpy(), nets["walk"].std.numpy())
        seed, truth = walk.frames[:50], walk.frames[50:150]
        rows = {"ground truth (walk)": truth,
                "S-RNN walk": forecast(nets["walk"], seed[None], 100)[0],
                "hybrid: walk + run legs": forecast(mixed, seed[None], 100)[0],
                "S-RNN run (run seed)": forecast(nets["run"], run.frames[None, :50], 100)[0]}
    else:
        graph = motion_graph(split_legs=True)
        [clip] = load_clips(graph, [args.clip], length=600)
        slow, fast = clip.frames[:300], clip.frames[::2][:300]  # fast: twice the speed
        nets = train_pair(graph, {"slow": slow, "fast": fast}, iterations=args.iterations,
                          seed=args.seed, same_init=same)
        mixed = Normalized(hybrid(nets["fast"].net, nets["slow"].net, "left_leg"),
                           nets["fast"].mean.numpy(), nets["fast"].std.numpy())
        rows = {"ground truth (fast)": fast[50:150],
                "S-RNN fast": forecast(nets["fast"], fast[None, :50], 100)[0],
                "hybrid: fast + slow left leg": forecast(mixed, fast[None, :50], 100)[0],
                "S-RNN slow (slow seed)": forecast(nets["slow"], slow[None, :50], 100)[0],
                "ground truth (slow)": slow[50:150]}
    layout = frame_layout(graph)
    wall = time.perf_counter() - started
    print(f"mode {args.mode}, init {args.init}; sizes {SIZES}, {args.iterations} iterations "
          f"per model, seed {args.seed}; training + forecasts {wall:.1f} s")
    print(f"{'sequence':<30}{'left leg':>9}{'right leg':>10}{'arms':>7}  (mean |d angle| "
          "rad/s)")
    for name, frames in rows.items():
        print(f"{name:<30}{speed(frames, layout, 'left_leg'):>9.2f}"
              f"{speed(frames, layout, 'right_leg'):>10.2f}{speed(frames, layout, 'arm'):>7.2f}")
    out = args.out or Path(f"bench/out/srnn_hybrid{'' if args.mode == 'motions' else '_speeds'}"
                           f"{'_same' if same else ''}.png")
    # every 320 ms over the 4 s forecast; the fast gait (about 0.6 s a step cycle) every 120 ms
    # over the first 1.5 s, where 320 ms would alias it into one pose
    columns = list(range(0, 100, 8)) if args.mode == "motions" else list(range(0, 39, 3))
    path = strip(rows, layout, columns, out, fps=FPS)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
