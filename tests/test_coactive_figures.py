"""Figs. 2.10-2.12 and the regret study on Table 2.1's labelled-pool protocol
(learners/coactive/figures.py): pre-training on other tasks only, the same pools as
Table 2.1, the fresh-candidate protocol kept for ``pool == 0``."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from learners.coactive import experiments as ex
from learners.coactive import figures as fg
from learners.coactive.sim import ManipulationWorld
from learners.coactive.world import TASK_CLASSES, SyntheticWorld

TINY = ex.Config(seeds=(0, 1), users=1, tasks_per_class=1, iterations=4, candidates=6,
                 pretrain=6, train_seeds=(100,), pool=2)


@pytest.mark.parametrize("world", [SyntheticWorld(0, n_candidates=6), ManipulationWorld(0)],
                         ids=["synthetic", "pybullet"])
@pytest.mark.parametrize("setting", ex.SETTINGS)
@pytest.mark.parametrize("test_class", TASK_CLASSES)
def test_pre_training_never_sees_the_test_task(world, setting: str, test_class: str) -> None:
    test_obj, test_env = fg.test_task(world, test_class, setting)
    test_envs = {fg.test_task(world, c, setting)[1] for c in TASK_CLASSES} | {
        len(world.environments) - 2, len(world.environments) - 1}
    tasks = fg.training_tasks(world, setting, 15, test_class)
    assert len(tasks) == 15 and len(set(tasks)) > 6  # several distinct other tasks
    assert {c for c, _, _ in tasks} == set(TASK_CLASSES)
    for cls, obj, env in tasks:
        assert (cls, obj, env) != (test_class, test_obj, test_env)
        if setting != "new environment":  # a new object: held in no training task
            assert obj != test_obj
        if setting != "new object":       # a new environment: no test layout is trained on
            assert env not in test_envs
    if setting == "new environment":      # only the environment is new: the object is not
        assert test_obj in {o for _, o, _ in tasks}
    if setting == "new object":
        assert test_env in {e for _, _, e in tasks}


def test_training_pools_are_other_tasks_pools() -> None:
    world = SyntheticWorld(0, n_candidates=6)
    for setting in ex.SETTINGS:
        for cls in TASK_CLASSES:
            pools = fg.pretrain_pools(TINY, world, setting, cls, tasks=6)
            assert len(pools) == 6 and all(p.n == 2 * 6 for p in pools)
            assert fg._test_pool(TINY, world, cls, setting).key not in {p.key for p in pools}
    with pytest.raises(ValueError, match="unknown setting 'new table'.*new object"):
        fg.training_tasks(world, "new table", 3, "human")
    with pytest.raises(ValueError, match="at least one task, got 0"):
        fg.training_tasks(world, "new object", 0, "human")
    with pytest.raises(ValueError, match="unknown task class 'kitchen'.*manipulation"):
        fg.training_tasks(world, "new object", 3, "kitchen")


def test_fig2_11_runs_on_table21s_pools() -> None:
    """The replace-top curve of Fig. 2.11 is Table 2.1's TPP on the same tasks and pools."""
    top = fg.feedback_types(TINY, kinds=(ex.REPLACE_TOP,))[ex.REPLACE_TOP]["avg"][0]
    table = ex.table21(TINY, mmp_c=1.0, algorithms=("TPP",))
    assert top == pytest.approx(table["TPP"]["mean"]["ndcg@1"][0])
    fresh = ex.table21(replace(TINY, pool=0), mmp_c=1.0, algorithms=("TPP",))
    assert top != pytest.approx(fresh["TPP"]["mean"]["ndcg@1"][0])
    fb = fg.feedback_types(TINY, kinds=(ex.REPLACE_TOP, "approximate-argmax"))
    for kind in (ex.REPLACE_TOP, "approximate-argmax"):
        c = fb[kind]
        assert len(c["mean"]) == TINY.iterations and len(c["seed_avg"]) == len(TINY.seeds)
        assert 0 <= c["first"][0] <= 1 and c["avg"][1] >= 0 and c["level"] == 0.85


def test_pre_trained_learners_start_from_other_tasks_feedback() -> None:
    gen = fg.generalization(TINY, mmp_c=1.0, pretrain_tasks=3)
    assert set(gen) == set(ex.SETTINGS)
    for setting in ex.SETTINGS:
        g = gen[setting]
        assert len(g["TPP pre-trained"]["mean"]) == TINY.iterations
        # untrained learners rank the first time with zero weights: the same order
        assert g["TPP untrained"]["first"] == g["MMP-online untrained"]["first"]
        assert g["Manual"]["mean"] == [g["Manual"]["mean"][0]] * TINY.iterations
    assert any(gen[s]["TPP pre-trained"]["mean"] != gen[s]["TPP untrained"]["mean"]
               for s in ex.SETTINGS)


def test_oracle_and_regret_on_pools() -> None:
    oracle = fg.oracle_crossover(TINY, pretrain_tasks=3)
    assert len(oracle["oracle_c"]) == len(TINY.seeds) * TINY.users * 3  # per class
    assert all(c in ex.C_GRID for c in oracle["oracle_c"])
    assert len(oracle["TPP pre-trained"]["task_crossovers"]) == len(TINY.seeds) * 3
    flat = np.array(oracle["Oracle-SVM"]["mean"])
    assert np.allclose(flat, flat[0])  # it never learns from feedback
    reg = fg.regret(TINY, T=12, kinds=(ex.REPLACE_TOP,))[ex.REPLACE_TOP]
    assert len(reg["regret"]) == len(reg["se"]) == 12
    assert all(r <= b for r, b in zip(reg["regret"], reg["bound"], strict=True))


def test_pool_zero_keeps_the_fresh_protocol() -> None:
    fresh = replace(TINY, pool=0)
    assert fg.generalization(fresh) == ex.generalization(fresh)
    assert fg.oracle_crossover(fresh)["TPP untrained"]["mean"] == \
        ex.oracle_crossover(fresh)["TPP untrained"]["mean"]


def test_a_shuffled_pool_is_the_same_set_in_a_fixed_order() -> None:
    world = SyntheticWorld(0, n_candidates=6)
    pool = world.pool("human", "knife", 1, [3, 4])
    a, b = fg.shuffled(pool), fg.shuffled(pool)
    assert np.array_equal(a.phi, b.phi) and not np.array_equal(a.phi, pool.phi)
    perm = [int(np.flatnonzero((pool.phi == row).all(axis=1))[0]) for row in a.phi]
    assert sorted(perm) == list(range(pool.n))
    assert np.array_equal(a.length, pool.length[perm])
    assert (a.task_class, a.obj, a.environment) == (pool.task_class, pool.obj, pool.environment)
    assert a.correct is None


def test_the_transfer_diagnostic_has_its_references() -> None:
    rows = fg.transfer(replace(TINY, seeds=(0,)), pretrain_tasks=3)
    assert len([r for r in rows if r.startswith("Oracle-SVM")]) == 2 * len(ex.C_GRID)
    for name, (mean, se) in rows.items():
        assert 0 < mean <= 1 and se == 0.0, name
    assert {"Geometric", "TPP after pre-training", "first candidate of the planner's order",
            "reference: the user's s* without its task-specific part"} <= set(rows)


def test_rescaled_pre_trained_weights_rank_alike_at_first() -> None:
    rows = fg.adaptation(replace(TINY, seeds=(0,)), scales=(1.0, 0.1), pretrain_tasks=3)
    assert rows["pre-trained, weights x 1: feedback 1"] == rows[
        "pre-trained, weights x 0.1: feedback 1"]  # scaling w keeps its ranking
    assert rows["||W|| after pre-training"][0] > 0
    # TINY has 4 feedbacks: the first half and the last quarter, never an empty window
    assert {f"untrained: feedbacks {r}" for r in ("1-2", "4-4")} <= set(rows)
    assert all(np.isfinite(v[0]) for v in rows.values())


def test_fig2_11_on_fresh_candidates_is_the_earlier_function_with_errors() -> None:
    fresh = replace(TINY, pool=0)
    kinds = (ex.REPLACE_TOP, "approximate-argmax")
    ours, theirs = fg.feedback_types(fresh, kinds), ex.feedback_types(fresh, kinds)
    for kind in kinds:
        assert ours[kind]["mean"] == theirs[kind]["mean"]
        assert ours[kind]["alpha"] == theirs[kind]["alpha"]
        assert len(ours[kind]["seed_avg"]) == len(TINY.seeds)
