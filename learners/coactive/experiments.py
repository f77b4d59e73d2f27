"""The experiments of section 2.6 as functions (the bench scripts print and plot them).

Protocol (as the section's, on simulated users; docs/learners.md says where it differs):

- a *task* is a (task class, object, environment); with ``pool`` > 0 (Table 2.1's protocol)
  its 20 iterations re-rank the task's labelled pool, the candidates of ``pool`` samples
  (the paper's expert-labelled datasets: 60-80 trajectories per task); with ``pool`` = 0 its
  stream is ``iterations`` contexts, each with freshly sampled candidates;
- *untrained*: a learner starts from zero on the task; *pre-trained*: it first learns from the
  same user's feedback on other tasks (other objects / environments, by the setting);
- per iteration the ranking shown is scored with the user's expert labels (nDCG@1 / @3)
  before the learner sees the feedback; Table 2.1 averages the 20 iterations;
- common random numbers: in Table 2.1 (and Fig. 2.11) every learner (feedback kind) meets a
  user through ``user.fork((class, task))``, the same noise for all, and the table carries
  the paired differences TPP - X (``paired``); in Figs. 2.10, 2.12 and the regret figure
  every learner's session on a new task meets ``user.fork(fork_key('test', ...))`` and
  pre-training draws from ``fork_key('pretrain', ...)``, keys no test session uses;
- every number is a mean over world seeds x users x tasks, with the standard error over world
  seeds; hyper-parameters (MMP-online's and Oracle-SVM's C) are chosen on training worlds
  (seeds disjoint from the reported ones) only.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from learners.coactive.algorithms import TPP, Geometric, Manual, MMPOnline, OracleSVM, Ranker
from learners.coactive.session import Session, ndcg, regret_bound, run_online
from learners.coactive.sim import ManipulationWorld
from learners.coactive.users import feature_scale, population
from learners.coactive.world import TASK_CLASSES, Context, SyntheticWorld

__all__ = ["Config", "GENERALIZATION_ALGORITHMS", "REGRET_KEY", "SETTINGS", "feedback_types",
           "fork_key", "generalization", "mean_se", "oracle_crossover", "paired", "crossover",
           "learner_scale", "make_world", "regret", "select_mmp_c", "select_oracle_c", "table21"]

REPLACE_TOP = "click-one-to-replace-top"
C_GRID = (0.01, 0.1, 1.0, 10.0)
ALPHAS = tuple(np.round(np.linspace(0.05, 1.0, 20), 3))
#: Fig. 2.10's settings (Fig. 2.12 is the last one's new tasks).
SETTINGS = ("new object", "new environment", "new object and environment")
#: The first part of a ``User.fork`` key by purpose; Table 2.1's keys are (class, task) with
#: a class index below 3, so no key here equals one of Table 2.1's or another purpose's.
_FORK_BASE = {"test": 10, "pretrain": 20}
#: The regret figure's fork: one stream per user for every feedback kind.
REGRET_KEY = (30, 0)


def fork_key(purpose: str, setting: str, cls: str) -> tuple[int, int]:
    """The ``User.fork`` key of a new task's sessions (``purpose`` 'test': the same for every
    learner) or of the pre-training before it ('pretrain'): common random numbers, so two
    learners that rank alike on the new task get the same feedback whatever ran before."""
    if purpose not in _FORK_BASE:
        raise ValueError(f"unknown fork purpose {purpose!r}: use 'test' or 'pretrain'")
    if setting not in SETTINGS:
        raise ValueError(f"unknown setting {setting!r}: use one of {', '.join(SETTINGS)}")
    if cls not in TASK_CLASSES:
        raise ValueError(f"unknown task class {cls!r}: use one of {', '.join(TASK_CLASSES)}")
    return _FORK_BASE[purpose] + SETTINGS.index(setting), TASK_CLASSES.index(cls)


@dataclass(frozen=True)
class Config:
    """Sizes of an experiment (the bench defaults; tests use tiny ones)."""

    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    users: int = 4
    tasks_per_class: int = 3
    iterations: int = 20
    candidates: int = 30
    pretrain: int = 30
    train_seeds: tuple[int, ...] = (100, 101)
    world: str = "synthetic"              # or "planners.manipulation" (pybullet, OMPL)
    cache_dir: str | None = None          # where the manipulation world's contexts are kept
    pool: int = 0                         # Table 2.1: samples in a task's labelled pool (0: fresh)
    judgment: str = "noisy"               # how users judge "better" (users.JUDGMENTS)
    mmp_accept_top: bool = False          # MMP-online takes an accepted top as a demo


def make_world(cfg: Config, seed: int) -> SyntheticWorld | ManipulationWorld:
    """The world a config names: the synthetic generator or the pybullet world."""
    if cfg.world == "synthetic":
        return SyntheticWorld(seed, n_candidates=cfg.candidates)
    if cfg.world == ManipulationWorld.name:
        return ManipulationWorld(seed, n_candidates=cfg.candidates,
                                 cache_dir=Path(cfg.cache_dir) if cfg.cache_dir else None)
    raise ValueError(f"unknown world {cfg.world!r}: 'synthetic' or '{ManipulationWorld.name}'")


def world_scale(world: SyntheticWorld | ManipulationWorld) -> np.ndarray:
    """Each feature's spread on reference contexts of the world (2 per class, never used
    for training or evaluation): the unit the simulated users' preferences are given in."""
    return feature_scale([c for cls in TASK_CLASSES
                          for c in world.contexts(cls, 2, start=99_000)])


def learner_scale(cfg: Config, per_class: int = 10) -> np.ndarray:
    """The feature standardization every linear learner uses (TPP, MMP-online, Oracle-SVM
    alike): each feature's spread over ``per_class`` contexts per class of the first
    *training* world (unlabelled planner samples of a world whose seed is never reported),
    so nothing of the reported worlds or users enters it."""
    world = make_world(cfg, cfg.train_seeds[0])
    return feature_scale([c for cls in TASK_CLASSES
                          for c in world.contexts(cls, per_class, start=98_000)])


def mean_se(per_seed: list[float] | np.ndarray) -> tuple[float, float]:
    """Mean and standard error of per-seed means."""
    a = np.asarray(per_seed, dtype=float)
    se = float(a.std(ddof=1) / np.sqrt(len(a))) if len(a) > 1 else 0.0
    return float(a.mean()), se


def _task_stream(world: SyntheticWorld | ManipulationWorld, cls: str, task: int, count: int,
                 start: int, envs: list[int] | None = None, objects: list[str] | None = None,
                 pool: int = 0) -> list[Context]:
    """A task's ``count`` iterations: fresh samples, or (``pool`` > 0) its labelled pool of
    ``pool`` samples at every iteration."""
    if pool < 0:
        raise ValueError(f"pool must be 0 (fresh candidates) or a number of samples, got {pool}")
    objs = [o for o in world.objects(cls) if objects is None or o.name in objects]
    env_ids = envs if envs is not None else list(range(len(world.environments)))
    obj = objs[task % len(objs)]
    env = env_ids[(task // len(objs) + task) % len(env_ids)]
    if pool:
        return [world.pool(cls, obj, env, list(range(start, start + pool)))] * count
    return [world.context(cls, obj, env, start + s) for s in range(count)]


def _runs(cfg: Config, seeds: tuple[int, ...], **users: float):
    for seed in seeds:
        world = make_world(cfg, seed)
        for user in population(cfg.users, seed=seed, scale=world_scale(world),
                               judgment=cfg.judgment, **users):
            yield seed, world, user


# -- model selection on training worlds -----------------------------------------------------
def select_mmp_c(cfg: Config, kind: str = REPLACE_TOP) -> float:
    """MMP-online's C: the best mean nDCG@3 on the training worlds' tasks."""
    best, best_c = -1.0, C_GRID[0]
    scale = learner_scale(cfg)
    for c in C_GRID:
        scores = []
        for _, world, user in _runs(cfg, cfg.train_seeds):
            for cls in TASK_CLASSES:
                stream = _task_stream(world, cls, 0, cfg.iterations, 50_000, pool=cfg.pool)
                mmp = MMPOnline(C=c, scale=scale, accept_top=cfg.mmp_accept_top)
                scores.append(run_online(mmp, user, stream, kind).mean()["ndcg@3"])
        if np.mean(scores) > best:
            best, best_c = float(np.mean(scores)), c
    return best_c


def select_oracle_c(contexts: list[Context], labels: list[np.ndarray], folds: int = 3,
                    scale: np.ndarray | None = None) -> float:
    """Oracle-SVM's C by cross-validation over the training contexts (folds of contexts)."""
    best, best_c = -1.0, C_GRID[0]
    idx = np.arange(len(contexts))
    for c in C_GRID:
        scores = []
        for f in range(folds):
            test = idx[idx % folds == f]
            train = idx[idx % folds != f]
            if not len(test) or not len(train):
                continue
            model = OracleSVM(C=c, scale=scale).fit([contexts[i] for i in train],
                                                    [labels[i] for i in train])
            for i in test:
                order = np.lexsort((np.arange(contexts[i].n), -model.scores(contexts[i])))
                scores.append(ndcg(labels[i][order], labels[i], 3))
        if scores and np.mean(scores) > best:
            best, best_c = float(np.mean(scores)), c
    return best_c


# -- Table 2.1 ------------------------------------------------------------------------------
def table21(cfg: Config, *, mmp_c: float | None = None, kind: str = REPLACE_TOP,
            algorithms: tuple[str, ...] = ("Geometric", "Manual", "MMP-online", "TPP"),
            progress: Callable[[int, int], None] | None = None) -> dict:
    """nDCG@1 / @3 averaged over ``iterations`` feedbacks of ``kind``, untrained, per task
    class and algorithm: ``{alg: {cls | 'mean': {'ndcg@1': (mean, se), 'ndcg@3': ...}}}``."""
    c = (select_mmp_c(cfg, kind) if "MMP-online" in algorithms else 1.0) if mmp_c is None \
        else mmp_c
    scale = learner_scale(cfg)
    every: dict[str, Callable[[], Ranker]] = {
        "Geometric": Geometric, "Manual": Manual,
        "MMP-online": lambda: MMPOnline(C=c, scale=scale, accept_top=cfg.mmp_accept_top),
        "TPP": lambda: TPP(scale=scale),
    }
    makers = {a: every[a] for a in algorithms}
    per: dict[str, dict[str, dict[int, list[tuple[float, float]]]]] = {
        a: {cls: {} for cls in TASK_CLASSES} for a in makers}
    total = len(cfg.seeds) * cfg.users * len(TASK_CLASSES)
    done = 0
    for seed, world, user in _runs(cfg, cfg.seeds):
        for cls in TASK_CLASSES:
            for task in range(cfg.tasks_per_class):
                stream = _task_stream(world, cls, task, cfg.iterations, 10_000 * (task + 1),
                                      pool=cfg.pool)
                key = (TASK_CLASSES.index(cls), task)  # common random numbers per task
                for name, make in makers.items():
                    m = run_online(make(), user.fork(key), stream, kind).mean()
                    per[name][cls].setdefault(seed, []).append((m["ndcg@1"], m["ndcg@3"]))
            done += 1
            if progress is not None:
                progress(done, total)
    out: dict = {"mmp_c": c}
    for name in makers:
        row = {}
        seed_means = {cls: {s: np.mean(v, axis=0) for s, v in per[name][cls].items()}
                      for cls in TASK_CLASSES}
        for cls in TASK_CLASSES:
            vals = np.array(list(seed_means[cls].values()))
            row[cls] = {"ndcg@1": mean_se(vals[:, 0]), "ndcg@3": mean_se(vals[:, 1])}
        overall = np.array([np.mean([seed_means[cls][s] for cls in TASK_CLASSES], axis=0)
                            for s in cfg.seeds])
        row["mean"] = {"ndcg@1": mean_se(overall[:, 0]), "ndcg@3": mean_se(overall[:, 1])}
        out[name] = row
    if "TPP" in makers:
        out["paired"] = {x: paired(per["TPP"], per[x], cfg.seeds) for x in makers if x != "TPP"}
    return out


def paired(ours: dict[str, dict[int, list[tuple[float, float]]]],
           other: dict[str, dict[int, list[tuple[float, float]]]],
           seeds: tuple[int, ...]) -> dict:
    """The paired difference ours - other per class (and 'mean') and metric: per seed the
    mean over its (user, task) runs of ours minus other's on the same user, task and noise;
    ``{cls: {metric: {'mean', 'se', 'ahead', 'seeds'}}}``, ``ahead``: seeds where ours > other."""
    diff: dict[str, np.ndarray] = {}
    for cls in TASK_CLASSES:
        rows = []
        for s in seeds:
            a, b = np.asarray(ours[cls][s], float), np.asarray(other[cls][s], float)
            if a.shape != b.shape:
                raise ValueError(f"paired runs differ in number for class {cls!r}, seed {s}: "
                                 f"{a.shape} vs {b.shape}; run both learners on the same tasks")
            rows.append((a - b).mean(axis=0))
        diff[cls] = np.array(rows)
    diff["mean"] = np.mean([diff[cls] for cls in TASK_CLASSES], axis=0)
    out: dict = {}
    for cls, d in diff.items():
        out[cls] = {}
        for j, metric in enumerate(("ndcg@1", "ndcg@3")):
            m, se = mean_se(d[:, j])
            out[cls][metric] = {"mean": m, "se": se, "ahead": int((d[:, j] > 0).sum()),
                                "seeds": len(seeds)}
    return out


# -- Fig. 2.10: generalization --------------------------------------------------------------
GENERALIZATION_ALGORITHMS = ("TPP pre-trained", "TPP untrained", "MMP-online pre-trained",
                             "MMP-online untrained", "Manual")


def _split(world: SyntheticWorld | ManipulationWorld, cls: str, setting: str
           ) -> tuple[dict, dict]:
    """(train, test) restrictions for a generalization setting: the test task's object
    (the class's last) and / or environments (the last two) are never seen in training,
    in any task class."""
    objs = [o.name for o in world.objects(cls)]
    envs = list(range(len(world.environments)))
    train: dict = {"exclude": set(), "envs": envs}
    test: dict = {"objects": objs, "envs": envs}
    if setting in ("new object", "new object and environment"):
        train["exclude"], test["objects"] = {objs[-1]}, objs[-1:]
    if setting in ("new environment", "new object and environment"):
        train["envs"], test["envs"] = envs[:-2], envs[-2:]
    return train, test


def _pretrain_stream(world: SyntheticWorld | ManipulationWorld, train: dict, count: int,
                     start: int) -> list[Context]:
    """Contexts of all classes for pre-training, without the test task's object / places."""
    stream: list[Context] = []
    for i in range(count):
        cls = TASK_CLASSES[i % len(TASK_CLASSES)]
        objs = [o.name for o in world.objects(cls) if o.name not in train["exclude"]]
        stream.extend(world.contexts(cls, 1, start=start + i, objects=[objs[i % len(objs)]],
                                     envs=train["envs"]))
    return stream


Streams = Callable[[Any, str, str], tuple[list[Context], list[Context]]]


def _split_streams(cfg: Config) -> Streams:
    """Pre-training on other tasks' fresh samples, then the setting's new task."""
    def streams(world: Any, cls: str, setting: str) -> tuple[list[Context], list[Context]]:
        train, test = _split(world, cls, setting)
        return (_pretrain_stream(world, train, cfg.pretrain, 70_000),
                _task_stream(world, cls, 0, cfg.iterations, 80_000, envs=test["envs"],
                             objects=test["objects"]))
    return streams


def generalization(cfg: Config, *, mmp_c: float = 1.0, streams: Streams | None = None,
                   summarize: Callable[[dict], dict] | None = None,
                   algorithms: tuple[str, ...] = GENERALIZATION_ALGORITHMS) -> dict:
    """nDCG@3 per iteration on new tasks, pre-trained vs untrained TPP / MMP-online and
    Manual: ``{setting: {alg: {'mean': [...], 'se': [...]}}}``; ``streams(world, cls,
    setting)``: the pre-training stream and the new task's (default: fresh samples);
    ``summarize`` as in ``feedback_types``. Common random numbers: every learner's session
    on the new task meets ``user.fork(fork_key('test', ...))``, pre-training its own fork."""
    unknown = [a for a in algorithms if a not in GENERALIZATION_ALGORITHMS]
    if unknown or not algorithms:
        raise ValueError(f"unknown generalization algorithms {unknown or algorithms!r}: use "
                         f"some of {', '.join(GENERALIZATION_ALGORITHMS)}")
    out: dict = {}
    sc = learner_scale(cfg)
    make = streams or _split_streams(cfg)
    build: dict[str, Callable[[], Ranker]] = {
        "TPP": lambda: TPP(scale=sc),
        "MMP-online": lambda: MMPOnline(C=mmp_c, scale=sc, accept_top=cfg.mmp_accept_top),
        "Manual": Manual}
    for setting in SETTINGS:
        per: dict[str, dict[int, list[list[float]]]] = {a: {} for a in algorithms}
        for seed, world, user in _runs(cfg, cfg.seeds):
            for cls in TASK_CLASSES:
                pre, stream = make(world, cls, setting)
                test = fork_key("test", setting, cls)
                for name in algorithms:
                    base, _, how = name.partition(" ")
                    learner = build[base]()
                    if how == "pre-trained":
                        run_online(learner, user.fork(fork_key("pretrain", setting, cls)),
                                   pre, REPLACE_TOP)
                    per[name].setdefault(seed, []).append(
                        run_online(learner, user.fork(test), stream, REPLACE_TOP).ndcg3)
        out[setting] = (summarize or _curves)(per)
    return out


def _curves(per: dict[str, dict[int, list[list[float]]]]) -> dict:
    res = {}
    for name, by_seed in per.items():
        seed_curves = np.array([np.mean(v, axis=0) for v in by_seed.values()])
        mean = seed_curves.mean(axis=0)
        se = (seed_curves.std(axis=0, ddof=1) / np.sqrt(len(seed_curves))
              if len(seed_curves) > 1 else np.zeros_like(mean))
        res[name] = {"mean": mean.tolist(), "se": se.tolist()}
    return res


# -- Fig. 2.11: feedback types --------------------------------------------------------------
def feedback_types(cfg: Config, kinds: tuple[str, ...] = (
        REPLACE_TOP, "click-one-from-5", "approximate-argmax", "waypoint-correction"), *,
        pool: int = 0, summarize: Callable[[dict], dict] | None = None) -> dict:
    """nDCG@1 per iteration of untrained TPP for each feedback kind, with the measured
    alpha: ``{kind: {'mean', 'se', 'alpha', 'slack'}}``; ``pool`` > 0: each task's labelled
    pool (Table 2.1's protocol); ``summarize``: what to make of the per-seed curves (default
    mean and s.e. per feedback)."""
    per: dict[str, dict[int, list[list[float]]]] = {k: {} for k in kinds}
    alphas: dict[str, list[float]] = {k: [] for k in kinds}
    slacks: dict[str, list[float]] = {k: [] for k in kinds}
    sc = learner_scale(cfg)
    for seed, world, user in _runs(cfg, cfg.seeds):
        for cls in TASK_CLASSES:
            for task in range(cfg.tasks_per_class):
                stream = _task_stream(world, cls, task, cfg.iterations, 10_000 * (task + 1),
                                      pool=pool)
                key = (TASK_CLASSES.index(cls), task)  # Table 2.1's noise for this task
                for kind in kinds:
                    s = run_online(TPP(scale=sc), user.fork(key), stream, kind)
                    per[kind].setdefault(seed, []).append(s.ndcg1)
                    a, xi = s.alpha_slack()
                    alphas[kind].append(a)
                    slacks[kind].append(float(np.mean(xi)))
    curves = (summarize or _curves)(per)
    for kind in kinds:
        curves[kind]["alpha"] = float(np.mean(alphas[kind]))
        curves[kind]["slack"] = float(np.mean(slacks[kind]))
    return curves


# -- Fig. 2.12: Oracle-SVM ------------------------------------------------------------------
def oracle_crossover(cfg: Config) -> dict:
    """nDCG@1 per iteration on new tasks: Oracle-SVM (trained once on expert labels of other
    tasks, C by cross-validation on them) vs TPP untrained and pre-trained."""
    per: dict[str, dict[int, list[list[float]]]] = {"Oracle-SVM": {}, "TPP untrained": {},
                                                     "TPP pre-trained": {}}
    chosen: list[float] = []
    sc = learner_scale(cfg)
    for seed, world, user in _runs(cfg, cfg.seeds):
        for cls in TASK_CLASSES:
            train, test = _split(world, cls, "new object and environment")
            pre = _pretrain_stream(world, train, cfg.pretrain, 70_000)
            labels = [user.labels(ctx) for ctx in pre]
            c = select_oracle_c(pre, labels, scale=sc)
            chosen.append(c)
            oracle = OracleSVM(C=c, seed=seed, scale=sc).fit(pre, labels)
            setting = SETTINGS[-1]  # Fig. 2.10's third setting: its forks too
            tpp_pre = TPP(scale=sc)
            run_online(tpp_pre, user.fork(fork_key("pretrain", setting, cls)), pre,
                       REPLACE_TOP)
            stream = _task_stream(world, cls, 0, cfg.iterations, 80_000, envs=test["envs"],
                                  objects=test["objects"])
            key = fork_key("test", setting, cls)
            per["Oracle-SVM"].setdefault(seed, []).append(
                run_online(oracle, user.fork(key), stream, REPLACE_TOP, update=False).ndcg1)
            per["TPP untrained"].setdefault(seed, []).append(
                run_online(TPP(scale=sc), user.fork(key), stream, REPLACE_TOP).ndcg1)
            per["TPP pre-trained"].setdefault(seed, []).append(
                run_online(tpp_pre, user.fork(key), stream, REPLACE_TOP).ndcg1)
    curves = _curves(per)
    level = float(np.mean(curves["Oracle-SVM"]["mean"]))
    for name in ("TPP untrained", "TPP pre-trained"):
        curves[name]["crossover"] = crossover(curves[name]["mean"], level)
    curves["oracle_c"] = chosen
    return curves


def crossover(curve: list[float], level: float, window: int = 3) -> int | None:
    """The first iteration (1-based) from which the moving average of ``curve`` over
    ``window`` iterations stays at or above ``level``; None if it never does."""
    c = np.asarray(curve, dtype=float)
    if len(c) < window:
        return None
    avg = np.convolve(c, np.ones(window) / window, mode="valid")
    for i in range(len(avg)):
        if (avg[i:] >= level).all():
            return i + 1
    return None


# -- regret against eq. A.2 -----------------------------------------------------------------
def regret(cfg: Config, *, T: int = 100, kinds: tuple[str, ...] = (
        REPLACE_TOP, "click-one-from-5", "approximate-argmax", "waypoint-correction")) -> dict:
    """Average regret REG_T of TPP over a mixed stream of T contexts and the bound of eq.
    A.2 with the measured alpha, slacks xi_t, C = max ||phi|| and ||w*||. The appendix
    assumes one w* for every round, so these users have no task-specific preferences; every
    kind meets ``user.fork(REGRET_KEY)`` (common random numbers)."""
    out: dict = {}
    sc = learner_scale(cfg)
    for kind in kinds:
        regs, bounds = [], []
        for _seed, world, user in _runs(cfg, cfg.seeds, task_specific=0.0):
            stream = [c for i in range(T) for c in world.contexts(
                TASK_CLASSES[i % 3], 1, start=40_000 + i)]
            s: Session = run_online(TPP(scale=sc), user.fork(REGRET_KEY), stream, kind)
            reg = np.cumsum(s.regret) / np.arange(1, T + 1)
            # the bound holds for every alpha in (0, 1] with its slacks: take the tightest
            slack = {a: s.alpha_slack(a)[1] for a in ALPHAS}
            bound = [min(regret_bound(t, a, s.feature_norm, user.weight_norm(sc), slack[a])
                         for a in ALPHAS) for t in range(1, T + 1)]
            regs.append(reg)
            bounds.append(bound)
        out[kind] = {"regret": np.mean(regs, axis=0).tolist(),
                     "bound": np.mean(bounds, axis=0).tolist()}
    return out
