"""Figs. 2.10-2.12 and the regret study on Table 2.1's labelled-pool protocol.

Why a protocol of its own: the paper's figures, like its Table 2.1, come from the labelled
datasets of section 2.6.1 (60-80 expert-labelled trajectories per task), so a task's 20
feedbacks re-rank that task's pool (``Config.pool`` samples of ``Config.candidates``), not
fresh samples. With ``Config.pool == 0`` every function here runs the earlier
fresh-candidate protocol of ``experiments`` unchanged.

*Pre-trained* on pools (section 2.6.1: "pre-trained on other similar tasks, and then adapt
to a new task"): before a class's test task, the learner gets the same user's feedback on
the pools of ``pretrain_tasks`` *other* tasks (all three classes, ``Config.pretrain``
feedbacks in all, task after task), none of which holds the test task's object ("new
object": in no class; other objects with the same attributes may be held) or lies in the
test environments ("new environment": the last two layouts are never trained on); then it
adapts to the test task's pool with feedback, as an untrained learner does. Oracle-SVM is fitted once on the
expert labels of every trajectory of the same training pools and never learns from feedback.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from learners.coactive import experiments as ex
from learners.coactive.algorithms import TPP, OracleSVM
from learners.coactive.session import Session, regret_bound, run_online
from learners.coactive.sim import ManipulationWorld
from learners.coactive.world import TASK_CLASSES, Context, SyntheticWorld

__all__ = ["PRETRAIN_START", "PRETRAIN_TASKS", "adaptation", "shuffled", "transfer", "TEST_START", "feedback_types", "generalization",
           "oracle_crossover", "pretrain_pools", "regret", "test_task", "training_tasks"]

World = SyntheticWorld | ManipulationWorld
#: First sample seed of the training tasks' pools and of the test tasks' pools (disjoint
#: from Table 2.1's 10_000 * (task + 1) and from the C selection's 50_000).
PRETRAIN_START, TEST_START = 70_000, 80_000
#: Training tasks a pre-trained learner first gets feedback on (4 per class; with 6 TPP's
#: pre-trained first ranking was below an untrained one's on the pybullet world).
PRETRAIN_TASKS = 12
#: Pairs per pool sample for Oracle-SVM (80 per context of 15, as in the fresh protocol).
PAIRS_PER_SAMPLE = 80


def test_task(world: World, cls: str, setting: str) -> tuple[str, int]:
    """The (object, environment) of class ``cls``'s new task under ``setting``: the class's
    last object ("new object") and / or the second-to-last layout ("new environment")."""
    _, test = ex._split(world, cls, setting)
    return test["objects"][0], test["envs"][0]


def training_tasks(world: World, setting: str, count: int, test_class: str
                   ) -> list[tuple[str, str, int]]:
    """``count`` (class, object, environment) tasks to pre-train on before ``test_class``'s
    new task, cycling over the classes: no task holds its object (object settings: in no
    class) or lies in a test environment (environment settings), so pre-training never sees
    the test task's pool; other objects with the same attributes may be held."""
    if setting not in ex.SETTINGS:
        raise ValueError(f"unknown setting {setting!r}: use one of {', '.join(ex.SETTINGS)}")
    if count < 1:
        raise ValueError(f"pre-training needs at least one task, got {count}")
    new_obj = setting != "new environment"
    new_env = setting != "new object"
    if test_class not in TASK_CLASSES:
        raise ValueError(f"unknown task class {test_class!r}: use one of "
                         f"{', '.join(TASK_CLASSES)}")
    banned = {test_task(world, test_class, setting)[0]} if new_obj else set()
    envs = list(range(len(world.environments)))
    if new_env:
        envs = envs[:-2]  # the test tasks' layouts (``experiments._split``)
    out: list[tuple[str, str, int]] = []
    for i in range(count):
        cls = TASK_CLASSES[i % len(TASK_CLASSES)]
        objs = [o.name for o in world.objects(cls) if o.name not in banned]
        k = i // len(TASK_CLASSES)
        out.append((cls, objs[k % len(objs)], envs[(k // len(objs) + k) % len(envs)]))
    return out


def pretrain_pools(cfg: ex.Config, world: World, setting: str, test_class: str,
                   tasks: int = PRETRAIN_TASKS) -> list[Context]:
    """The labelled pools of ``tasks`` training tasks (``cfg.pool`` samples each)."""
    samples = list(range(PRETRAIN_START, PRETRAIN_START + cfg.pool))
    return [world.pool(cls, obj, env, samples)
            for cls, obj, env in training_tasks(world, setting, tasks, test_class)]


def _pretrain_stream(cfg: ex.Config, pools: list[Context]) -> list[Context]:
    """``cfg.pretrain`` feedbacks in all, task after task (at least one per task)."""
    per = max(1, cfg.pretrain // len(pools))
    return [p for p in pools for _ in range(per)]


def _test_pool(cfg: ex.Config, world: World, cls: str, setting: str,
               shuffle: bool = False) -> Context:
    obj, env = test_task(world, cls, setting)
    pool = world.pool(cls, obj, env, list(range(TEST_START, TEST_START + cfg.pool)))
    return shuffled(pool) if shuffle else pool


def shuffled(ctx: Context) -> Context:
    """``ctx`` with its candidates in a fixed random order (seeded by its key).

    Why: with zero weights every candidate ties and ``ranking`` breaks ties by index, so an
    untrained learner's first pick is the pool's first candidate, the planner's plain
    RRT-Connect path (the diverse ones come after it): about the shortest, a Geometric
    prior no learner earned. A labelled dataset's order carries no information; shuffled,
    the untrained start is an arbitrary trajectory, as for a learner that knows nothing."""
    rng = np.random.default_rng(list(ctx.key.encode()))
    perm = rng.permutation(ctx.n)
    correct = None
    if ctx.correct is not None:
        inner = ctx.correct

        def correct(top: int, target: int, step: float) -> list[np.ndarray]:
            return inner(int(perm[top]), int(perm[target]), step)

    return Context(ctx.key + "~shuffled", ctx.task_class, ctx.obj, ctx.environment,
                   ctx.phi_O[perm], ctx.phi_E[perm], ctx.length[perm], correct=correct)


# -- Fig. 2.10 ------------------------------------------------------------------------------
def generalization(cfg: ex.Config, *, mmp_c: float = 1.0,
                   pretrain_tasks: int = PRETRAIN_TASKS, shuffle: bool = True) -> dict:
    """nDCG@3 per feedback on each class's new task, pre-trained vs untrained TPP and
    MMP-online, and Manual: ``{setting: {alg: {'mean', 'se', 'avg', 'first'}}}``; the test
    pools ``shuffled`` unless ``shuffle`` is False."""
    if not cfg.pool:
        return ex.generalization(cfg, mmp_c=mmp_c)

    def streams(world: Any, cls: str, setting: str) -> tuple[list[Context], list[Context]]:
        pre = _pretrain_stream(cfg, pretrain_pools(cfg, world, setting, cls, pretrain_tasks))
        return pre, [_test_pool(cfg, world, cls, setting, shuffle)] * cfg.iterations
    return ex.generalization(cfg, mmp_c=mmp_c, streams=streams, summarize=curves)


def curves(per: dict[str, dict[int, list[list[float]]]]) -> dict:
    """Per algorithm: the mean curve over seeds with its standard error per feedback, and
    (mean, s.e. over seeds) of the average over feedbacks ('avg') and of feedback 1
    ('first'); 'seed_avg': each seed's average, for paired comparisons."""
    res = ex._curves(per)
    for name, by_seed in per.items():
        seed_curves = np.array([np.mean(v, axis=0) for v in by_seed.values()])
        res[name]["avg"] = ex.mean_se(seed_curves.mean(axis=1))
        res[name]["first"] = ex.mean_se(seed_curves[:, 0])
        res[name]["seed_avg"] = seed_curves.mean(axis=1).tolist()
    return res


# -- Fig. 2.11 ------------------------------------------------------------------------------
def feedback_types(cfg: ex.Config, kinds: tuple[str, ...] = (
        ex.REPLACE_TOP, "click-one-from-5", "approximate-argmax", "waypoint-correction"),
        level: float = 0.85) -> dict:
    """nDCG@1 per feedback of untrained TPP per feedback kind on Table 2.1's tasks and pools
    (``pool`` 0: the same tasks' fresh samples, as ``experiments.feedback_types``), with the
    measured alpha and mean slack, and the feedbacks needed for the 3-feedback moving
    average to stay at or above ``level`` ('reach')."""
    out = ex.feedback_types(cfg, kinds, pool=cfg.pool, summarize=curves)
    for kind in kinds:
        out[kind].update(reach=ex.crossover(out[kind]["mean"], level), level=level)
    return out


# -- Fig. 2.12 ------------------------------------------------------------------------------
def oracle_crossover(cfg: ex.Config, *, pretrain_tasks: int = PRETRAIN_TASKS,
                     shuffle: bool = True) -> dict:
    """nDCG@1 per feedback on each class's task with a new object and environment:
    Oracle-SVM (fitted on the expert labels of the training pools, C by cross-validation
    over them) vs TPP untrained and pre-trained on the same pools' feedback; the test
    pools ``shuffled`` unless ``shuffle`` is False. Every session on the new task meets
    Fig. 2.10's ``user.fork(fork_key('test', setting, cls))`` (common random numbers), so
    TPP's curves here are Fig. 2.10's third setting's sessions, scored with nDCG@1."""
    if not cfg.pool:
        return ex.oracle_crossover(cfg)
    setting = "new object and environment"
    names = ("Oracle-SVM", "TPP untrained", "TPP pre-trained")
    per: dict[str, dict[int, list[list[float]]]] = {n: {} for n in names}
    chosen: list[float] = []
    crossings: dict[str, list[int | None]] = {n: [] for n in names[1:]}
    sc = ex.learner_scale(cfg)
    for seed, world, user in ex._runs(cfg, cfg.seeds):
        for cls in TASK_CLASSES:
            pools = pretrain_pools(cfg, world, setting, cls, pretrain_tasks)
            labels = [user.labels(p) for p in pools]
            c = ex.select_oracle_c(pools, labels, scale=sc)
            chosen.append(c)
            oracle = OracleSVM(C=c, seed=seed, scale=sc,
                               pairs_per_context=PAIRS_PER_SAMPLE * cfg.pool).fit(pools, labels)
            tpp_pre = TPP(scale=sc)  # Fig. 2.10's forks for this setting and class
            run_online(tpp_pre, user.fork(ex.fork_key("pretrain", setting, cls)),
                       _pretrain_stream(cfg, pools), ex.REPLACE_TOP)
            stream = [_test_pool(cfg, world, cls, setting, shuffle)] * cfg.iterations
            key = ex.fork_key("test", setting, cls)
            level = run_online(oracle, user.fork(key), stream, ex.REPLACE_TOP,
                               update=False).ndcg1
            per["Oracle-SVM"].setdefault(seed, []).append(level)
            for name, learner in (("TPP untrained", TPP(scale=sc)),
                                  ("TPP pre-trained", tpp_pre)):
                got = run_online(learner, user.fork(key), stream, ex.REPLACE_TOP).ndcg1
                per[name].setdefault(seed, []).append(got)
                crossings[name].append(ex.crossover(got, float(np.mean(level))))
    out = curves(per)
    level = float(np.mean(out["Oracle-SVM"]["mean"]))
    for name in names[1:]:
        out[name]["crossover"] = ex.crossover(out[name]["mean"], level)
        out[name]["task_crossovers"] = crossings[name]
    out["oracle_c"] = chosen
    return out


# -- regret against eq. A.2 -----------------------------------------------------------------
def regret(cfg: ex.Config, *, T: int = 60, kinds: tuple[str, ...] = (
        ex.REPLACE_TOP, "click-one-from-5", "approximate-argmax", "waypoint-correction")
           ) -> dict:
    """Average regret REG_T of TPP and eq. A.2's bound (tightest alpha, measured slacks) on
    a stream that cycles over Table 2.1's task pools (classes interleaved, T rounds); users
    without task-specific preferences, as the appendix assumes one w* for every round."""
    if not cfg.pool:
        return ex.regret(cfg, T=T, kinds=kinds)
    out: dict = {}
    sc = ex.learner_scale(cfg)
    for kind in kinds:
        regs: dict[int, list[np.ndarray]] = {}
        bounds = []
        for seed, world, user in ex._runs(cfg, cfg.seeds, task_specific=0.0):
            pools = [ex._task_stream(world, cls, task, 1, 10_000 * (task + 1),
                                     pool=cfg.pool)[0]
                     for task in range(cfg.tasks_per_class) for cls in TASK_CLASSES]
            stream = [pools[i % len(pools)] for i in range(T)]
            s: Session = run_online(TPP(scale=sc), user.fork(ex.REGRET_KEY), stream, kind)
            slack = {a: s.alpha_slack(a)[1] for a in ex.ALPHAS}
            norm = user.weight_norm(sc)
            regs.setdefault(seed, []).append(np.cumsum(s.regret) / np.arange(1, T + 1))
            bounds.append([min(regret_bound(t, a, s.feature_norm, norm, slack[a])
                               for a in ex.ALPHAS) for t in range(1, T + 1)])
        regs_a = np.array([np.mean(v, axis=0) for v in regs.values()])  # per seed
        out[kind] = {"regret": regs_a.mean(axis=0).tolist(),
                     "se": (regs_a.std(axis=0, ddof=1) / np.sqrt(len(regs_a))).tolist()
                     if len(regs_a) > 1 else [0.0] * T,
                     "bound": np.mean(bounds, axis=0).tolist()}
    return out


# -- why the oracle transfers as it does (a diagnostic for docs/learners.md) ----------------
def transfer(cfg: ex.Config, *, pretrain_tasks: int = PRETRAIN_TASKS) -> dict:
    """nDCG@1 of first rankings on Fig. 2.12's new tasks (shuffled pools, the planner's
    order for the first candidate): what knowledge of other tasks is worth there. Rows:
    Oracle-SVM over the C grid with 80 pairs per sample or every pair, TPP after the
    pre-training feedback, Geometric, and two references no learner can reach: Oracle-SVM
    fitted on the test pool's own labels, and the ranking by the user's own s* without
    its object / environment-specific part (the most a model of the shared, attribute-level
    preferences could transfer). ``{row: (mean, s.e. over seeds)}``."""
    from learners.coactive.algorithms import Geometric, ranking
    from learners.coactive.session import ndcg
    from learners.coactive.users import population

    setting = "new object and environment"
    sc = ex.learner_scale(cfg)
    per: dict[str, dict[int, list[float]]] = {}
    for seed, world, user in ex._runs(cfg, cfg.seeds):
        # the same user without task-specific preferences (same personal weights and seed)
        [shared] = [u for u in population(cfg.users, seed=seed, scale=ex.world_scale(world),
                                          task_specific=0.0) if u.name == user.name]
        for cls in TASK_CLASSES:
            pools = pretrain_pools(cfg, world, setting, cls, pretrain_tasks)
            labels = [user.labels(p) for p in pools]
            test = _test_pool(cfg, world, cls, setting, shuffle=True)
            ordered = _test_pool(cfg, world, cls, setting)
            lab, lab_o = user.labels(test), user.labels(ordered)
            rows: dict[str, float] = {
                "first candidate of the planner's order": ndcg(lab_o, lab_o, 1),
                "Geometric": ndcg(lab[ranking(Geometric(), test)], lab, 1)}
            for c in ex.C_GRID:
                for pairs, tag in ((PAIRS_PER_SAMPLE * cfg.pool, "80 pairs / sample"),
                                   (10**9, "every pair")):
                    o = OracleSVM(C=c, seed=seed, scale=sc, pairs_per_context=pairs)
                    o.fit(pools, labels)
                    rows[f"Oracle-SVM C={c:g}, {tag}"] = ndcg(lab[ranking(o, test)], lab, 1)
            tpp = TPP(scale=sc)
            run_online(tpp, user, _pretrain_stream(cfg, pools), ex.REPLACE_TOP)
            rows["TPP after pre-training"] = ndcg(lab[ranking(tpp, test)], lab, 1)
            own = OracleSVM(C=1.0, seed=seed, scale=sc,
                            pairs_per_context=PAIRS_PER_SAMPLE * cfg.pool).fit([test], [lab])
            rows["reference: Oracle-SVM on the test pool's own labels"] = ndcg(
                lab[ranking(own, test)], lab, 1)
            best = np.argsort(-shared._score(test))  # diagnostic only: never given to a learner
            rows["reference: the user's s* without its task-specific part"] = ndcg(
                lab[best], lab, 1)
            for k, v in rows.items():
                per.setdefault(k, {}).setdefault(seed, []).append(v)
    return {k: ex.mean_se([np.mean(v) for v in by_seed.values()]) for k, by_seed in per.items()}


def adaptation(cfg: ex.Config, *, scales: tuple[float, ...] = (1.0, 0.3, 0.1),
               pretrain_tasks: int = PRETRAIN_TASKS) -> dict:
    """Why pre-trained TPP adapts slower on Fig. 2.12's new tasks (a diagnostic): the same
    pre-trained weights multiplied by each of ``scales`` (a perceptron's weights times c is
    its step size divided by c: the ranking at the start is unchanged), with the weight norm
    after pre-training and the size of one update on the new task. ``{row: (mean, s.e.)}``
    for nDCG@1 at feedback 1, over the first half of the feedbacks and the last quarter
    (1-10 and 16-20 of 20)."""
    setting = "new object and environment"
    sc = ex.learner_scale(cfg)
    per: dict[str, dict[int, list[float]]] = {}
    n = cfg.iterations
    early, late = max(1, n // 2), max(1, n // 4)
    early_name, late_name = f"feedbacks 1-{early}", f"feedbacks {n - late + 1}-{n}"

    def add(name: str, seed: int, value: float) -> None:
        per.setdefault(name, {}).setdefault(seed, []).append(value)

    for seed, world, user in ex._runs(cfg, cfg.seeds):
        for cls in TASK_CLASSES:
            pools = pretrain_pools(cfg, world, setting, cls, pretrain_tasks)
            pre = TPP(scale=sc)
            run_online(pre, user, _pretrain_stream(cfg, pools), ex.REPLACE_TOP)
            stream = [_test_pool(cfg, world, cls, setting, True)] * cfg.iterations
            add("||W|| after pre-training", seed, float(np.linalg.norm(pre.W)))
            z = pre.expanded(stream[0])
            add("||one update|| on the new task (median pair)", seed, float(np.median(
                np.linalg.norm(z[:, None, :] - z[None, :8, :], axis=2))))
            runs = [("untrained", TPP(scale=sc))]
            for c in scales:
                tpp = TPP(scale=sc)
                tpp.W = pre.W * c
                runs.append((f"pre-trained, weights x {c:g}", tpp))
            for name, learner in runs:
                got = run_online(learner, user, stream, ex.REPLACE_TOP).ndcg1
                add(f"{name}: feedback 1", seed, got[0])
                add(f"{name}: {early_name}", seed, float(np.mean(got[:early])))
                add(f"{name}: {late_name}", seed, float(np.mean(got[n - late:])))
    return {k: ex.mean_se([np.mean(v) for v in by_seed.values()]) for k, by_seed in per.items()}
