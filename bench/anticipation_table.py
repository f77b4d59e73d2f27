"""Table 4.1 / 4.3 analogue: maneuver anticipation on the real Brain4Cars features.

Every method through one evaluation (learners.anticipation.experiment): stratified 5-fold CV
over all events (fold seed = run seed), a stratified 20 % validation part of each training
fold, augmentation + class balancing on the rest. **nested**: epoch and p_th chosen by F1 on
the validation part; **authors**: both chosen on the test fold (the released scripts'
protocol, optimistic), from the same trained models. Mean +- standard error over folds x
seeds; the published numbers (dissertation Tables 4.1 / 4.3) beside them. Writes
bench/results/anticipation_table.json, anticipation_f1_pth.png (Fig. 4.13) and
anticipation_confusion.png (Fig. 4.12, F-RNN-EL, nested).

    .venv/bin/python bench/anticipation_table.py                    # all maneuvers, 13-dim
    .venv/bin/python bench/anticipation_table.py --setting all-16 --methods frnn_el
    .venv/bin/python bench/anticipation_table.py --rnn-seeds 0,1,2  # RNNs over 3 seeds
    .venv/bin/python bench/anticipation_table.py --quick            # 2 folds, tiny nets
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from learners.anticipation.data import load  # noqa: E402
from learners.anticipation.evaluate import THRESHOLDS, anticipate, scores  # noqa: E402
from learners.anticipation.experiment import METHODS, run_cv, summarize  # noqa: E402

RNN_KINDS = ("simple_rnn", "frnn_ul", "frnn_el")
CONFUSION_PANELS = ("iohmm", "aio_hmm", "frnn_el")
"""Fig. 4.12's panels (a)-(c), drawn for the methods a run has."""

# dissertation Table 4.1 (13-dim, KLT) and 4.3 (16-dim, 3D head pose): Pr, Re, time (s)
PUBLISHED = {
    "all-13": {"chance": (20.0, 20.0, None), "svm": (43.7, 37.7, 1.20),
               "random_forest": (51.9, 27.7, 1.20), "hmm_e": (63.9, 60.2, 3.26),
               "hmm_f": (64.2, 36.8, 2.61), "hmm_ef": (67.8, 67.7, 3.72),
               "iohmm": (74.2, 71.2, 3.83), "aio_hmm": (77.4, 71.2, 3.53),
               "simple_rnn": (78.0, 71.1, 3.15), "frnn_ul": (82.2, 75.9, 3.75),
               "frnn_el": (84.5, 77.1, 3.58)},
    "lane-13": {"chance": (33.3, 33.3, None), "svm": (73.7, 57.8, 2.40),
                "random_forest": (71.2, 53.4, 3.00), "hmm_e": (75.0, 60.4, 3.46),
                "hmm_f": (76.4, 75.2, 3.62), "hmm_ef": (80.9, 79.6, 3.61),
                "iohmm": (81.6, 79.6, 3.98), "aio_hmm": (83.8, 79.2, 3.80),
                "simple_rnn": (85.4, 86.0, 3.53),
                "frnn_ul": (92.7, 84.4, 3.46), "frnn_el": (88.2, 86.0, 3.42)},
    "turns-13": {"chance": (33.3, 33.3, None), "svm": (64.7, 47.2, 2.40),
                 "random_forest": (68.6, 44.4, 1.20), "hmm_e": (74.4, 66.6, 4.04),
                 "hmm_f": (75.6, 60.1, 3.58), "hmm_ef": (73.5, 75.3, 4.53),
                 "iohmm": (77.6, 75.9, 4.42), "aio_hmm": (80.8, 75.2, 4.16),
                 "simple_rnn": (75.2, 75.3, 3.68),
                 "frnn_ul": (81.2, 78.6, 3.94), "frnn_el": (83.8, 79.9, 3.78)},
    # Table 4.3 has F-RNN-EL only (its AIO-HMM 77.4 / 71.2 is on the 13-dim features)
    "all-16": {"frnn_el": (90.5, 87.4, 3.16)},
}
# dissertation Table 4.2: false positive predictions (%) per setting
_FPP = {"svm": (15.3, 13.3, 24.0), "random_forest": (16.2, 12.9, 17.5),
        "hmm_e": (36.2, 33.3, 63.8), "hmm_f": (23.1, 23.3, 11.5), "hmm_ef": (30.0, 21.2, 40.7),
        "iohmm": (28.4, 25.0, 40.0), "aio_hmm": (24.6, 20.0, 30.7),
        "simple_rnn": (16.2, 16.7, 19.2), "frnn_ul": (19.2, 25.0, 21.5),
        "frnn_el": (10.8, 23.3, 27.7)}
FPP_PUBLISHED = {s: {m: v[i] for m, v in _FPP.items()}
                 for i, s in enumerate(("lane-13", "turns-13", "all-13"))}
OUT = ROOT / "bench" / "results"


def _cell(s: dict[str, tuple[float, float]], key: str, pct: bool = True) -> str:
    m, se = s[key]
    return f"{100 * m:.1f}±{100 * se:.1f}" if pct else f"{m:.2f}±{se:.2f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--setting", default="all-13", choices=sorted(PUBLISHED))
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--rnn-seeds", default=None,
                    help="seeds of the RNN methods (default: --seeds), e.g. 0,1,2")
    ap.add_argument("--road-hidden", type=int, default=0,
                    help="F-RNN road-stream LSTM size; 0 = road features into the fusion layer")
    ap.add_argument("--iohmm-covariance", default="full", choices=("full", "diag"),
                    help="(A)IO-HMM emission covariance (diag: the first version's)")
    ap.add_argument("--iohmm-min-vars", default="0.01,0.03,0.1,0.3",
                    help="(A)IO-HMM emission variance floors, chosen like the states "
                         "(0.01 alone: the first version's)")
    ap.add_argument("--augment", default="window", choices=("window", "subset"),
                    help="training sub-sequences: the authors' contiguous runs after step 0 "
                         "(window) or the first version's ordered subsets (subset)")
    ap.add_argument("--epochs", type=int, default=60)
    ap.add_argument("--copies", type=int, default=4)
    ap.add_argument("--quick", action="store_true", help="2 folds, small nets, 4 epochs")
    ap.add_argument("--out", default=str(OUT / "anticipation_table.json"))
    ap.add_argument("--figures-from", metavar="JSON",
                    help="only redraw the PNGs of an earlier run from its JSON")
    ap.add_argument("--fpp-from", metavar="JSON", nargs="+",
                    help="only print Table 4.2 (fpp rates) from earlier runs' JSON")
    ap.add_argument("--compare", metavar="JSON", nargs="+",
                    help="only pool earlier runs' JSON (e.g. one per method or seed) and "
                         "print each method's numbers and F-RNN-EL's paired F1 differences")
    args = ap.parse_args(argv)
    if args.compare:
        compare([Path(p) for p in args.compare])
        return 0
    if args.fpp_from:
        fpp_from([Path(p) for p in args.fpp_from])
        return 0
    if args.figures_from:
        figures_from(Path(args.figures_from))
        print(f"redrew the figures of {args.figures_from}")
        return 0
    setting, dims = args.setting.split("-")
    ds = load(setting, int(dims))
    methods = [m for m in args.methods.split(",") if m]
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        ap.error(f"unknown methods {unknown}; known: {', '.join(METHODS)}")
    seeds = [int(s) for s in args.seeds.split(",")]
    rnn_seeds = [int(s) for s in (args.rnn_seeds or args.seeds).split(",")]
    cfg = {"folds": 2 if args.quick else 5, "epochs": 4 if args.quick else args.epochs,
           "hidden": 8 if args.quick else 64, "fusion": 8 if args.quick else 64,
           "road_hidden": args.road_hidden, "augment": args.augment,
           "eval_every": 2 if args.quick else 5, "copies": 1 if args.quick else args.copies,
           "iohmm_states": (2,) if args.quick else (2, 3, 4),
           "iohmm_iters": 5 if args.quick else 40, "iohmm_covariance": args.iohmm_covariance,
           "iohmm_min_vars": (0.1,) if args.quick else
           tuple(float(v) for v in args.iohmm_min_vars.split(","))}
    sizes: dict[str, int] = {}
    if any(m in RNN_KINDS for m in methods):
        import torch

        from learners.anticipation.models import build_rnn, n_parameters

        torch.set_num_threads(1)  # a shared machine; the small nets gain nothing from more
        sizes = {m: n_parameters(build_rnn(m, ds.X.shape[2], len(ds.classes), ds.inside,
                                           ds.outside, cfg["hidden"], cfg["fusion"],
                                           cfg["road_hidden"]))
                 for m in methods if m in RNN_KINDS}
    t0 = time.perf_counter()
    results: dict[str, dict] = {}
    curves: dict[str, list[float]] = {}
    conf = None
    print(f"{ds.name}: {ds.y.size} events {ds.counts()}; config {cfg}; seeds {seeds}, RNN "
          f"seeds {rnn_seeds}; parameters {sizes}", flush=True)
    for m in methods:
        nested, authors, released, wall = [], [], [], 0.0
        probs, ys, first_conf = [], [], None
        m_seeds = rnn_seeds if m in RNN_KINDS else seeds
        for seed in m_seeds:
            r = run_cv(ds, m, cfg, seed=seed)
            nested += r.nested
            authors += r.authors
            released += r.released
            wall += r.wall_s
            if first_conf is None and r.confusion is not None:
                first_conf = r.confusion.tolist()
            probs += r.test_probs
            ys += r.test_y
            if m == "frnn_el" and seed == m_seeds[0]:
                conf = r.confusion
        P, Y = np.concatenate(probs), np.concatenate(ys)
        curves[m] = [scores(Y, *anticipate(P, p))["f1"] for p in THRESHOLDS]
        # argmax accuracy after each step, pooled nested test folds: how early a model knows
        step_acc = [float(v) for v in (P.argmax(-1) == Y[:, None]).mean(0)]
        results[m] = {"nested": summarize(nested), "authors": summarize(authors),
                      "released": summarize(released), "folds_nested": nested,
                      "folds_authors": authors, "folds_released": released, "wall_s": wall,
                      "seeds": m_seeds, "parameters": sizes.get(m), "step_accuracy": step_acc,
                      "confusion_first_seed": first_conf}
        sn, sa = results[m]["nested"], results[m]["authors"]
        print(f"  {m:<14} nested Pr {_cell(sn, 'precision')} Re {_cell(sn, 'recall')} "
              f"t {_cell(sn, 'time_to_maneuver_s', False)} | authors Pr "
              f"{_cell(sa, 'precision')} Re {_cell(sa, 'recall')} | F1 nested "
              f"{_cell(sn, 'f1')} authors {_cell(sa, 'f1')} | chosen p_th "
              f"{sorted({r['p_th'] for r in nested})} epoch/variant "
              f"{sorted({r['epoch'] for r in nested})} ({len(m_seeds)} seeds, {wall:.0f} s); "
              f"accuracy after each step {' '.join(f'{v:.2f}' for v in step_acc)}",
              flush=True)
    total = time.perf_counter() - t0
    pub = PUBLISHED[args.setting]
    print(f"\nTable 4.1 analogue, {args.setting} ({ds.y.size} events), seeds {seeds} (RNNs "
          f"{rnn_seeds}), "
          f"{cfg['folds']}-fold; mean±s.e. over folds x seeds; wall {total:.0f} s")
    print("| method | nested Pr (%) | nested Re (%) | nested time (s) | authors' Pr | "
          "authors' Re | paper Pr | paper Re | paper time |")
    print("|---|---|---|---|---|---|---|---|---|")
    for m in [*methods, *[k for k in pub if k not in methods]]:
        p = pub.get(m)
        ptxt = (f"{p[0]} | {p[1]} | {p[2] if p[2] is not None else '-'}" if p
                else "- | - | -")
        if m in results:
            sn, sa = results[m]["nested"], results[m]["authors"]
            print(f"| {m} | {_cell(sn, 'precision')} | {_cell(sn, 'recall')} | "
                  f"{_cell(sn, 'time_to_maneuver_s', False)} | {_cell(sa, 'precision')} | "
                  f"{_cell(sa, 'recall')} | {ptxt} |")
        else:
            print(f"| {m} | not run | | | | | {ptxt} |")
    print("\nThe released scripts' metric (per-maneuver precision / recall averaged over the "
          "maneuvers); released = epoch and p_th chosen by that macro F1 on the test fold")
    print("| method | nested macro Pr | nested macro Re | released Pr | released Re | "
          "released time | paper Pr | paper Re |")
    print("|---|---|---|---|---|---|---|---|")
    for m in methods:
        sn, sr = results[m]["nested"], results[m]["released"]
        p = pub.get(m)
        ptxt = f"{p[0]} | {p[1]}" if p else "- | -"
        print(f"| {m} | {_cell(sn, 'macro_precision')} | {_cell(sn, 'macro_recall')} | "
              f"{_cell(sr, 'macro_precision')} | {_cell(sr, 'macro_recall')} | "
              f"{_cell(sr, 'macro_time_s', False)} | {ptxt} |")
    fpp_pub = FPP_PUBLISHED.get(args.setting, {})
    print("\nTable 4.2 analogue: false positive predictions, % of the driving straight events "
          "given a maneuver")
    print("| method | nested fpp | authors' fpp | paper fpp |")
    print("|---|---|---|---|")
    for m in methods:
        print(f"| {m} | {_cell(results[m]['nested'], 'fpp_rate')} | "
              f"{_cell(results[m]['authors'], 'fpp_rate')} | {fpp_pub.get(m, '-')} |")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"setting": args.setting, "seeds": seeds,
                               "rnn_seeds": rnn_seeds, "config": cfg,
                               "wall_s": total, "results": results, "published": pub,
                               "f1_vs_pth": {"thresholds": THRESHOLDS, **curves},
                               "confusion_frnn_el": conf.tolist() if conf is not None
                               else None, "classes": ds.classes}, indent=1))
    figures_from(out)
    print(f"wrote {out}")
    return 0


def _figures(stem: Path, classes: tuple[str, ...], curves: dict[str, list[float]],
             confusions: dict[str, Any], seeds: dict[str, int],
             thresholds: list[float]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5))
    for m, f1 in curves.items():
        ax.plot(thresholds, [100 * v for v in f1], marker="o", ms=3, label=m)
    ax.set_xlabel("prediction threshold p_th")
    ax.set_ylabel("F1 (%) on test folds")
    ax.set_title("F1 vs p_th (Fig. 4.13 analogue)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(f"{stem}_f1_pth.png", dpi=120)
    plt.close(fig)
    shown = [m for m in CONFUSION_PANELS if confusions.get(m) is not None]
    if not shown:
        return
    fig, axes = plt.subplots(1, len(shown), figsize=(4.3 * len(shown), 4.2), squeeze=False)
    for ax, m in zip(axes[0], shown, strict=True):
        conf = np.asarray(confusions[m], dtype=float)
        norm = conf / np.maximum(conf.sum(1, keepdims=True), 1)
        ax.imshow(norm, cmap="Blues", vmin=0, vmax=1)
        for i in range(len(classes)):
            for j in range(len(classes)):
                ax.text(j, i, f"{norm[i, j]:.2f}", ha="center", va="center", fontsize=8)
        ax.set_xticks(range(len(classes)), classes, rotation=45, fontsize=8)
        ax.set_yticks(range(len(classes)), classes, fontsize=8)
        ax.set_xlabel("predicted (end_action = no prediction)")
        ax.set_ylabel("true")
        ax.set_title(f"{m}, nested, seed {seeds.get(m, 0)}", fontsize=9)
    fig.suptitle("Fig. 4.12 analogue: rows true, columns predicted", fontsize=10)
    fig.tight_layout()
    fig.savefig(f"{stem}_confusion.png", dpi=120)
    plt.close(fig)


def compare(paths: list[Path]) -> None:
    """Pool the fold runs of each method over several JSONs (keyed by seed, so runs of the
    same folds pair up) and print F-RNN-EL minus each other method, paired."""
    runs: dict[str, dict[int, list[dict]]] = {}
    for path in paths:
        for m, r in json.loads(path.read_text())["results"].items():
            seeds = r.get("seeds") or [0]
            k = len(r["folds_nested"]) // len(seeds)
            for i, seed in enumerate(seeds):
                for proto in ("folds_nested", "folds_authors"):
                    runs.setdefault(m, {}).setdefault(seed, []).extend(
                        # runs from before fpp_rate was a metric lack it (not printed here)
                        {"fpp_rate": float("nan"), **row, "proto": proto}
                        for row in r[proto][i * k:(i + 1) * k])
    print("| method | seeds | protocol | Pr | Re | F1 | time (s) |")
    print("|---|---|---|---|---|---|---|")
    for m, by_seed in runs.items():
        for proto in ("folds_nested", "folds_authors"):
            rows = [row for seed in sorted(by_seed) for row in by_seed[seed]
                    if row["proto"] == proto]
            sm = summarize(rows)
            print(f"| {m} | {sorted(by_seed)} | {proto[6:]} | {_cell(sm, 'precision')} | "
                  f"{_cell(sm, 'recall')} | {_cell(sm, 'f1')} | "
                  f"{_cell(sm, 'time_to_maneuver_s', False)} |")
    if "frnn_el" not in runs:
        return
    for other in [m for m in runs if m != "frnn_el"]:
        common = sorted(set(runs["frnn_el"]) & set(runs[other]))
        for proto in ("folds_nested", "folds_authors"):
            a, b = ([row["f1"] for s_ in common for row in runs[m][s_] if row["proto"] == proto]
                    for m in ("frnn_el", other))
            d = np.array(a) - np.array(b)
            se = d.std(ddof=1) / np.sqrt(d.size) if d.size > 1 else 0.0
            print(f"F-RNN-EL - {other}, {proto[6:]}, seeds {common}: F1 {d.mean():+.3f}"
                  f"±{se:.3f} (EL above in {(d > 0).sum()} of {d.size})")


def fpp_from(paths: list[Path]) -> None:
    """Table 4.2 from runs saved before ``fpp_rate`` was a metric: each fold's fpp count over
    its driving straight events (the folds rebuilt from the run's setting and seeds)."""
    from learners.anticipation.data import stratified_folds

    print("| setting | method | nested fpp (%) | authors' fpp (%) | paper fpp (%) |")
    print("|---|---|---|---|---|")
    for path in paths:
        d = json.loads(path.read_text())
        setting, dims = d["setting"].split("-")
        ds = load(setting, int(dims))
        k = int(d["config"].get("folds", 5))
        pub = FPP_PUBLISHED.get(d["setting"], {})
        for m, r in d["results"].items():
            straight = [int((ds.y[f] == 0).sum()) for seed in r.get("seeds") or d["seeds"]
                        for f in stratified_folds(ds.y, k, seed)]
            cells = []
            for rows in (r["folds_nested"], r["folds_authors"]):
                v = np.array([row["fpp"] / n for row, n in zip(rows, straight, strict=True)])
                se = v.std(ddof=1) / np.sqrt(v.size) if v.size > 1 else 0.0
                cells.append(f"{100 * v.mean():.1f}±{100 * se:.1f}")
            print(f"| {d['setting']} | {m} | {cells[0]} | {cells[1]} | {pub.get(m, '-')} |")


def figures_from(path: Path) -> None:
    """Redraw a run's PNGs from its JSON (no training)."""
    d = json.loads(path.read_text())
    curves = {k: v for k, v in d["f1_vs_pth"].items() if k != "thresholds"}
    res = d["results"]
    confusions = {m: r.get("confusion_first_seed") for m, r in res.items()}
    if confusions.get("frnn_el") is None and d.get("confusion_frnn_el") is not None:
        confusions["frnn_el"] = d["confusion_frnn_el"]
    seeds = {m: (r.get("seeds") or [0])[0] for m, r in res.items()}
    _figures(path.with_suffix(""), tuple(d["classes"]), curves, confusions, seeds,
             list(d["f1_vs_pth"]["thresholds"]))

if __name__ == "__main__":
    raise SystemExit(main())
