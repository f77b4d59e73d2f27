"""Table 2.1 analogue: nDCG@1 (nDCG@3) averaged over 20 feedbacks, untrained, per task class.

Every learner meets each user with the same noise stream (common random numbers,
``User.fork``), and each table is followed by the paired differences TPP - X (mean ± s.e.
over seeds, and in how many seeds TPP is ahead), also in the JSON under ``paired``.

Simulated users (hidden s* = w* . phi, shared structure + personal + object / environment
specific preferences) on the pybullet manipulation world (planners.manipulation: OMPL
candidates, section 2.5's features from pybullet geometry), or with ``--world synthetic``
on the synthetic generator of learners/coactive/world.py (same dimensions). Every cell is a mean over world seeds x users x tasks with
the standard error over world seeds; MMP-online's C is chosen on training worlds (seeds 100,
101) only. The published numbers (grocery store setting on Baxter, and household on PR2)
are printed beside ours. A second table repeats TPP vs MMP-online with the weakest feedback
(approximate-argmax), and a third with waypoint corrections (an improved trajectory that is
not among the candidates and never optimal), where the chapter's explanation of MMP's
weakness (sub-optimal feedback taken as optimal demonstrations) should show most, and a
fourth with both, as the users of section 2.3.2 give them (re-rank, else zero-G).

    .venv/bin/python bench/coactive_table21.py                    # pybullet: 5 seeds x 4 users x 2 tasks
    .venv/bin/python bench/coactive_table21.py --world synthetic  # 5 seeds x 4 users x 3 tasks
    .venv/bin/python bench/coactive_table21.py --quick
    .venv/bin/python bench/coactive_table21.py --pool 0   # fresh candidates per iteration
    .venv/bin/python bench/coactive_table21.py --judgment truthful  # users never click worse
    .venv/bin/python bench/coactive_table21.py --seeds 20 --only click-one-to-replace-top

``--judgment`` is how the simulated users judge "better than the top" (users.JUDGMENTS):
``noisy`` (default: by their noisy perception of s*, so feedback is sometimes truly worse,
section 2.4's slack), ``truthful`` (only truly better ones), ``likert`` (by the expert labels).

As in the paper, whose Table 2.1 comes from expert-labelled datasets (1300 trajectories for
16 grocery tasks, 2100 for 35 household ones, i.e. 60-80 per task), a task's 20 feedbacks
re-rank the task's labelled pool: ``--pool 4`` samples of 15 OMPL candidates (60) on the
pybullet world, 2 of 30 on the synthetic one. ``--pool 0`` is the earlier protocol (fresh
candidates at every iteration), where MMP-online's examples never contradict each other.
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

from learners.coactive import experiments as ex  # noqa: E402
from learners.coactive.users import JUDGMENTS  # noqa: E402
from learners.coactive.world import TASK_CLASSES  # noqa: E402

PUBLISHED = {  # Table 2.1: nDCG@1 (nDCG@3); grocery store (Baxter) | household (PR2)
    "grocery": {
        "Geometric": [(.46, .48), (.45, .39), (.31, .30), (.40, .39)],
        "Manual": [(.61, .62), (.77, .77), (.33, .31), (.57, .57)],
        "MMP-online": [(.47, .50), (.54, .56), (.33, .30), (.45, .46)],
        "TPP": [(.88, .84), (.90, .85), (.90, .80), (.89, .83)],
    },
    "household": {
        "Geometric": [(.36, .54), (.43, .38), (.36, .27), (.38, .40)],
        "Manual": [(.53, .55), (.39, .53), (.40, .37), (.44, .48)],
        "MMP-online": [(.83, .82), (.42, .51), (.36, .33), (.54, .55)],
        "TPP": [(.93, .92), (.85, .75), (.78, .66), (.85, .78)],
    },
}
COLUMNS = (*TASK_CLASSES, "mean")


def print_table(title: str, table: dict, algorithms: tuple[str, ...]) -> None:
    print(f"\n{title}")
    head = f"{'algorithm':<11}" + "".join(f"{c + ' centric' if c != 'mean' else 'mean':>26}"
                                         for c in COLUMNS)
    print(head)
    for alg in algorithms:
        cells = []
        for c in COLUMNS:
            (m1, s1), (m3, s3) = table[alg][c]["ndcg@1"], table[alg][c]["ndcg@3"]
            cells.append(f"{m1:.2f}±{s1:.2f} ({m3:.2f}±{s3:.2f})")
        print(f"{alg:<11}" + "".join(f"{x:>26}" for x in cells))
        for setting in ("grocery", "household"):
            pub = PUBLISHED[setting].get(alg)
            if pub:
                print(f"{'  paper ' + setting[:4]:<11}" + "".join(
                    f"{f'{a:.2f} ({b:.2f})':>26}" for a, b in pub))


def print_paired(table: dict) -> None:
    """TPP - X per class and metric, paired on the same users, tasks and noise (common
    random numbers): mean ± s.e. over seeds and in how many seeds TPP is ahead."""
    paired = table.get("paired") or {}
    if not paired:
        return
    print("  paired TPP - X: nDCG@1 (nDCG@3), mean ± s.e. over seeds, [seeds TPP ahead "
          "@1/@3 of n]")
    for x in ("MMP-online", "Manual", "Geometric"):
        if x not in paired:
            continue
        cells = []
        for c in COLUMNS:
            d1, d3 = paired[x][c]["ndcg@1"], paired[x][c]["ndcg@3"]
            cells.append(f"{d1['mean']:+.2f}±{d1['se']:.2f} ({d3['mean']:+.2f}±{d3['se']:.2f})"
                         f" [{d1['ahead']}/{d3['ahead']} of {d1['seeds']}]")
        print(f"{'- ' + x:<11}" + "".join(f"{x_:>36}" for x_ in cells))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="2 seeds x 2 users x 2 tasks")
    ap.add_argument("--world", default="planners.manipulation",
                    choices=["planners.manipulation", "synthetic"],
                    help="the pybullet world's features (default) or the synthetic generator")
    ap.add_argument("--cache", type=Path, default=ROOT / "bench" / "out" / "coactive_cache",
                    help="where sampled manipulation contexts are kept between runs")
    ap.add_argument("--only", nargs="*", default=None, metavar="KIND",
                    help="only these feedback kinds' tables (default: all four)")
    ap.add_argument("--pool", type=int, default=None, metavar="SAMPLES",
                    help="samples in a task's labelled pool, re-ranked at every iteration "
                    "(default 4 on the pybullet world, 2 on the synthetic; 0: fresh "
                    "candidates at every iteration)")
    ap.add_argument("--judgment", default="noisy", choices=list(JUDGMENTS),
                    help="how the simulated users judge 'better than the top' (default noisy:"
                    " by their perception of s*, so now and then a worse one)")
    ap.add_argument("--mmp-accept-top", action="store_true",
                    help="MMP-online adds the accepted top as a demonstration when the user "
                    "gives no feedback (the other reading of Algorithm 2; default: no example)")
    ap.add_argument("--seeds", type=int, default=5, metavar="N",
                    help="world seeds 0 .. N-1 (default 5; never 100-102, the training and "
                    "probe worlds)")
    ap.add_argument("--json", type=Path, default=None, help="where the numbers go (default: "
                    "bench/results/coactive_table21[_synthetic][_JUDGMENT][_seedsN].json)")
    args = ap.parse_args()
    if not 2 <= args.seeds <= 100:
        ap.error(f"--seeds must be 2 to 100 (standard errors need two; 100-102 are the "
                 f"training and probe worlds), got {args.seeds}")
    cfg = ex.Config(world=args.world, cache_dir=str(args.cache))
    if args.world != "synthetic":  # sampling with OMPL costs ~0.4 s a context
        cfg = replace(cfg, candidates=15, tasks_per_class=2, train_seeds=(100,))
    cfg = replace(cfg, seeds=tuple(range(args.seeds)))
    if args.quick:
        cfg = replace(cfg, seeds=(0, 1), users=2, tasks_per_class=2, train_seeds=(100,))
    if args.pool is None:
        args.pool = 2 if args.world == "synthetic" else 4
    if args.pool < 0:
        ap.error(f"--pool must be 0 (fresh candidates) or a number of samples, got {args.pool}")
    cfg = replace(cfg, pool=args.pool, judgment=args.judgment,
                  mmp_accept_top=args.mmp_accept_top)
    t0 = time.perf_counter()
    total = len(cfg.seeds) * cfg.users * len(TASK_CLASSES)

    def tick(done: int, total_: int) -> None:
        print(f"\r  runs {done}/{total_}", end="", file=sys.stderr, flush=True)

    algs = ("Geometric", "Manual", "MMP-online", "TPP")
    if args.json is None:
        suffix = "_synthetic" if args.world != ex.ManipulationWorld.name else ""
        suffix += f"_{args.judgment}" if args.judgment != "noisy" else ""
        suffix += "_accept_top" if args.mmp_accept_top else ""
        suffix += f"_seeds{args.seeds}" if args.seeds != 5 and not args.quick else ""
        args.json = ROOT / "bench" / "results" / f"coactive_table21{suffix}.json"
    args.json.parent.mkdir(parents=True, exist_ok=True)
    out: dict = {"config": cfg.__dict__, "published": PUBLISHED}
    tables = {}
    for kind, key, title, which in (
            ("click-one-to-replace-top", "replace_top", "feedback: click-one-to-replace-top "
             "(nDCG@1 (nDCG@3), mean ± s.e. over seeds; MMP-online C = {c:g} from training "
             "worlds)", algs),
            ("waypoint-correction", "waypoint_correction", "feedback: waypoint-correction "
             "(zero-G: one waypoint moved in joint space, re-checked and re-featurized in "
             "pybullet: an improvement that is no candidate; MMP-online C = {c:g})",
             ("MMP-online", "TPP")),
            ("approximate-argmax", "approximate_argmax", "feedback: approximate-argmax (the "
             "weakest; MMP-online C = {c:g})", ("MMP-online", "TPP")),
            ("re-rank-or-zero-g", "re_rank_or_zero_g", "feedback: re-rank-or-zero-g (a click "
             "when one of the top three shown is better, else a zero-G correction of the top, "
             "as section 2.3.2 uses them; MMP-online C = {c:g})", ("MMP-online", "TPP"))):
        if args.only and kind not in args.only:
            continue
        tables[key] = (title, which, ex.table21(cfg, kind=kind, algorithms=which,
                                                progress=tick))
        print(file=sys.stderr)
        out[key] = tables[key][2]
        out["wall_s"] = time.perf_counter() - t0
        args.json.write_text(json.dumps(out, indent=1, default=list))  # after every table
    wall = time.perf_counter() - t0
    print(f"Table 2.1 analogue on the {cfg.world} world: {len(cfg.seeds)} world seeds x "
          f"{cfg.users} users x {cfg.tasks_per_class} tasks per class, {cfg.iterations} "
          f"feedbacks, {cfg.candidates} candidates per sample, {cfg.judgment} users, "
          + ("MMP-online takes an accepted top as a demonstration, " if cfg.mmp_accept_top
             else "")
          + (f"a labelled pool of {cfg.pool} samples per task" if cfg.pool else
             "fresh samples at every iteration") + f" ({total} user-worlds)")
    for title, which, table in tables.values():
        print_table(title.format(c=table["mmp_c"]), table, which)
        print_paired(table)
    print(f"\nwall time {wall:.1f} s")

if __name__ == "__main__":
    main()
