"""Section 5.4.3: the driver st-graph's S-RNN against the anticipation learner's F-RNN-EL on
Brain4Cars (all maneuvers, 13 features), same protocol, same sizes (LSTM 64, fusion 64).

    .venv/bin/python bench/srnn_driver.py              # 60 epochs, seeds 0 1 2
    .venv/bin/python bench/srnn_driver.py --quick      # seconds
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from learners.srnn.driver import driver_config, run_driver  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = ap.parse_args(argv)
    import numpy as np
    import torch

    torch.set_num_threads(1)
    started = time.perf_counter()
    runs = [run_driver(driver_config(quick=args.quick, seed=s)) for s in args.seeds]
    print(f"Brain4Cars all / 13 features, held-out fold 0 of 5 per seed, seeds {args.seeds}; "
          "epoch and p_th chosen on a validation part of the training folds (nested)")
    print(f"{'model':<14}{'precision':>10}{'recall':>8}{'F1':>8}{'ttm s':>8}{'params':>8}")
    for name in runs[0]:
        m = {k: float(np.mean([r[name][k] for r in runs])) for k in runs[0][name]}
        print(f"{name:<14}{100 * m['precision']:>10.1f}{100 * m['recall']:>8.1f}"
              f"{100 * m['f1']:>8.1f}{m['time_to_maneuver_s']:>8.2f}{m['parameters']:>8.0f}")
    print(f"wall time {time.perf_counter() - started:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
