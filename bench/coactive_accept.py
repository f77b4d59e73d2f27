"""What MMP-online does when no feedback comes, and where TPP's ranks 2-3 come from (probes).

Issue 10's open question: why MMP-online is stronger here than in Table 2.1. On the
pybullet *probe* worlds 101 and 102 (never reported; C chosen on world 100, as the table's),
pool of 4 x 15, 4 users x 2 tasks per class, noisy users, click-one-to-replace-top:

1. ``accept``: both readings of Algorithm 2 when the user gives no feedback
   (docs/learners.md, "MMP-online when no feedback comes"): no example (the default) and
   the accepted top as a demonstration (``accept_top=True``, the earlier default); per
   class nDCG@1 (nDCG@3), C from world 100 and C "in hindsight" on the probe worlds, for
   the mean and for each class alone (how the chapter may have chosen it).
2. ``feedback``: per iteration 1-20 and class, the share of sessions with no feedback (the
   user kept the top), for TPP and for MMP-online, and what the table averages: all 20
   iterations ("averaged over 20 feedback iterations", section 2.6.2).
3. ``ranks``: what TPP and MMP-online show at ranks 2-3: the expert labels at ranks 1-3,
   whether rank 2 / 3 ties the top's score, and how close they are to the top (L2 distance
   of the learner's standardized features, over the pool's median pairwise distance).

    .venv/bin/python bench/coactive_accept.py                    # all three, ~5 min
    .venv/bin/python bench/coactive_accept.py --quick            # world 101, 2 users x 1 task

Numbers go to ``bench/results/coactive_accept.json`` (or ``--json PATH``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from learners.coactive import experiments as ex  # noqa: E402
from learners.coactive.algorithms import TPP, MMPOnline  # noqa: E402
from learners.coactive.session import Session, run_online  # noqa: E402
from learners.coactive.users import Feedback, User  # noqa: E402
from learners.coactive.world import TASK_CLASSES, Context  # noqa: E402


class Watch:
    """A learner seen from outside: per iteration whether feedback came, and (for part 3)
    the labels, score ties and feature distances of ranks 1-3 of what it showed."""

    def __init__(self, inner: TPP | MMPOnline, user: User) -> None:
        self.inner, self.user, self.name = inner, user, inner.name
        self.given: list[bool] = []
        self.labels3: list[list[float]] = []
        self.ties: list[list[bool]] = []
        self.near: list[list[float]] = []

    def scores(self, ctx: Context) -> np.ndarray:
        s = self.inner.scores(ctx)
        order = np.lexsort((np.arange(ctx.n), -s))
        lab = self.user.labels(ctx)
        z = self.inner.features(ctx)
        dist = np.linalg.norm(z[:, None, :] - z[None, :, :], axis=2)
        typical = float(np.median(dist[np.triu_indices(ctx.n, 1)])) or 1.0
        top = order[0]
        self.labels3.append([float(lab[i]) for i in order[:3]])
        self.ties.append([bool(abs(s[i] - s[top]) <= 1e-9 * (1 + abs(s[top])))
                          for i in order[1:3]])
        self.near.append([float(dist[top, i] / typical) for i in order[1:3]])
        return s

    def update(self, ctx: Context, shown: int, feedback: Feedback) -> None:
        self.given.append(feedback.index is not None or feedback.phi is not None)
        self.inner.update(ctx, shown, feedback)

    def __getattr__(self, name: str):
        return getattr(self.inner, name)


def sessions(cfg: ex.Config, make, seeds: tuple[int, ...], tasks: range, start: int
             ) -> dict[str, list[tuple[Session, Watch]]]:
    """Per class: (session, watch) of every user x task of the worlds ``seeds``."""
    per: dict[str, list[tuple[Session, Watch]]] = {cls: [] for cls in TASK_CLASSES}
    for _, world, user in ex._runs(cfg, seeds):
        for cls in TASK_CLASSES:
            for t in tasks:
                stream = ex._task_stream(world, cls, t, cfg.iterations, start * (t + 1),
                                         pool=cfg.pool)
                watch = Watch(make(), user)
                per[cls].append((run_online(watch, user, stream, ex.REPLACE_TOP), watch))
    return per


def ndcg_row(per: dict[str, list[tuple[Session, Watch]]]) -> dict[str, list[float]]:
    """{class | mean: [nDCG@1, nDCG@3]}."""
    row = {cls: [float(np.mean([s.mean()[k] for s, _ in per[cls]])) for k in ("ndcg@1",
                                                                            "ndcg@3")]
           for cls in TASK_CLASSES}
    row["mean"] = [float(np.mean([row[c][i] for c in TASK_CLASSES])) for i in (0, 1)]
    return row


def cells(row: dict[str, list[float]]) -> str:
    return "  ".join(f"{row[c][0]:.2f} ({row[c][1]:.2f})" for c in (*TASK_CLASSES, "mean"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="world 101, 2 users x 1 task")
    ap.add_argument("--cache", type=Path, default=ROOT / "bench" / "out" / "coactive_cache")
    ap.add_argument("--json", type=Path, default=ROOT / "bench" / "results" /
                    "coactive_accept.json")
    args = ap.parse_args()
    users_n, tasks = (2, 1) if args.quick else (4, 2)
    seeds = (101,) if args.quick else (101, 102)
    cfg = ex.Config(world=ex.ManipulationWorld.name, cache_dir=str(args.cache), seeds=seeds,
                    users=users_n, candidates=15, tasks_per_class=tasks, train_seeds=(100,),
                    pool=4)
    scale = ex.learner_scale(cfg)
    t0 = time.perf_counter()
    out: dict = {"config": {**cfg.__dict__, "seeds": list(seeds)}}
    print(f"probe worlds {seeds}, {users_n} users x {tasks} tasks per class, pool 4 x 15, "
          "noisy users, replace-top; nDCG@1 (nDCG@3) manipulation / environment / human / "
          "mean")
    tpp = sessions(cfg, lambda: TPP(scale=scale), seeds, range(tasks), 10_000)
    out["TPP"] = ndcg_row(tpp)
    print(f"  {'TPP':<40} {cells(out['TPP'])}", flush=True)
    mmp_default = None
    for accept in (False, True):
        label = "accepted top as demonstration" if accept else "no feedback, no example"
        c_train = ex.select_mmp_c(replace(cfg, mmp_accept_top=accept))
        runs = {c: sessions(cfg, lambda c=c, a=accept: MMPOnline(C=c, scale=scale,
                                                                   accept_top=a),
                            seeds, range(tasks), 10_000) for c in ex.C_GRID}
        rows = {c: ndcg_row(r) for c, r in runs.items()}
        hind = max(ex.C_GRID, key=lambda c: rows[c]["mean"][0])
        per_class = {cls: max(ex.C_GRID, key=lambda c, cls=cls: rows[c][cls][0])
                     for cls in TASK_CLASSES}
        best_cls = {cls: rows[per_class[cls]][cls] for cls in TASK_CLASSES}
        best_cls["mean"] = [float(np.mean([best_cls[c][i] for c in TASK_CLASSES]))
                            for i in (0, 1)]
        out[label] = {"c_train": c_train, "c_hindsight": hind, "c_per_class": per_class,
                      "by_c": {f"{c:g}": rows[c] for c in ex.C_GRID},
                      "C from world 100": rows[c_train], "C in hindsight": rows[hind],
                      "C in hindsight per class": best_cls}
        print(f"  MMP-online, {label}:")
        pcs = "/".join(f"{per_class[c]:g}" for c in TASK_CLASSES)
        for what, row in ((f"C = {c_train:g} from world 100", rows[c_train]),
                          (f"C = {hind:g} in hindsight (mean nDCG@1)", rows[hind]),
                          (f"C per class in hindsight {pcs}", best_cls)):
            print(f"    {what:<38} {cells(row)}", flush=True)
        if not accept:
            mmp_default = runs[c_train]
        out[label]["feedback_share"] = {cls: np.mean([w.given for _, w in runs[c_train][cls]],
                                                     axis=0).tolist() for cls in TASK_CLASSES}
    out["TPP_feedback_share"] = {cls: np.mean([w.given for _, w in tpp[cls]], axis=0).tolist()
                                 for cls in TASK_CLASSES}
    print("\n2. share of sessions with feedback at iterations 1, 5, 10, 15, 20 (and over all 20)")
    for name, src in (("TPP", out["TPP_feedback_share"]),
                      ("MMP-online (no example)", out["no feedback, no example"]
                       ["feedback_share"]),
                      ("MMP-online (accepted top)", out["accepted top as demonstration"]
                       ["feedback_share"])):
        for cls in TASK_CLASSES:
            v = np.array(src[cls])
            print(f"  {name:<27} {cls:<13} " + " ".join(f"{v[i]:.2f}" for i in (0, 4, 9, 14, 19))
                  + f"   all {v.mean():.2f}")
    print("\n3. ranks 1-3 (labels; rank 2 / 3 tie the top's score; distance to the top over "
          "the pool's median pairwise distance)")
    out["ranks"] = {}
    for name, per in (("TPP", tpp), ("MMP-online", mmp_default)):
        out["ranks"][name] = {}
        for cls in TASK_CLASSES:
            w = [x for _, x in per[cls]]
            lab = np.concatenate([x.labels3 for x in w]).mean(axis=0)
            ties = np.concatenate([x.ties for x in w]).mean(axis=0)
            near = np.concatenate([x.near for x in w]).mean(axis=0)
            out["ranks"][name][cls] = {"labels_1_2_3": lab.tolist(), "tie_2_3": ties.tolist(),
                                       "distance_2_3": near.tolist()}
            print(f"  {name:<11} {cls:<13} labels {' / '.join(f'{v:.2f}' for v in lab)}  "
                  f"ties {ties[0]:.2f} / {ties[1]:.2f}  distance {near[0]:.2f} / {near[1]:.2f}")
    out["wall_s"] = time.perf_counter() - t0
    print(f"\nwall time {out['wall_s']:.1f} s")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(out, indent=1, default=float))


if __name__ == "__main__":
    main()
