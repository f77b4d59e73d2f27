"""Why MMP-online and TPP rank as they do: diagnostics on the *training* world (seed 100).

Nothing here is reported as a result or used to choose a setting of the reported worlds; it
measures, on the world MMP-online's C is chosen on, the two things section 2.6.2 says
decide the comparison:

1. How far from optimal the feedback is. MMP-online takes every feedback ybar as an
   optimal demonstration, i.e. as "ybar beats every candidate of its context"; the share of
   those constraints that are true under the user's s* is printed per feedback kind, with
   the mean rank of ybar among the candidates (0 = the user's best) and how often ybar is
   the best. TPP only needs s*(ybar) > s*(y_top), which every re-rank click and correction
   satisfies here.
2. Feature units. Raw pybullet features span 1e-4 (spectral powers) to ~3 (angles); both
   learners with raw features and with features standardized by their spread on training
   contexts (``experiments.learner_scale``), MMP-online at each C of the grid.
3. Candidates per context (``--part candidates``, on the synthetic world's training seed,
   which samples in milliseconds): with more candidates, the first one better than the top
   is further from the best, and MMP's "optimal demonstration" is wrong more often.
4. The protocol (``--part protocol``): fresh candidates at every iteration vs the task's
   labelled pool re-ranked at every iteration (Table 2.1 was measured on expert-labelled
   datasets, 60-80 trajectories per task). On a pool MMP-online's demonstrations contradict
   each other (a later click on another trajectory of the same set: section 2.6.2's
   "contradictory training examples"); with fresh candidates they never can. Also the
   earlier Manual (the users' shared-structure coefficients 3.0 / 2.0) beside the one
   written from task knowledge.
5. MMP-online's solver (``--part solver``): Algorithm 2 retrains an SSVM on all feedback
   after each one; ours warm-starts and stops after ``epochs`` = 60 subgradient steps. On
   the pool, 60 vs 600 steps from scratch vs Train-SSVM solved to a duality gap
   (``ConvergedMMP``, block-coordinate Frank-Wolfe) at each C: the SSVM objective reached at
   the end of the session and nDCG@1, i.e. whether early stopping helps or hurts MMP-online.

    .venv/bin/python bench/coactive_why.py            # 4 users x 3 classes x 2 tasks
    .venv/bin/python bench/coactive_why.py --part candidates
    .venv/bin/python bench/coactive_why.py --part protocol
    .venv/bin/python bench/coactive_why.py --part solver
    .venv/bin/python bench/coactive_why.py --quick

Parts 6-8 (``--part users realizability top3``) probe why MMP-online is stronger here than
in the paper, on the pybullet training worlds 101 and 102 (C chosen on world 100, as the
table's; the best C on 101-102 "in hindsight", as the chapter chose it, beside it), pool of
4 x 15, 4 users x 2 tasks per class, click-one-to-replace-top; per class TPP's and
MMP-online's nDCG@1 (nDCG@3), and how the feedback compares with the top and the optimum:

6. ``users``: the three user models (``users.JUDGMENTS``: noisy, truthful, likert), with the
   share of feedback truly worse than the top, the share that is the user's best of the pool,
   and the measured alpha and mean slack xi_t of section 2.4 (in TPP's sessions).
7. ``realizability``: noisy users whose s* has a per-trajectory taste that no linear model
   in phi explains (``population(unexplained=)``: 0, 0.5, 1 of the linear score's spread).
8. ``top3``: the expert labels at ranks 1, 2, 3 of what TPP and MMP-online show, against the
   ideal: where TPP's nDCG@3 lags.
9. ``noise``: noisy users perceiving s* with 0.1 or 0.6 (default 0.3) of the context's score
   spread as noise: does more slack hurt MMP-online more than TPP? (to its own JSON,
   ``--json bench/results/coactive_why_noise.json``, to keep parts 6-8's)
10. ``margin``: MMP-online with a 0/1 loss instead of the L2 feature distance (truthful
   users), ranks 1-3: is the loss what puts good trajectories at ranks 2-3? (``--json
   bench/results/coactive_why_margin.json``)

    .venv/bin/python bench/coactive_why.py --part users realizability top3
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from learners.coactive import experiments as ex  # noqa: E402
from learners.coactive.algorithms import TPP, Geometric, Manual, MMPOnline, ranking  # noqa: E402
from learners.coactive.session import run_online  # noqa: E402
from learners.coactive.users import JUDGMENTS, Feedback, User  # noqa: E402
from learners.coactive.world import LIFT, TASK_CLASSES, UPRIGHT, Context  # noqa: E402

KINDS = ("click-one-to-replace-top", "click-one-from-5", "waypoint-correction",
         "approximate-argmax")


def true_scores(user: User, ctx: Context) -> np.ndarray:
    """s* of every candidate up to a constant, through the regret terms only."""
    return -np.array([user.regret_terms(ctx, j, Feedback("none", None))[0]
                      for j in range(ctx.n)])


def demonstration_quality(user: User, stream: list[Context], kind: str,
                          scale: np.ndarray) -> dict[str, list[float]]:
    """Per feedback of a TPP session: the share of MMP's constraints that hold, ybar's rank."""
    tpp = TPP(scale=scale)
    out: dict[str, list[float]] = {"holds": [], "rank": [], "best": []}
    for ctx in stream:
        order = ranking(tpp, ctx)
        top = int(order[0])
        fb = user.feedback(ctx, order, kind)
        s = true_scores(user, ctx)
        if fb.index is not None or fb.phi is not None:
            _, gain, _ = user.regret_terms(ctx, top, fb)
            s_bar = s[top] + gain
            others = [j for j in range(ctx.n) if j != fb.index]
            out["holds"].append(float(np.mean([s_bar >= s[j] - 1e-12 for j in others])))
            out["rank"].append(float(np.sum(s > s_bar + 1e-12)))
            out["best"].append(float(s_bar >= s.max() - 1e-12))
        tpp.update(ctx, top, fb)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="2 users x 1 task per class")
    ap.add_argument("--cache", type=Path, default=ROOT / "bench" / "out" / "coactive_cache")
    ap.add_argument("--part", nargs="*", default=["feedback", "units"],
                    choices=["feedback", "units", "candidates", "protocol", "solver",
                             "users", "realizability", "top3", "noise", "margin"],
                    help="which diagnostics (default: feedback and units, on the pybullet "
                    "world)")
    ap.add_argument("--json", type=Path, default=None, help="default: bench/results/"
                    "coactive_why.json (coactive_why_candidates.json for that part alone; "
                    "coactive_why_probes.json for parts 6-8)")
    args = ap.parse_args()
    only_probes = set(args.part) <= {"users", "realizability", "top3", "noise", "margin"}
    args.probe_json = args.json if args.json is not None and only_probes else (
        ROOT / "bench" / "results" / "coactive_why_probes.json")
    if args.json is None:
        alone = len(args.part) == 1 and args.part[0] not in ("feedback", "units")
        args.json = ROOT / "bench" / "results" / (
            f"coactive_why_{args.part[0]}.json" if alone else "coactive_why.json")
    if "candidates" in args.part:
        candidates(args)
    if "protocol" in args.part:
        protocol(args)
    if "solver" in args.part:
        solver(args)
    probes = [p for p in ("users", "realizability", "top3", "noise", "margin")
              if p in args.part]
    if probes:
        run_probes(args, probes)
    if {"feedback", "units"} & set(args.part):
        pybullet(args)


def candidates(args: argparse.Namespace) -> None:
    """TPP vs MMP-online (C from the grid, best on this training world) on the synthetic
    world's training seed at 15 / 30 / 60 candidates, with how often ybar is the best."""
    users_n, tasks = (2, 1) if args.quick else (4, 2)
    out: dict = {}
    print("3. candidates per context (synthetic training world 100, click-one-to-replace-top;"
          " nDCG@1 mean over 20 feedbacks):")
    print(f"  {'n':>3} {'TPP':>6} {'MMP-online (best C)':>20} {'MMP constraints true':>21} "
          f"{'ybar is the best':>17}")
    for n in (15, 30, 60):
        cfg = ex.Config(seeds=(100,), users=users_n, candidates=n, tasks_per_class=tasks,
                        train_seeds=(100,))
        scale = ex.learner_scale(cfg)
        runs = list(ex._runs(cfg, cfg.seeds))
        streams = [ex._task_stream(runs[0][1], cls, t, cfg.iterations, 50_000 + 10_000 * t)
                   for cls in TASK_CLASSES for t in range(tasks)]
        tpp = np.mean([run_online(TPP(scale=scale), u, st, ex.REPLACE_TOP).mean()["ndcg@1"]
                       for _, _, u in runs for st in streams])
        mmp = {c: np.mean([run_online(MMPOnline(C=c, scale=scale), u, st,
                                      ex.REPLACE_TOP).mean()["ndcg@1"]
                           for _, _, u in runs for st in streams]) for c in ex.C_GRID}
        c_best = max(mmp, key=mmp.get)
        q: dict[str, list[float]] = {"holds": [], "best": []}
        for _, _, u in runs:
            for st in streams:
                d = demonstration_quality(u, st, ex.REPLACE_TOP, scale)
                q["holds"] += d["holds"]
                q["best"] += d["best"]
        out[n] = {"TPP": float(tpp), "MMP-online": float(mmp[c_best]), "mmp_c": c_best,
                  "holds": float(np.mean(q["holds"])), "best": float(np.mean(q["best"]))}
        print(f"  {n:>3} {tpp:>6.3f} {mmp[c_best]:>14.3f} C={c_best:<4g} "
              f"{out[n]['holds']:>21.3f} {out[n]['best']:>17.3f}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    path = args.json if args.part == ["candidates"] else args.json.with_name(
        args.json.stem + "_candidates.json")
    path.write_text(json.dumps(out, indent=1))


class EarlierManual:
    """The Manual baseline before this change, for comparison only: ``3.0 x upright -
    2.0 x lift - length``, the coefficients of the users' shared structure (users.py)."""

    name = "Manual (users' coefficients)"

    def scores(self, ctx: Context) -> np.ndarray:
        s = -ctx.length.copy()
        if "liquid" in ctx.obj.attributes:
            s += 3.0 * ctx.phi_E[:, UPRIGHT].sum(axis=1)
        if "fragile" in ctx.obj.attributes:
            s -= 2.0 * ctx.phi_E[:, LIFT].sum(axis=1)
        return s


def contradiction_share(user: User, stream: list[Context], c: float, scale: np.ndarray
                        ) -> float:
    """In MMP-online's own session: the share of its demonstrations that a later one
    contradicts (another trajectory of the same candidate set taken as the optimum)."""
    mmp = MMPOnline(C=c, scale=scale)
    demos: list[tuple[str, int]] = []
    for ctx in stream:
        order = ranking(mmp, ctx)
        fb = user.feedback(ctx, order, ex.REPLACE_TOP)
        demos.append((ctx.key, int(fb.index) if fb.index is not None else int(order[0])))
        mmp.update(ctx, int(order[0]), fb)
    hit = [any(b[0] == a[0] and b[1] != a[1] for b in demos[i + 1:])
           for i, a in enumerate(demos)]
    return float(np.mean(hit))


def protocol(args: argparse.Namespace) -> None:
    """Part 4: fresh candidates vs a labelled pool on the pybullet training world."""
    users_n, tasks = (2, 1) if args.quick else (4, 2)
    out: dict = {}
    print("4. protocol (pybullet training world 100, click-one-to-replace-top, nDCG@1 mean "
          "over 20 feedbacks per class manipulation / environment / human, and mean):")
    for pool in (0, 4):
        cfg = ex.Config(world=ex.ManipulationWorld.name, cache_dir=str(args.cache),
                        seeds=(100,), users=users_n, candidates=15, tasks_per_class=tasks,
                        train_seeds=(100,), pool=pool)
        scale = ex.learner_scale(cfg)
        runs = list(ex._runs(cfg, cfg.seeds))
        streams = {(cls, t): ex._task_stream(runs[0][1], cls, t, cfg.iterations,
                                             50_000 + 10_000 * t, pool=pool)
                   for cls in TASK_CLASSES for t in range(tasks)}
        makers: dict = {"Geometric": Geometric, "Manual": Manual,
                        "Manual (users' coefficients)": EarlierManual,
                        "TPP": lambda sc=scale: TPP(scale=sc)}
        for c in ex.C_GRID:
            makers[f"MMP-online C={c:g}"] = lambda c=c, sc=scale: MMPOnline(C=c, scale=sc)
        label = f"pool of {pool} x 15" if pool else "fresh 15 per iteration"
        res: dict = {}
        for name, make in makers.items():
            per = {cls: [] for cls in TASK_CLASSES}
            for _, _, user in runs:
                for (cls, _t), stream in streams.items():
                    per[cls].append(run_online(make(), user, stream,
                                               ex.REPLACE_TOP).mean()["ndcg@1"])
            row = [float(np.mean(per[cls])) for cls in TASK_CLASSES]
            res[name] = row + [float(np.mean(row))]
            print(f"  {label:<24} {name:<30} " + " ".join(f"{v:.3f}" for v in res[name]),
                  flush=True)
        best = max((k for k in res if k.startswith("MMP")), key=lambda k: res[k][-1])
        c_best = float(best.split("=")[1])
        share = [contradiction_share(u, st, c_best, scale)
                 for _, _, u in runs for st in streams.values()]
        res["mmp_best"] = best
        res["mmp_contradicted"] = float(np.mean(share))
        print(f"  {label:<24} MMP-online's demonstrations contradicted by a later one "
              f"({best}): {np.mean(share):.1%}")
        out[label] = res
    args.json.parent.mkdir(parents=True, exist_ok=True)
    path = args.json if args.part == ["protocol"] else args.json.with_name(
        args.json.stem + "_protocol.json")
    path.write_text(json.dumps(out, indent=1))


def ssvm_objective(mmp: MMPOnline) -> float:
    """1/2 |w|^2 + C sum_i max_j (w.phi_j + loss_j - w.phi_demo): what Train-SSVM minimizes."""
    w = mmp.W.ravel()
    return float(0.5 * w @ w + mmp.C * sum(max(0.0, float(np.max(e @ w + lo) - d @ w))
                                           for e, d, lo in mmp.examples))


class ConvergedMMP(MMPOnline):
    """Algorithm 2 with Train-SSVM solved to a duality gap: block-coordinate Frank-Wolfe on
    the SSVM dual (Lacoste-Julien et al. 2013), warm-started from the previous feedback's
    dual, until the gap is below ``tol`` of the objective or after ``max_passes`` passes
    (``gap`` says how far it got; the demonstration itself is in every block's set: loss 0,
    so the hinge is max(0, ...) as ``ssvm_objective`` has it)."""

    name = "MMP-online (converged)"

    def __init__(self, C: float = 1.0, *, scale: np.ndarray | None = None, tol: float = 1e-3,
                 max_passes: int = 300) -> None:
        super().__init__(C, scale=scale)
        self.tol, self.max_passes = tol, max_passes
        self.blocks: list[tuple[np.ndarray, np.ndarray]] = []  # (psi rows, losses) per example
        self.w_i: list[np.ndarray] = []  # C x a convex combination of the block's psi
        self.a_i: list[float] = []       # the same combination of its losses
        self.gap = 0.0

    def _train(self) -> None:
        while len(self.blocks) < len(self.examples):
            expanded, demo, loss = self.examples[len(self.blocks)]
            psi = np.vstack([demo[None, :] - expanded, np.zeros((1, demo.size))])
            self.blocks.append((psi, np.append(loss, 0.0)))
            self.w_i.append(np.zeros(demo.size))
            self.a_i.append(0.0)
        w = np.sum(self.w_i, axis=0)
        C = self.C
        for _ in range(self.max_passes):
            for i, (psi, loss) in enumerate(self.blocks):
                j = int(np.argmax(loss - psi @ w))
                d = self.w_i[i] - C * psi[j]
                g = float(d @ w - C * (self.a_i[i] - loss[j]))
                dd = float(d @ d)
                if g <= 0 or dd <= 0:
                    continue
                gamma = min(1.0, g / dd)
                w = w - gamma * d
                self.w_i[i] = self.w_i[i] - gamma * d
                self.a_i[i] += gamma * (loss[j] - self.a_i[i])
            self.W = w.reshape(self.W.shape)
            self.gap = self.duality_gap()
            if self.gap <= self.tol * max(ssvm_objective(self), 1e-9):
                break

    def duality_gap(self) -> float:
        """Primal minus dual objective at the current weights (>= 0; 0 at the optimum)."""
        w = self.W.ravel()
        gap = 0.0
        for (psi, loss), w_i, a_i in zip(self.blocks, self.w_i, self.a_i, strict=True):
            j = int(np.argmax(loss - psi @ w))
            gap += float((w_i - self.C * psi[j]) @ w - self.C * (a_i - loss[j]))
        return gap


def solver(args: argparse.Namespace) -> None:
    """Part 5: MMP-online with 60 warm-started steps vs 600 from scratch vs solved to a
    duality gap of 0.1% (``ConvergedMMP``), on the pool."""
    users_n = 2 if args.quick else 4
    cfg = ex.Config(world=ex.ManipulationWorld.name, cache_dir=str(args.cache), seeds=(100,),
                    users=users_n, candidates=15, tasks_per_class=1, train_seeds=(100,),
                    pool=4)
    scale = ex.learner_scale(cfg)
    runs = list(ex._runs(cfg, cfg.seeds))
    streams = [ex._task_stream(runs[0][1], cls, 0, cfg.iterations, 50_000, pool=4)
               for cls in TASK_CLASSES]

    class Converged(MMPOnline):
        def _train(self) -> None:  # Train-SSVM(T) from scratch, 10 times the steps
            self.W = np.zeros_like(self.W)
            super()._train()

    out: dict = {}
    print(f"5. MMP-online's solver (pybullet training world 100, pool of 4 x 15, {users_n} "
          "users x 3 tasks; nDCG@1 mean over 20 replace-top feedbacks, final SSVM objective):")
    for c in ex.C_GRID:
        for name, make in (("60 steps, warm start", lambda c=c: MMPOnline(C=c, scale=scale)),
                           ("600 steps, from scratch",
                            lambda c=c: Converged(C=c, epochs=600, scale=scale)),
                           ("to a duality gap (BCFW)",
                            lambda c=c: ConvergedMMP(C=c, scale=scale))):
            nd, obj, gaps = [], [], []
            for _, _, user in runs:
                for stream in streams:
                    m = make()
                    nd.append(run_online(m, user, stream, ex.REPLACE_TOP).mean()["ndcg@1"])
                    obj.append(ssvm_objective(m))
                    gaps.append(m.duality_gap() / obj[-1] if isinstance(m, ConvergedMMP)
                                else float("nan"))
            out[f"C={c:g} {name}"] = {"ndcg@1": float(np.mean(nd)),
                                      "objective": float(np.mean(obj)),
                                      "gap_over_objective": float(np.mean(gaps))}
            print(f"  C={c:<5g} {name:<24} nDCG@1 {np.mean(nd):.3f}  objective "
                  f"{np.mean(obj):.2f}" + (f"  gap {np.mean(gaps):.2%}" if np.isfinite(
                      np.mean(gaps)) else ""), flush=True)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    path = args.json if args.part == ["solver"] else args.json.with_name(
        args.json.stem + "_solver.json")
    path.write_text(json.dumps(out, indent=1))


def pybullet(args: argparse.Namespace) -> None:
    """Parts 1 and 2 on the pybullet training world."""
    users_n, tasks = (2, 1) if args.quick else (4, 2)
    cfg = ex.Config(world=ex.ManipulationWorld.name, cache_dir=str(args.cache), seeds=(100,),
                    users=users_n, candidates=15, tasks_per_class=tasks, train_seeds=(100,))
    t0 = time.perf_counter()
    scale = ex.learner_scale(cfg)
    runs = list(ex._runs(cfg, cfg.seeds))
    streams = [ex._task_stream(runs[0][1], cls, t, cfg.iterations, 50_000 + 10_000 * t)
               for cls in TASK_CLASSES for t in range(tasks)]
    result: dict = {"config": cfg.__dict__, "demonstrations": {}, "units": {}}
    print(f"training world 100, {users_n} users x {len(streams)} tasks x {cfg.iterations} "
          f"feedbacks, {cfg.candidates} candidates")
    print("\n1. feedback as MMP's 'optimal demonstration' (TPP's session):")
    print(f"  {'kind':<26} {'MMP constraints true':>21} {'rank of ybar':>13} "
          f"{'ybar is the best':>17}")
    for kind in KINDS:
        agg: dict[str, list[float]] = {"holds": [], "rank": [], "best": []}
        for _, _, user in runs:
            for stream in streams:
                for k, v in demonstration_quality(user, stream, kind, scale).items():
                    agg[k].extend(v)
        row = {k: float(np.mean(v)) if v else float("nan") for k, v in agg.items()}
        row["n"] = len(agg["holds"])
        result["demonstrations"][kind] = row
        print(f"  {kind:<26} {row['holds']:>21.3f} {row['rank']:>13.2f} {row['best']:>17.3f}")
    print("\n2. feature units (nDCG@1 mean over 20 click-one-to-replace-top feedbacks):")
    makers = {"TPP raw": lambda: TPP(), "TPP standardized": lambda: TPP(scale=scale)}
    for c in ex.C_GRID:
        makers[f"MMP-online C={c:g} raw"] = lambda c=c: MMPOnline(C=c)
        makers[f"MMP-online C={c:g} standardized"] = lambda c=c: MMPOnline(C=c, scale=scale)
    for name, make in makers.items():
        vals = [run_online(make(), user, stream, ex.REPLACE_TOP).mean()["ndcg@1"]
                for _, _, user in runs for stream in streams]
        result["units"][name] = float(np.mean(vals))
        print(f"  {name:<32} {np.mean(vals):.3f}")
    result["wall_s"] = time.perf_counter() - t0
    print(f"\nwall time {result['wall_s']:.1f} s")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=1, default=list))


# -- parts 6-8: why MMP-online is strong here ------------------------------------------------
class Recorder:
    """A learner seen through the expert's labels: the labels at ranks 1-3 of every ranking
    it shows (part 8); everything else goes to the learner unchanged."""

    def __init__(self, inner, user: User) -> None:
        self.inner, self.user, self.name = inner, user, inner.name
        self.top3: list[list[float]] = []
        self.ideal3: list[list[float]] = []

    def scores(self, ctx: Context) -> np.ndarray:
        s = self.inner.scores(ctx)
        lab = self.user.labels(ctx)
        order = np.lexsort((np.arange(ctx.n), -s))
        self.top3.append([float(v) for v in lab[order[:3]]])
        self.ideal3.append([float(v) for v in np.sort(lab)[::-1][:3]])
        return s

    def update(self, ctx: Context, shown: int, feedback: Feedback) -> None:
        self.inner.update(ctx, shown, feedback)

    def __getattr__(self, name: str):
        return getattr(self.inner, name)


class MMPZeroOneLoss(MMPOnline):
    """MMP-online with a 0/1 loss: the demonstration must beat every other candidate by the
    same margin 1, not by the L2 feature distance of each candidate to it (part 10, an
    ablation, not Algorithm 2; a zero margin would never move w from 0)."""

    name = "MMP-online with a 0/1 loss"

    def _train(self) -> None:
        self.examples = [(e, d, (lo > 1e-12).astype(float)) for e, d, lo in self.examples]
        super()._train()


def probe(args: argparse.Namespace, label: str, judgment: str = "noisy",
          mmp: type[MMPOnline] = MMPOnline, **user_kw: float) -> dict:
    """TPP and MMP-online (C from world 100; also every C on the probe worlds, for the
    hindsight choice) with one user model: per class nDCG@1 / @3 and the feedback's quality.
    ``mmp``: the MMP-online class (part 10's ablation)."""
    users_n, tasks = (2, 1) if args.quick else (4, 2)
    seeds = (101,) if args.quick else (101, 102)
    cfg = ex.Config(world=ex.ManipulationWorld.name, cache_dir=str(args.cache), seeds=seeds,
                    users=users_n, candidates=15, tasks_per_class=tasks, train_seeds=(100,),
                    pool=4, judgment=judgment)
    scale = ex.learner_scale(cfg)
    kind = ex.REPLACE_TOP

    def sessions(seeds_: tuple[int, ...], task_ids: range, start: int, make) -> dict:
        per: dict = {cls: [] for cls in TASK_CLASSES}
        for _, world, user in ex._runs(cfg, seeds_, **user_kw):
            for cls in TASK_CLASSES:
                for t in task_ids:
                    stream = ex._task_stream(world, cls, t, cfg.iterations,
                                             start * (t + 1), pool=cfg.pool)
                    learner = Recorder(make(), user)
                    per[cls].append((run_online(learner, user, stream, kind), learner))
        return per

    train = {c: sessions(cfg.train_seeds, range(1), 50_000,
                         lambda c=c: mmp(C=c, scale=scale)) for c in ex.C_GRID}
    c_train = max(ex.C_GRID, key=lambda c: np.mean([s.mean()["ndcg@3"] for v in
                                                   train[c].values() for s, _ in v]))
    runs = {f"MMP C={c:g}": sessions(seeds, range(tasks), 10_000,
                                     lambda c=c: mmp(C=c, scale=scale))
            for c in ex.C_GRID}
    runs["TPP"] = sessions(seeds, range(tasks), 10_000, lambda: TPP(scale=scale))
    c_hind = max(ex.C_GRID, key=lambda c: np.mean([s.mean()["ndcg@1"] for v in
                                                  runs[f"MMP C={c:g}"].values() for s, _ in v]))
    out: dict = {"label": label, "judgment": judgment, **user_kw, "mmp_c": c_train,
                 "mmp_c_hindsight": c_hind}
    print(f"\n  {label}: MMP-online C = {c_train:g} from world 100 (in hindsight on 101-102: "
          f"C = {c_hind:g})")
    show = {"TPP": "TPP", "MMP-online": f"MMP C={c_train:g}",
            "MMP-online, C in hindsight": f"MMP C={c_hind:g}"}
    for name, key in show.items():
        row: dict = {}
        for cls in TASK_CLASSES + ("mean",):
            got = [x for c in TASK_CLASSES for x in runs[key][c]] if cls == "mean" \
                else runs[key][cls]
            sess = [s for s, _ in got]
            gains = np.concatenate([s.gain for s in sess])
            rooms = np.concatenate([s.regret for s in sess])
            given = np.abs(gains) > 1e-12
            alphas, xis = zip(*[(a, float(np.mean(x))) for a, x in
                                (s.alpha_slack() for s in sess)], strict=True)
            top3 = np.array([r for _, rec in got for r in rec.top3])
            ideal = np.array([r for _, rec in got for r in rec.ideal3])
            row[cls] = {
                "ndcg@1": float(np.mean([s.mean()["ndcg@1"] for s in sess])),
                "ndcg@3": float(np.mean([s.mean()["ndcg@3"] for s in sess])),
                "feedback_share": float(given.mean()),
                "worse_than_top": float((gains[given] < 0).mean()) if given.any() else 0.0,
                "best_of_pool": float((np.abs(gains - rooms)[given] < 1e-12).mean())
                if given.any() else 0.0,
                "alpha": float(np.mean(alphas)), "mean_slack_over_room": float(
                    np.mean(xis) / (rooms.mean() or 1.0)),
                "labels_at_1_2_3": top3.mean(axis=0).tolist(),
                "ideal_labels_1_2_3": ideal.mean(axis=0).tolist()}
        out[name] = row
        cells = " ".join(f"{row[c]['ndcg@1']:.2f} ({row[c]['ndcg@3']:.2f})"
                         for c in TASK_CLASSES + ("mean",))
        m = row["mean"]
        print(f"    {name:<27} {cells}   worse {m['worse_than_top']:.1%} best "
              f"{m['best_of_pool']:.1%} alpha {m['alpha']:.2f} slack/room "
              f"{m['mean_slack_over_room']:.3f}", flush=True)
    return out


def run_probes(args: argparse.Namespace, parts: list[str]) -> None:
    """Parts 6-8 (the module docstring); numbers to coactive_why_probes.json."""
    t0 = time.perf_counter()
    out: dict = {}
    head = ("nDCG@1 (nDCG@3) manipulation / environment / human / mean; feedback truly worse "
            "than the top, the user's best of the pool; alpha and mean slack / mean room")
    if "users" in parts:
        print(f"6. user models (training worlds 101-102, pool 4 x 15, replace-top): {head}")
        out["users"] = [probe(args, j, judgment=j) for j in JUDGMENTS]
    if "realizability" in parts:
        print(f"7. realizability (noisy users, s* + a per-trajectory taste): {head}")
        out["realizability"] = [probe(args, f"unexplained {u:g}", unexplained=u)
                                for u in (0.5, 1.0)]
    if "top3" in parts:
        print("8. expert labels at ranks 1 / 2 / 3 (ideal) per class, noisy users:")
        res = out["users"][0] if "users" in out else probe(args, "noisy")
        for name in ("TPP", "MMP-online"):
            for cls in TASK_CLASSES:
                r = res[name][cls]
                print(f"    {name:<11} {cls:<13} " + " / ".join(
                    f"{a:.2f} ({b:.2f})" for a, b in zip(r["labels_at_1_2_3"],
                                                         r["ideal_labels_1_2_3"], strict=True)))
        out["top3"] = {n: {c: res[n][c] for c in TASK_CLASSES} for n in ("TPP", "MMP-online")}
    if "noise" in parts:
        print(f"9. more or less perception noise (noisy users; 0.3 is the default): {head}")
        out["noise"] = [probe(args, f"noise {n:g}", noise=n) for n in (0.1, 0.6)]
    if "margin" in parts:
        print("10. MMP-online with a 0/1 loss (truthful users): labels at ranks 1 / 2 / 3 "
              "(ideal), and " + head)
        res = probe(args, "truthful, 0/1 loss", judgment="truthful", mmp=MMPZeroOneLoss)
        for cls in TASK_CLASSES:
            r = res["MMP-online"][cls]
            print(f"    MMP-online, 0/1 loss {cls:<13} " + " / ".join(
                f"{a:.2f} ({b:.2f})" for a, b in zip(r["labels_at_1_2_3"],
                                                     r["ideal_labels_1_2_3"], strict=True)))
        out["margin"] = res
    out["wall_s"] = time.perf_counter() - t0
    print(f"\nwall time {out['wall_s']:.1f} s")
    path = args.probe_json
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1, default=float))


if __name__ == "__main__":
    main()
