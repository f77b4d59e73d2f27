"""Common random numbers in Figs. 2.10, 2.12 and the regret figure (docs/learners.md,
Protocol): every learner's session on a new task meets the same fork of the user, and
pre-training draws from forks of its own."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from learners.coactive import experiments as ex
from learners.coactive import figures as fg
from learners.coactive.algorithms import TPP
from learners.coactive.session import run_online
from learners.coactive.world import TASK_CLASSES

TINY = ex.Config(seeds=(0, 1), users=1, tasks_per_class=1, iterations=6, candidates=8,
                 pretrain=6, train_seeds=(100,), pool=2)
FRESH = replace(TINY, pool=0)


def _raw(per: dict) -> dict:
    return per  # every run's curve, not the summary: runs are compared one by one


def test_learners_that_rank_alike_get_the_same_feedback_on_the_new_task() -> None:
    # without pre-training a pre-trained learner ranks as an untrained one: the same feedback,
    # the same curve, on the fresh protocol and on pools
    for cfg, streams in ((replace(FRESH, pretrain=0), None),
                         (TINY, lambda world, cls, setting: (
                             [], [fg._test_pool(TINY, world, cls, setting, True)] * 6))):
        gen = ex.generalization(cfg, streams=streams, summarize=_raw)
        for setting in ex.SETTINGS:
            runs = gen[setting]
            assert runs["TPP pre-trained"] == runs["TPP untrained"]
            assert runs["MMP-online pre-trained"] == runs["MMP-online untrained"]
        # and the curves moved: the learners did get feedback
        assert any(len(set(curve)) > 1 for s in ex.SETTINGS
                   for runs in gen[s]["TPP untrained"].values() for curve in runs)


def test_a_learners_fig2_10_curve_does_not_depend_on_who_ran_before() -> None:
    full = ex.generalization(FRESH)
    alone = ex.generalization(FRESH, algorithms=("TPP untrained",))
    backwards = ex.generalization(FRESH, algorithms=tuple(reversed(
        ex.GENERALIZATION_ALGORITHMS)))
    for setting in ex.SETTINGS:
        assert alone[setting]["TPP untrained"] == full[setting]["TPP untrained"]
        assert backwards[setting] == full[setting]


def test_generalization_refuses_an_unknown_algorithm() -> None:
    with pytest.raises(ValueError, match="unknown generalization algorithms.*TPP untrained"):
        ex.generalization(FRESH, algorithms=("TPP", "Manual"))
    with pytest.raises(ValueError, match="unknown generalization algorithms"):
        ex.generalization(FRESH, algorithms=())


def test_fig2_12s_untrained_tpp_meets_the_test_fork_only() -> None:
    setting = "new object and environment"
    oracle = fg.oracle_crossover(TINY, pretrain_tasks=3)
    sc = ex.learner_scale(TINY)
    per_seed: dict[int, list[list[float]]] = {}
    for seed, world, user in ex._runs(TINY, TINY.seeds):
        for cls in TASK_CLASSES:
            stream = [fg._test_pool(TINY, world, cls, setting, True)] * TINY.iterations
            twin = user.fork(ex.fork_key("test", setting, cls))
            per_seed.setdefault(seed, []).append(
                run_online(TPP(scale=sc), twin, stream, ex.REPLACE_TOP).ndcg1)
    alone = np.mean([np.mean(v, axis=0) for v in per_seed.values()], axis=0)
    assert np.allclose(oracle["TPP untrained"]["mean"], alone)


def test_a_kinds_regret_does_not_depend_on_the_kinds_before_it() -> None:
    kinds = (ex.REPLACE_TOP, "click-one-from-5")
    both = fg.regret(TINY, T=8, kinds=kinds)
    alone = fg.regret(TINY, T=8, kinds=kinds[1:])
    assert both[kinds[1]] == alone[kinds[1]]
    fresh = ex.regret(replace(FRESH, seeds=(0,)), T=8, kinds=kinds)
    assert fresh[kinds[1]] == ex.regret(replace(FRESH, seeds=(0,)), T=8,
                                        kinds=kinds[1:])[kinds[1]]


def test_fork_keys_never_collide_and_bad_ones_are_refused() -> None:
    keys = [ex.fork_key(p, s, c) for p in ("test", "pretrain") for s in ex.SETTINGS
            for c in TASK_CLASSES]
    table21 = {(c, t) for c in range(len(TASK_CLASSES)) for t in range(1000)}
    assert len(set(keys)) == len(keys) and ex.REGRET_KEY not in keys
    assert not (set(keys) | {ex.REGRET_KEY}) & table21
    with pytest.raises(ValueError, match="unknown fork purpose 'train'"):
        ex.fork_key("train", ex.SETTINGS[0], "human")
    with pytest.raises(ValueError, match="unknown setting 'new'"):
        ex.fork_key("test", "new", "human")
    with pytest.raises(ValueError, match="unknown task class 'kitchen'"):
        ex.fork_key("test", ex.SETTINGS[0], "kitchen")


def test_the_bench_prints_paired_differences_from_a_stored_run(
        capsys: pytest.CaptureFixture[str]) -> None:
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "bench" / "coactive_figures.py"
    spec = importlib.util.spec_from_file_location("coactive_figures_bench", path)
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    curves = {"TPP pre-trained": {"seed_avg": [0.8, 0.7, 0.9]},
              "TPP untrained": {"seed_avg": [0.7, 0.75, 0.8]},
              "Oracle-SVM": {"mean": [0.6]}}  # no per-seed figures: left out
    lines = bench.paired_lines(curves, [("TPP pre-trained", "TPP untrained"),
                                        ("TPP pre-trained", "Oracle-SVM")])
    assert lines == ["    paired TPP pre-trained - TPP untrained: +0.050±0.050 "
                     "(ahead in 2 of 3 seeds)"]
    bench.print_stored_paired({"fig2_12": curves})
    out = capsys.readouterr().out.splitlines()
    assert out == ["Fig. 2.12, paired differences of the mean nDCG@1 over the feedbacks:", lines[0]]
