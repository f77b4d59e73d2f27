"""Table 5.2 analogue: activity detection and anticipation F1 on generated CAD-120-like
episodes (a human and 1-5 objects), S-RNN without edgeRNNs, S-RNN, multi-task S-RNN.

    .venv/bin/python bench/srnn_activity.py            # reduced sizes (docs/srnn.md)
    .venv/bin/python bench/srnn_activity.py --quick    # seconds
    .venv/bin/python bench/srnn_activity.py --seed 1 --json out.json
    .venv/bin/python bench/srnn_activity.py --table s0.json s1.json ...   # mean +- s.e.

Prints macro F1 (%) over the 6 sub-activities and the 6 affordances, next to the chapter's
CAD-120 rows (real data; these episodes are generated, so only the ordering compares).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from learners.srnn.activity import PAPER_TABLE_52, activity_config, run_activity  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--table", type=Path, nargs="+", default=None, metavar="JSON",
                    help="aggregate --json runs: mean +- standard error, paired differences")
    args = ap.parse_args(argv)
    if args.table:
        return table(args.table)
    config = activity_config(quick=args.quick, seed=args.seed)
    started = time.perf_counter()
    out = run_activity(config)
    wall = time.perf_counter() - started
    d = out["data"]
    print(f"S-RNN activity (Table 5.2 analogue), seed {args.seed}: {d['train_episodes']} "
          f"train / {d['test_episodes']} test episodes of {d['segments']} segments; edgeRNN "
          f"LSTM({config['edge_hidden']}), nodeRNN LSTM({config['node_hidden']})-softmax, "
          f"{config['epochs']} epochs")
    print(f"{'model':<16}{'det sub':>9}{'det aff':>9}{'ant sub':>9}{'ant aff':>9}   "
          "paper (CAD-120)")
    for name, row in out["rows"].items():
        paper = " ".join(f"{p:.1f}" for p in PAPER_TABLE_52[name])
        print(f"{name:<16}" + "".join(f"{v:>9.1f}" for v in row) + f"   {paper}")
    print(f"wall time {wall:.1f} s")
    if args.json is not None:
        args.json.write_text(json.dumps({"config": config, **out, "wall_s": round(wall, 1)},
                                        indent=1))
    return 0


def _mean_se(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = len(values)
    return values.mean(0), (values.std(0, ddof=1) / np.sqrt(n) if n > 1 else 0 * values[0])


def table(paths: list[Path]) -> int:
    """Mean +- standard error over runs (seeds), and the per-seed paired differences that
    say whether edgeRNNs and multi-task help (each seed's variants share data and init)."""
    runs = [json.loads(p.read_text()) for p in paths]
    rows = {name: np.array([r["rows"][name] for r in runs]) for name in runs[0]["rows"]}
    print(f"{len(runs)} runs (seeds {', '.join(str(r['config']['seed']) for r in runs)}); "
          "macro F1 %, mean +- standard error")
    print(f"{'model':<28}{'det sub':>14}{'det aff':>14}{'ant sub':>14}{'ant aff':>14}")
    for name, v in rows.items():
        m, se = _mean_se(v)
        print(f"{name:<28}" + "".join(f"{a:>8.1f} +- {e:.1f}" for a, e in zip(m, se,
                                                                              strict=True)))
    for a, b in (("srnn", "srnn_no_edges"), ("srnn_multitask", "srnn")):
        d = rows[a] - rows[b]
        m, se = _mean_se(d)
        wins = (d > 0).sum(0)
        print(f"{a + ' - ' + b:<28}" + "".join(
            f"{x:>+8.1f} +- {e:.1f}" for x, e in zip(m, se, strict=True))
            + f"   (better in {'/'.join(str(int(w)) for w in wins)} of {len(runs)} seeds)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
