"""Table 3.1 analogue: misclassification rate (and nDCG@3) of PlanIt and the baselines.

112 rooms (planners.navigation.scene, half bedrooms, half living rooms, generated from the
seed; `robobrain plan navigation` docs show how to write them as scene files), 22
trajectories per room each labelled by one simulated crowd labeller (learners.planit.crowd:
hidden ground truth, 20% careless labellers). Within-env: 5-fold over the rooms of one kind;
cross-env: train on the other kind, test on every room of this kind; every method is scored
on the same test rooms in both settings. The learned model's two settings (background weight
eta_0, proximity distance cap dist_max) are chosen by 3-fold cross-validation over the
training rooms of each outer fold only (nested; learners.planit.experiments.select_settings).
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
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from learners.planit.crowd import TRUE_MODEL, Crowd  # noqa: E402
from learners.planit.em import recovery_error  # noqa: E402
from learners.planit.experiments import (  # noqa: E402
    DIST_MAX_GRID,
    ETA_0_GRID,
    PUBLISHED,
    label_dataset,
    learn,
    run_table,
)
from learners.planit.model import canonical_heatmap  # noqa: E402
from planners.navigation.scene import ACTIVITIES, make_dataset  # noqa: E402

OUT = ROOT / "bench" / "results"
METHODS = ("Chance", "MCP", "MCC", "HIC", "HICMCC", "TPP", "Ours")
KINDS = ("bedroom", "living_room")


def _se(xs: list[float]) -> float:
    return float(np.std(xs, ddof=1) / np.sqrt(len(xs))) if len(xs) > 1 else float("nan")


def _cell(xs: list[float]) -> str:
    return f"{np.mean(xs):.2f} ({_se(xs):.2f})" if xs else "-"


def _count(picks: list[dict[str, float]]) -> dict[str, int]:
    out: dict[str, int] = {}
    for p in picks:
        key = f"({p['eta_0']:g}, {p['dist_max']:g})"
        out[key] = out.get(key, 0) + 1
    return out


def _tables(cells: dict[tuple[str, str, str], dict[str, list[float]]],
            chosen: dict[str, list[dict[str, float]]], rooms: int, per_room: int,
            seeds: list[int]) -> tuple[dict[str, Any], dict[str, bool]]:
    """Print the within-env and cross-env tables; the rows and who wins, for the JSON."""
    rows: dict[str, Any] = {}
    for setting in ("within", "cross"):
        print(f"\nTable 3.1 analogue, {setting}-env: misclassification rate and nDCG@1 / @3 "
              f"(standard error over test rooms); {rooms} rooms, {per_room} "
              f"labelled trajectories each, seeds {seeds}")
        print(f"{'Algorithm':<10}" + "".join(
            f"{kind[:3] + ' ' + col:>14}" for kind in KINDS
            for col in ("miscls", "paper", "nDCG@1", "nDCG@3")))
        rows[setting] = {}
        for m in METHODS:
            pub_name = f"Ours {setting}-env" if m == "Ours" else m
            line = f"{m:<10}"
            for kind, pub in zip(KINDS, PUBLISHED[pub_name], strict=True):
                c = cells.get((setting, kind, m))
                p = f"{pub[0]:.2f} ({pub[1]:.2f})" if pub[1] else f"{pub[0]:.2f} (-)"
                line += "".join(f"{v:>14}" for v in (
                    _cell(c["miscls"] if c else []), p, _cell(c["ndcg1"] if c else []),
                    _cell(c["ndcg3"] if c else [])))
                if c:
                    rows[setting].setdefault(m, {})[kind] = {
                        **{k: float(np.mean(v)) for k, v in c.items()},
                        **{f"{k}_se": _se(v) for k, v in c.items()}, "n": len(c["miscls"])}
            print(line)
        picks = chosen[setting]
        print("settings chosen on inner folds (eta_0, dist_max): " + ", ".join(
            f"{k} x{n}" for k, n in sorted(_count(picks).items())))
    print("(TPP: Alg. 1's update on chapter-2-style navigation features, coactive feedback "
          "in a quarter of the training rooms; learners.planit.experiments.TPPBaseline. "
          "The paper's baseline rows are its only baseline numbers: they sit beside both "
          "settings.)")
    wins = {s: all(rows[s]["Ours"][k]["miscls"] < rows[s][m][k]["miscls"] and
                   rows[s]["Ours"][k]["ndcg3"] > rows[s][m][k]["ndcg3"] and
                   rows[s]["Ours"][k]["ndcg1"] > rows[s][m][k]["ndcg1"]
                   for m in METHODS if m != "Ours" for k in KINDS) for s in rows}
    print(f"learned model best on misclassification and nDCG@1 / @3 in every room kind: {wins}",
          flush=True)
    _margins(rows)
    return rows, wins


def _margins(rows: dict[str, Any]) -> None:
    """Per setting, room kind and metric: ours minus the best baseline, in standard errors of
    the difference (test rooms taken as independent)."""
    print("margin over the best baseline, in standard errors of the difference:")
    for setting, table in rows.items():
        for kind in KINDS:
            parts = []
            for metric, sign in (("miscls", -1), ("ndcg1", 1), ("ndcg3", 1)):
                base = [(m, r[kind]) for m, r in table.items() if m != "Ours" and kind in r]
                name, best = max(base, key=lambda mr: sign * mr[1][metric])
                ours = table["Ours"][kind]
                se = float(np.hypot(ours[f"{metric}_se"], best[f"{metric}_se"]))
                parts.append(f"{metric} {sign * (ours[metric] - best[metric]) / se:+.1f} "
                             f"(vs {name})")
            print(f"  {setting:<6} {kind:<12} " + ", ".join(parts))



def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--rooms", type=int, default=112)
    ap.add_argument("--per-room", type=int, default=22)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--margins-from", type=Path, help="only print the margins of a written "
                    "planit_table.json")
    args = ap.parse_args()
    if args.margins_from:
        _margins(json.loads(args.margins_from.read_text())["table"])
        return
    if args.quick:
        args.seeds, args.rooms, args.per_room = [0], 24, 10
    t0 = time.perf_counter()
    # (setting, kind, method) -> metric -> per-test-room values, all seeds pooled
    cells: dict[tuple[str, str, str], dict[str, list[float]]] = {}
    chosen: dict[str, list[dict[str, float]]] = {"within": [], "cross": []}
    for i, seed in enumerate(args.seeds):
        scenes = make_dataset(args.rooms, seed)
        labels = label_dataset(scenes, args.per_room, Crowd(seed=seed), seed)
        table = run_table(scenes, labels, folds=5, seed=seed)
        for kind, settings in table.items():
            for setting, scored in settings.items():
                chosen[setting] += [{"eta_0": c.eta_0, "dist_max": c.dist_max} for c in
                                    scored.chosen]
                for method in scored.miscls:
                    c = cells.setdefault((setting, kind, method),
                                         {"miscls": [], "ndcg1": [], "ndcg3": []})
                    c["miscls"] += scored.miscls[method]
                    c["ndcg1"] += scored.ndcg1.get(method, [])
                    c["ndcg3"] += scored.ndcg3.get(method, [])
        print(f"\nseed {seed} done at {time.perf_counter() - t0:.0f} s (tables: seeds so far)",
              flush=True)
        rows, wins = _tables(cells, chosen, args.rooms, args.per_room, args.seeds[:i + 1])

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
             "selection": "nested: 3 inner folds of each outer fold's training rooms",
             "grids": {"eta_0": list(ETA_0_GRID), "dist_max": list(DIST_MAX_GRID)},
             "chosen": {k: _count(v) for k, v in chosen.items()}, "table": rows,
             "wins": wins, "recovery": recovery, "wall_s": round(wall, 1)}, indent=1))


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


def _ndcg_plot(cells: dict[tuple[str, str, str], dict[str, list[float]]], path: Path) -> None:
    """Fig. 3.11 analogue: nDCG@1 and @3 per method, per setting and room kind, standard
    error bars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 6.4), sharey=True)
    for row, setting in enumerate(("within", "cross")):
        for ax, kind in zip(axes[row], KINDS, strict=True):
            names = [m for m in METHODS if (setting, kind, m) in cells]
            for j, key in enumerate(("ndcg1", "ndcg3")):
                vals = [cells[(setting, kind, m)][key] for m in names]
                ax.bar(np.arange(len(names)) + 0.4 * j, [np.mean(v) for v in vals], 0.4,
                       yerr=[_se(v) for v in vals], label=f"nDCG@{key[-1]}")
            ax.set_xticks(np.arange(len(names)) + 0.2, names, rotation=30, fontsize=7)
            ax.set_title(f"{kind.replace('_', ' ')}, {setting}-env", fontsize=9)
            ax.set_ylim(0.4, 1.0)
    axes[0][0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=90)


if __name__ == "__main__":
    main()
