"""Table 3.1 analogue: misclassification rate (and nDCG@3) of PlanIt and the baselines.

112 rooms (planners.navigation.scene, half bedrooms, half living rooms; saved as scene files
under bench/results/planit_scenes/ unless --no-scenes), 22 trajectories per room each
labelled by one simulated crowd labeller (learners.planit.crowd: hidden ground truth, 20%
careless labellers). Within-env: 5-fold over the rooms of one kind; cross-env: train on the
other kind. The EM background weight is chosen on an inner split of the training rooms only.
Each cell is the mean over test rooms and seeds, with the standard error over test rooms
(all seeds pooled). The published Table 3.1 is printed beside. Then a Fig. 3.12 analogue
(parameter recovery error against the crowd's truth as the number of labelled rooms grows)
and a PNG of the learned and the true heatmaps (Fig. 3.5 style).

    .venv/bin/python bench/planit_table.py                 # seeds 0 1 2 (a few minutes)
    .venv/bin/python bench/planit_table.py --quick         # 24 rooms, 1 seed
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from learners.planit.crowd import TRUE_MODEL, Crowd  # noqa: E402
from learners.planit.em import recovery_error  # noqa: E402
from learners.planit.experiments import PUBLISHED, label_dataset, learn, run_table  # noqa: E402
from learners.planit.model import canonical_heatmap  # noqa: E402
from planners.navigation.scene import ACTIVITIES, make_dataset, save_dataset  # noqa: E402

OUT = ROOT / "bench" / "results"
METHODS = ("Chance", "MCP", "MCC", "HIC", "HICMCC", "TPP", "Ours within-env", "Ours cross-env")


def _cell(xs: list[float]) -> str:
    if not xs:
        return "   -        "
    return f"{np.mean(xs):.2f} ({np.std(xs, ddof=1) / np.sqrt(len(xs)):.2f})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--rooms", type=int, default=112)
    ap.add_argument("--per-room", type=int, default=22)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--no-scenes", action="store_true")
    args = ap.parse_args()
    if args.quick:
        args.seeds, args.rooms, args.per_room = [0], 24, 10
    t0 = time.perf_counter()
    cells: dict[tuple[str, str], dict[str, list[float]]] = {}
    for seed in args.seeds:
        scenes = make_dataset(args.rooms, seed)
        if seed == args.seeds[0] and not args.no_scenes and not args.quick:
            save_dataset(scenes, OUT / "planit_scenes")
        labels = label_dataset(scenes, args.per_room, Crowd(seed=seed), seed)
        table = run_table(scenes, labels, folds=5, seed=seed)
        for kind, settings in table.items():
            for setting, scored in settings.items():
                for method in scored.miscls:
                    name = method if method != "Ours" else f"Ours {setting}-env"
                    c = cells.setdefault((kind, name), {"miscls": [], "ndcg1": [],
                                                        "ndcg3": []})
                    c["miscls"] += scored.miscls[method]
                    c["ndcg1"] += scored.ndcg1.get(method, [])
                    c["ndcg3"] += scored.ndcg3.get(method, [])
        print(f"seed {seed} done at {time.perf_counter() - t0:.0f} s", flush=True)
    print(f"\nTable 3.1 analogue: misclassification rate (standard error); {args.rooms} rooms, "
          f"{args.per_room} labelled trajectories each, seeds {args.seeds}")
    print(f"{'Algorithm':<17}{'bedroom ours':>14}{'published':>12}{'living ours':>14}"
          f"{'published':>12}{'nDCG@3 bed':>12}{'nDCG@3 liv':>12}")
    rows = {}
    for m in METHODS:
        pub = PUBLISHED[m]
        b, lv = cells.get(("bedroom", m)), cells.get(("living_room", m))
        pubs = [f"{p[0]:.2f} ({p[1]:.2f})" if p[1] else f"{p[0]:.2f} (-)" for p in pub]
        nd = [f"{np.mean(c['ndcg3']):.3f}" if c and c["ndcg3"] else "-" for c in (b, lv)]
        print(f"{m:<17}{_cell(b['miscls'] if b else []):>14}{pubs[0]:>12}"
              f"{_cell(lv['miscls'] if lv else []):>14}{pubs[1]:>12}{nd[0]:>12}{nd[1]:>12}")
        rows[m] = {k: {"miscls": float(np.mean(c["miscls"])), "n": len(c["miscls"]),
                       "ndcg1": float(np.mean(c["ndcg1"])), "ndcg3": float(np.mean(c["ndcg3"]))}
                   for k, c in (("bedroom", b), ("living_room", lv)) if c}
    print("(TPP: Alg. 1's update on chapter-2-style navigation features, coactive feedback "
          "in a quarter of the training rooms; learners.planit.experiments.TPPBaseline)")

    print("\nFig. 3.12 analogue: recovery error vs labelled rooms (seed 0; mu in rad, others "
          "mean |log ratio|)")
    scenes = make_dataset(args.rooms, args.seeds[0])
    labels = label_dataset(scenes, args.per_room, Crowd(seed=args.seeds[0]), args.seeds[0])
    order = [scenes[i] for i in np.random.default_rng(9).permutation(len(scenes))]
    recovery = {}
    model = None
    for n in sorted({max(4, args.rooms // 16), args.rooms // 4, args.rooms}):
        model = learn(order[:n], labels, 0.05)
        err = recovery_error(model, TRUE_MODEL)
        recovery[n] = err
        print(f"  {n:>4} rooms ({sum(len(labels[s.name]) for s in order[:n]):>5} labelled "
              f"trajectories): " + ", ".join(f"{k} {v:.3f}" for k, v in err.items()))
    wall = time.perf_counter() - t0
    print(f"\nwall time {wall:.0f} s, load average {os.getloadavg()[0]:.1f}")
    if model is not None and not args.quick:
        _heatmaps(model, OUT / "planit_heatmaps.png")
        _ndcg_plot(cells, OUT / "planit_fig3_11.png")
        (OUT / "planit_table.json").write_text(json.dumps(
            {"seeds": args.seeds, "rooms": args.rooms, "per_room": args.per_room,
             "table": rows, "recovery": recovery, "wall_s": round(wall, 1)}, indent=1))


def _heatmaps(model: object, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(ACTIVITIES), figsize=(2.2 * len(ACTIVITIES), 4.6))
    for j, kind in enumerate(ACTIVITIES):
        for i, (label, m) in enumerate((("learned", model), ("truth", TRUE_MODEL))):
            ax = axes[i, j]
            ax.imshow(canonical_heatmap(m.affordances[kind]), origin="lower",  # type: ignore[attr-defined]
                      extent=(-1, 1, -1, 1), cmap="jet")
            ax.plot([0], [0], "wo")
            ax.set_title(f"{kind} ({label})", fontsize=8)
            ax.set_xticks([])
            ax.set_yticks([])
    fig.suptitle("PlanIt affordances: human at the centre facing right, object 1 m ahead")
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def _ndcg_plot(cells: dict[tuple[str, str], dict[str, list[float]]], path: Path) -> None:
    """Fig. 3.11 analogue: nDCG@1 and @3 per method, standard error bars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6), sharey=True)
    for ax, kind in zip(axes, ("bedroom", "living_room"), strict=True):
        names = [m for m in METHODS if (kind, m) in cells]
        for j, key in enumerate(("ndcg1", "ndcg3")):
            vals = [cells[(kind, m)][key] for m in names]
            ax.bar(np.arange(len(names)) + 0.4 * j, [np.mean(v) for v in vals], 0.4,
                   yerr=[np.std(v, ddof=1) / np.sqrt(len(v)) for v in vals],
                   label=f"nDCG@{key[-1]}")
        ax.set_xticks(np.arange(len(names)) + 0.2, names, rotation=30, fontsize=7)
        ax.set_title(kind.replace("_", " "))
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=90)


if __name__ == "__main__":
    main()
