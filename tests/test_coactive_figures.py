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
def test_pre_training_never_sees_a_test_task(world, setting: str) -> None:
    tests = {cls: fg.test_task(world, cls, setting) for cls in TASK_CLASSES}
    test_objects = {o for o, _ in tests.values()}
    test_envs = {e for _, e in tests.values()}
    tasks = fg.training_tasks(world, setting, 15)
    assert len(tasks) == 15 and len(set(tasks)) > 6  # several distinct other tasks
    assert {c for c, _, _ in tasks} == set(TASK_CLASSES)
    for cls, obj, env in tasks:
        assert (obj, env) != tests[cls]
        if setting != "new environment":  # a new object: no class's test object is held
            assert obj not in test_objects
        if setting != "new object":       # a new environment: no test layout is trained on
            assert env not in test_envs
    if setting == "new environment":      # only the environment is new: the objects are not
        assert test_objects & {o for _, o, _ in tasks}
    if setting == "new object":
        assert test_envs & {e for _, _, e in tasks}


def test_training_pools_are_other_tasks_pools() -> None:
    world = SyntheticWorld(0, n_candidates=6)
    for setting in ex.SETTINGS:
        pools = fg.pretrain_pools(TINY, world, setting, tasks=6)
        test_keys = {fg._test_pool(TINY, world, cls, setting).key for cls in TASK_CLASSES}
        assert len(pools) == 6 and all(p.n == 2 * 6 for p in pools)
        assert not test_keys & {p.key for p in pools}
    with pytest.raises(ValueError, match="unknown setting 'new table'.*new object"):
        fg.training_tasks(world, "new table", 3)
    with pytest.raises(ValueError, match="at least one task, got 0"):
        fg.training_tasks(world, "new object", 0)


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
    gen = fg.generalization(TINY, mmp_c=1.0)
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
    oracle = fg.oracle_crossover(TINY)
    assert len(oracle["oracle_c"]) == len(TINY.seeds)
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
