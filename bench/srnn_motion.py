"""Table 5.1 analogue: motion forecasting angle error on held-out DeepMimic clips.

    .venv/bin/python bench/srnn_motion.py            # the reduced sizes (docs/srnn.md)
    .venv/bin/python bench/srnn_motion.py --quick    # a tiny run (seconds)
    .venv/bin/python bench/srnn_motion.py --iterations 300 --seed 1 --json out.json
    .venv/bin/python bench/srnn_motion.py --noise-scale 0   # ablation: no noise curriculum
    .venv/bin/python bench/srnn_motion.py --nested --seed 1 --json s1.json   # selection
    .venv/bin/python bench/srnn_motion.py --table s0.json s1.json s2.json    # mean +- s.e.

``--nested`` selects the noise-curriculum scale and the stopping iteration per model, alike
for every model, on validation clips drawn from the training clips (never the test clips);
``--table`` prints the held-out errors of several such runs as mean +- standard error.

Prints, per model, the angle error at 80 / 160 / 320 / 560 / 1000 ms after 50 seed frames
(100 forecast), the training wall time and the parameter count, next to the chapter's
walking rows (H3.6m; a different data set: about 34 s of motion here, split by clip).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from learners.srnn.experiment import (  # noqa: E402
    PAPER_TABLE_51,
    motion_config,
    nested_config,
    run_motion,
    run_motion_nested,
)
from learners.srnn.train import MODELS  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny sizes and 3 iterations")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument("--batch", type=int, default=None)
    ap.add_argument("--models", nargs="+", default=list(MODELS), choices=MODELS)
    ap.add_argument("--noise-scale", type=float, default=None,
                    help="multiply the noise curriculum's steps (0: no noise; an ablation)")
    ap.add_argument("--no-residual", action="store_true",
                    help="forecast the frame itself, as the chapter does (not its change)")
    ap.add_argument("--json", type=Path, default=None, help="write the table as JSON here")
    ap.add_argument("--nested", action="store_true",
                    help="select noise scale and iterations on validation clips")
    ap.add_argument("--table", type=Path, nargs="+", default=None, metavar="JSON",
                    help="aggregate --nested --json runs (mean +- standard error)")
    args = ap.parse_args(argv)
    if args.table:
        return table(args.table)
    config = (nested_config if args.nested else motion_config)(quick=args.quick,
                                                                seed=args.seed)
    if args.iterations is not None:
        config["iterations"] = args.iterations
        if args.nested:  # the checkpoints scored: a third, two thirds and the whole run
            config["checkpoints"] = sorted({max(1, args.iterations * k // 3)
                                            for k in (1, 2, 3)})
    if args.batch is not None:
        config["batch"] = args.batch
    if args.no_residual:
        config["residual"] = False
    if args.noise_scale is not None:
        config["noise_scale"] = args.noise_scale
    started = time.perf_counter()
    run = run_motion_nested if args.nested else run_motion
    out = run(config, models=tuple(args.models), progress=lambda stage, done, total: print(
        f"  {stage}: {done}/{total}", file=sys.stderr, flush=True))
    total = time.perf_counter() - started
    d = out["data"]
    print(f"S-RNN motion forecasting (Table 5.1 protocol), seed {config['seed']}: "
          f"{d['clips']} DeepMimic clips, {d['seconds_of_motion']} s of motion at {d['fps']} "
          f"fps; train {len(d['train_clips'])} clips, test {', '.join(d['test_clips'])} "
          f"({d['test_sequences']} seed sequences)")
    if args.nested:
        print(f"nested: validation clips {', '.join(d['val_clips'])} ({d['val_sequences']} "
              f"sequences) from the training clips; noise grid {config['noise_grid']}, "
              f"checkpoints {config['checkpoints']}; score: {config['score']}")
    print(f"sizes {config['sizes']}; {config['iterations']} iterations, batch "
          f"{config['batch']}, bptt {config['bptt']}, residual {config['residual']}, noise "
          f"scale {config['noise_scale']}")
    head = " ".join(f"{ms:>7}ms" for ms in out["horizons_ms"])
    print(f"{'model':<15}{head}  {'train s':>8} {'params':>8}   paper (walking, H3.6m)")
    for name, row in out["rows"].items():
        errs = " ".join(f"{e:>9.3f}" for e in row["error"])
        paper = PAPER_TABLE_51.get(name)
        ptxt = " ".join(f"{p:.2f}" for p in paper) if paper else "-"
        sel = row.get("selected")
        stxt = f"   noise {sel['noise_scale']} at {sel['iterations']}" if sel else ""
        print(f"{name:<15}{errs}  {row['wall_s']:>8.1f} {row['parameters']:>8}   {ptxt}{stxt}")
    print(f"wall time {total:.1f} s")
    if args.json is not None:
        args.json.write_text(json.dumps({"config": config, "rows": out["rows"], "data": d,
                                         "horizons_ms": out["horizons_ms"],
                                         "wall_s": round(total, 1)}, indent=1))
    return 0


def table(paths: list[Path]) -> int:
    """Mean +- standard error (over the runs) of each model's held-out error per horizon."""
    runs = [json.loads(p.read_text()) for p in paths]
    horizons = runs[0]["horizons_ms"]
    print(f"{len(runs)} runs (seeds {', '.join(str(r['config']['seed']) for r in runs)}); "
          "held-out angle error, mean +- standard error over the runs")
    print(f"{'model':<15}" + "".join(f"{ms:>15}ms" for ms in horizons) + "   selected")
    for name in runs[0]["rows"]:
        errs = np.array([r["rows"][name]["error"] for r in runs])
        se = errs.std(0, ddof=1) / np.sqrt(len(runs)) if len(runs) > 1 else 0 * errs[0]
        cells = "".join(f"{m:>9.3f} +- {e:.3f}" for m, e in zip(errs.mean(0), se,
                                                                 strict=True))
        sel = [r["rows"][name].get("selected") for r in runs]
        stxt = " ".join(f"{x['noise_scale']}@{x['iterations']}" for x in sel if x)
        print(f"{name:<15}{cells}   {stxt}")
    base = runs[0]["rows"]["srnn"]["error"] if "srnn" in runs[0]["rows"] else None
    for other in [n for n in runs[0]["rows"] if n != "srnn"] if base is not None else []:
        d = np.array([np.subtract(r["rows"]["srnn"]["error"], r["rows"][other]["error"])
                      for r in runs])  # paired: each run's models share data and split
        se = d.std(0, ddof=1) / np.sqrt(len(runs)) if len(runs) > 1 else 0 * d[0]
        cells = "".join(f"{m:>+9.3f} +- {e:.3f}" for m, e in zip(d.mean(0), se, strict=True))
        wins = "/".join(str(int(w)) for w in (d < 0).sum(0))
        print(f"{'srnn - ' + other:<15}{cells}   (S-RNN lower in {wins} of {len(runs)})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
