"""Figs. 2.10, 2.11, 2.12 analogues and TPP's regret against the bound of eq. A.2, as PNG.

- Fig. 2.10: nDCG@3 per feedback on new tasks (new object / new environment / both),
  pre-trained (on other tasks' pools) vs untrained TPP and MMP-online, and Manual.
- Fig. 2.11: nDCG@1 per feedback of untrained TPP for each feedback kind on Table 2.1's
  task pools (with the measured alpha: the more informative, the faster).
- Fig. 2.12: TPP (untrained, pre-trained) vs Oracle-SVM (SVM-rank on the expert labels of
  the training tasks' pools, C by cross-validation on them; it does not learn from
  feedback): the crossover.
- Regret: TPP's average regret REG_T and eq. A.2's bound (tightest alpha, measured slacks).
- Transfer (a diagnostic, no figure): what other tasks' labels or feedback are worth on
  Fig. 2.12's new tasks before any feedback (Oracle-SVM's C and pairs, references).
- Adaptation (a diagnostic, no figure): pre-trained TPP's weights rescaled (the same first
  ranking, another step size), to see why it adapts slower than an untrained one.

Every figure runs on Table 2.1's labelled-pool protocol (``learners/coactive/figures.py``:
``--pool`` samples of 15 OMPL candidates per task, re-ranked at every feedback); ``--pool 0``
is the earlier fresh-candidate protocol (files get a ``_fresh`` suffix). Means over world
seeds x users x tasks, shaded standard errors over seeds.

    .venv/bin/python bench/coactive_figures.py --only fig2_11   # writes bench/results/coactive_*.png
    .venv/bin/python bench/coactive_figures.py --quick
    .venv/bin/python bench/coactive_figures.py --pool 0          # the fresh-candidate protocol
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from learners.coactive import experiments as ex  # noqa: E402
from learners.coactive import figures as fg  # noqa: E402

OUT = ROOT / "bench" / "results"
PARTS = ("fig2_10", "fig2_11", "fig2_12", "regret", "transfer", "adaptation")


def _plot(ax, curves: dict, names: list[str] | None = None, styles: dict | None = None) -> None:
    for name in names or [k for k in curves if isinstance(curves[k], dict)]:
        c = curves[name]
        m, s = np.array(c["mean"]), np.array(c["se"])
        x = np.arange(1, len(m) + 1)
        label = name + (f" (alpha {c['alpha']:.2f})" if "alpha" in c else "")
        line, = ax.plot(x, m, (styles or {}).get(name, "-"), label=label)
        ax.fill_between(x, m - s, m + s, alpha=0.15, color=line.get_color())
    ax.set_xlabel("# feedbacks")
    ax.grid(alpha=0.3)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--world", default="planners.manipulation",
                    choices=["planners.manipulation", "synthetic"])
    ap.add_argument("--cache", type=Path, default=ROOT / "bench" / "out" / "coactive_cache")
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--only", nargs="*", default=None, choices=list(PARTS), metavar="PART",
                    help=f"only these parts ({', '.join(PARTS)}); the JSON keeps the others'"
                    " numbers from the last run")
    ap.add_argument("--pool", type=int, default=None, metavar="SAMPLES",
                    help="samples in a task's labelled pool (default 4 on the pybullet world, "
                    "2 on the synthetic, as Table 2.1; 0: fresh candidates per feedback)")
    ap.add_argument("--seeds", type=int, default=3, help="world seeds (0, 1, ...; default 3)")
    ap.add_argument("--keep-order", action="store_true",
                    help="Figs. 2.10 / 2.12: test pools in the planner's order (its first "
                    "candidate, the plain path, is an untrained learner's first pick) instead "
                    "of shuffled; files get an _ordered suffix")
    ap.add_argument("--paired", action="store_true",
                    help="only print the paired differences of Figs. 2.10 / 2.12 stored in "
                    "the JSON by the last run (no run)")
    args = ap.parse_args()
    if args.pool is None:
        args.pool = 2 if args.world == "synthetic" else 4
    if args.pool < 0:
        ap.error(f"--pool must be 0 (fresh candidates) or a number of samples, got {args.pool}")
    if args.seeds < 1:
        ap.error(f"--seeds must be at least 1, got {args.seeds}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cfg = ex.Config(seeds=tuple(range(args.seeds)), users=2, tasks_per_class=2,
                    world=args.world, cache_dir=str(args.cache), pool=args.pool,
                    pretrain=60 if args.pool else 15, train_seeds=(100,))
    if args.world != "synthetic":  # sampling with OMPL costs ~0.4 s a context
        cfg = replace(cfg, candidates=15)
    if args.quick:
        cfg = replace(cfg, seeds=(0, 1), users=1, tasks_per_class=1, pretrain=12)
    args.out.mkdir(parents=True, exist_ok=True)
    sfx = ("_synthetic" if args.world == "synthetic" else "") + ("" if args.pool else "_fresh")
    sfx += "_ordered" if args.keep_order else ""
    shuffle = not args.keep_order
    t0 = time.perf_counter()
    times: dict[str, float] = {}

    store = args.out / f"coactive_figures{sfx}.json"
    if args.paired:
        if not store.exists():
            ap.error(f"--paired reads {store}, which does not exist: run the figures first")
        print_stored_paired(json.loads(store.read_text()))
        return
    saved = json.loads(store.read_text()) if store.exists() and args.only else {}
    results: dict = {k: v for k, v in saved.items() if k in (*PARTS, "mmp_c", "configs")}
    configs = results.setdefault("configs", {})  # the configuration each part last ran with

    def want(part: str) -> bool:
        return args.only is None or part in args.only

    for part, run in (("fig2_10", _fig2_10), ("fig2_11", _fig2_11), ("fig2_12", _fig2_12),
                      ("regret", _regret), ("transfer", _transfer),
                      ("adaptation", _adaptation)):
        if want(part):
            run(cfg, args.out, sfx, plt, times, results, shuffle=shuffle)
            configs[part] = {**cfg.__dict__, "pretrain_tasks": fg.PRETRAIN_TASKS,
                             "shuffled_test_pools": _shuffled_part(part, cfg, shuffle),
                             "ran": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}
    wall = time.perf_counter() - t0
    print("wall time " + ", ".join(f"{k} {v:.1f} s" for k, v in times.items())
          + f"; total {wall:.1f} s")
    store.write_text(json.dumps({"config": cfg.__dict__, **results, "wall_s": wall,
                                 "times_s": times}, default=list))


#: The paired comparisons each figure prints (a - b on the same users, tasks and noise).
PAIRS = {"fig2_10": [("TPP pre-trained", "TPP untrained"),
                     ("MMP-online pre-trained", "MMP-online untrained"),
                     ("TPP pre-trained", "MMP-online pre-trained")],
         "fig2_12": [("TPP untrained", "Oracle-SVM"), ("TPP pre-trained", "Oracle-SVM"),
                     ("TPP pre-trained", "TPP untrained")]}


def paired_lines(curves: dict, pairs: list[tuple[str, str]]) -> list[str]:
    """Paired differences a - b of the mean over feedbacks, per world seed (under common
    random numbers both met the same users, tasks and noise), mean ± s.e. over seeds and the
    seeds where a is ahead; pairs without per-seed figures (the fresh protocol) are left out."""
    out = []
    for a, b in pairs:
        if "seed_avg" not in curves.get(a, {}) or "seed_avg" not in curves.get(b, {}):
            continue
        d = np.array(curves[a]["seed_avg"]) - np.array(curves[b]["seed_avg"])
        m, se = ex.mean_se(d)
        out.append(f"    paired {a} - {b}: {m:+.3f}±{se:.3f} "
                   f"(ahead in {int((d > 0).sum())} of {len(d)} seeds)")
    return out


def print_stored_paired(results: dict) -> None:
    """The paired differences of the Figs. 2.10 / 2.12 a stored run holds."""
    if "fig2_10" in results:
        print("Fig. 2.10, paired differences of the mean nDCG@3 over the feedbacks:")
        for setting in ex.SETTINGS:
            print(f"  {setting}:")
            print("\n".join(paired_lines(results["fig2_10"][setting], PAIRS["fig2_10"])))
    if "fig2_12" in results:
        print("Fig. 2.12, paired differences of the mean nDCG@1 over the feedbacks:")
        print("\n".join(paired_lines(results["fig2_12"], PAIRS["fig2_12"])))


def _shuffled_part(part: str, cfg: ex.Config, shuffle: bool) -> bool:
    """Whether ``part`` ranked shuffled test pools (the two diagnostics always do)."""
    if not cfg.pool:
        return False
    return part in ("transfer", "adaptation") or (shuffle and part in ("fig2_10", "fig2_12"))


def _order(cfg: ex.Config, shuffle: bool) -> str:
    if not cfg.pool:
        return "fresh candidates"
    return ("shuffled" if shuffle else "planner-ordered") + " test pools"


def _pm(ms: tuple[float, float] | list[float]) -> str:
    return f"{ms[0]:.3f}±{ms[1]:.3f}" if np.isfinite(ms[1]) else f"{ms[0]:.3f} (s.e. n/a)"


def _fig2_10(cfg, out, sfx, plt, times, results, shuffle: bool) -> None:  # noqa: ANN001
    t = time.perf_counter()
    mmp_c = ex.select_mmp_c(cfg)
    gen = fg.generalization(cfg, mmp_c=mmp_c, shuffle=shuffle)
    times["fig 2.10"] = time.perf_counter() - t
    fig, axes = plt.subplots(1, 3, figsize=(14, 4), sharey=True)
    styles = {"TPP pre-trained": "b-", "TPP untrained": "b--", "MMP-online pre-trained": "g-",
              "MMP-online untrained": "g--", "Manual": "k:"}
    for ax, setting in zip(axes, ex.SETTINGS, strict=True):
        _plot(ax, gen[setting], list(styles), styles)
        ax.set_title(setting)
    axes[0].set_ylabel("nDCG@3")
    axes[0].legend(fontsize=8)
    fig.suptitle("Fig. 2.10 analogue: generalization to new tasks (simulated users"
                 + (f", labelled pools of {cfg.pool} x {cfg.candidates})" if cfg.pool else
                    ", fresh candidates)"))
    fig.tight_layout()
    fig.savefig(out / f"coactive_fig2_10{sfx}.png", dpi=110)
    plt.close(fig)
    print(f"Fig. 2.10 (nDCG@3 at feedback 1 / mean over {cfg.iterations}, ± s.e. over "
          f"{len(cfg.seeds)} seeds, {_order(cfg, shuffle)}; "
          f"MMP-online C = {mmp_c:g} from the training world):")
    for setting in ex.SETTINGS:
        print(f"  {setting}:")
        for n in styles:
            c = gen[setting][n]
            first = c.get("first", (c["mean"][0], c["se"][0]))
            avg = c.get("avg", (float(np.mean(c["mean"])), float("nan")))
            print(f"    {n:<24} {_pm(first)} / {_pm(avg)}   last 5 "
                  f"{np.mean(c['mean'][-5:]):.3f}")
        for line in paired_lines(gen[setting], PAIRS["fig2_10"]):
            print(line)
    results.update(fig2_10=gen, mmp_c=mmp_c)


def _fig2_11(cfg, out, sfx, plt, times, results, shuffle: bool) -> None:  # noqa: ANN001, ARG001
    t = time.perf_counter()
    fb = fg.feedback_types(cfg)
    times["fig 2.11"] = time.perf_counter() - t
    fig, ax = plt.subplots(figsize=(6, 4))
    _plot(ax, fb)
    ax.set_ylabel("nDCG@1")
    ax.set_title("Fig. 2.11 analogue: feedback types, untrained TPP")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / f"coactive_fig2_11{sfx}.png", dpi=110)
    plt.close(fig)
    weakest = "approximate-argmax"
    print(f"Fig. 2.11 (untrained TPP, nDCG@1 at feedback 1 / mean over {cfg.iterations} ± s.e. "
          f"over {len(cfg.seeds)} seeds; feedbacks until the 3-feedback moving average stays "
          f">= {fb[weakest].get('level', 0.85)}; measured alpha, mean slack; paired difference "
          f"of the mean to {weakest}):")
    for kind, c in fb.items():
        diff = (np.array(c["seed_avg"]) - np.array(fb[weakest]["seed_avg"])
                if "seed_avg" in c else np.zeros(1))
        avg = c.get("avg", (float(np.mean(c["mean"])), float("nan")))
        first = c.get("first", (c["mean"][0], c["se"][0]))
        print(f"  {kind:<26} {_pm(first)} / {_pm(avg)}  reach {c.get('reach')}  "
              f"alpha {c['alpha']:.3f}  slack {c['slack']:.3f}  vs {weakest} "
              f"{_pm(ex.mean_se(diff))}")
    results.update(fig2_11=fb)


def _fig2_12(cfg, out, sfx, plt, times, results, shuffle: bool) -> None:  # noqa: ANN001
    t = time.perf_counter()
    oracle = fg.oracle_crossover(cfg, shuffle=shuffle)
    times["fig 2.12"] = time.perf_counter() - t
    fig, ax = plt.subplots(figsize=(6, 4))
    _plot(ax, oracle, ["Oracle-SVM", "TPP untrained", "TPP pre-trained"])
    ax.set_ylabel("nDCG@1")
    ax.set_title("Fig. 2.12 analogue: TPP vs Oracle-SVM on new tasks")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / f"coactive_fig2_12{sfx}.png", dpi=110)
    plt.close(fig)
    o = oracle["Oracle-SVM"]
    print(f"Fig. 2.12 (nDCG@1 mean over {cfg.iterations} feedbacks ± s.e. over "
          f"{len(cfg.seeds)} seeds, {_order(cfg, shuffle)}; Oracle-SVM C per seed, user and class {oracle['oracle_c']}):")
    print(f"  Oracle-SVM {_pm(o.get('avg', (float(np.mean(o['mean'])), float('nan'))))} (flat)")
    for name in ("TPP untrained", "TPP pre-trained"):
        c = oracle[name]
        per_task = c.get("task_crossovers")
        print(f"  {name:<16} feedback 1 {c['mean'][0]:.3f}, mean "
              f"{_pm(c.get('avg', (float(np.mean(c['mean'])), float('nan'))))}, last 10 "
              f"{np.mean(c['mean'][-10:]):.3f}; crossover (3-feedback moving average stays "
              f"above the oracle) at {c['crossover']} (paper: about 5)"
              + (f"; per task {per_task}" if per_task is not None else ""))
    for line in paired_lines(oracle, PAIRS["fig2_12"]):
        print(line)
    results.update(fig2_12=oracle)


def _regret(cfg, out, sfx, plt, times, results, shuffle: bool) -> None:  # noqa: ANN001, ARG001
    t = time.perf_counter()
    reg = fg.regret(cfg, T=60)
    times["regret"] = time.perf_counter() - t
    fig, ax = plt.subplots(figsize=(6, 4))
    for kind, r in reg.items():
        x = np.arange(1, len(r["regret"]) + 1)
        line, = ax.plot(x, r["regret"], label=f"REG_T {kind}")
        ax.plot(x, r["bound"], "--", color=line.get_color(), alpha=0.6)
    ax.set_yscale("log")
    ax.set_xlabel("T")
    ax.set_ylabel("average regret (dashed: eq. A.2 bound)")
    ax.set_title("TPP regret vs eq. A.2")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / f"coactive_regret{sfx}.png", dpi=110)
    plt.close(fig)
    print("Regret (T = 10 / 60, ± s.e. over seeds) and eq. A.2 bound:")
    for kind, r in reg.items():
        se = r.get("se", [float("nan")] * len(r["regret"]))  # the fresh protocol gives none
        print(f"  {kind:<26} REG {r['regret'][9]:.2f}±{se[9]:.2f} / "
              f"{r['regret'][-1]:.2f}±{se[-1]:.2f}   bound {r['bound'][9]:.1f} / "
              f"{r['bound'][-1]:.1f}   ratio at 60 {r['bound'][-1] / r['regret'][-1]:.0f}; "
              f"REG_T <= bound at every T: "
              f"{all(g <= b for g, b in zip(r['regret'], r['bound'], strict=True))}")
    results.update(regret=reg)


def _pool_diagnostic(name: str, run: Any, title: str, width: int, cfg: Any, times: dict,
                     results: dict) -> None:
    """Run a diagnostic of the pool protocol (transfer, adaptation) and print its rows."""
    if not cfg.pool:
        print(f"{name}: a diagnostic of the pool protocol only (--pool > 0)")
        return
    t = time.perf_counter()
    rows = run(cfg)
    times[name] = time.perf_counter() - t
    print(title)
    for row, ms in rows.items():
        print(f"  {row:<{width}} {_pm(ms)}")
    results[name] = rows


def _transfer(cfg, out, sfx, plt, times, results, shuffle: bool) -> None:  # noqa: ANN001, ARG001
    _pool_diagnostic("transfer", fg.transfer,
                     f"Transfer to Fig. 2.12's new tasks (nDCG@1 of the first ranking, ± s.e. over "
                     f"{len(cfg.seeds)} seeds; pre-training / labels: {fg.PRETRAIN_TASKS} other "
                     "tasks):", 58, cfg, times, results)


def _adaptation(cfg, out, sfx, plt, times, results, shuffle: bool) -> None:  # noqa: ANN001, ARG001
    _pool_diagnostic("adaptation", fg.adaptation,
                     f"Adaptation on Fig. 2.12's new tasks (TPP, nDCG@1, ± s.e. over "
                     f"{len(cfg.seeds)} seeds; pre-trained weights rescaled: the same first "
                     "ranking, another step size):", 52, cfg, times, results)


if __name__ == "__main__":
    main()
