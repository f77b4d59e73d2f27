"""Common random numbers in Table 2.1 (docs/learners.md, Protocol): every learner meets the
same user with the same noise stream, and the table reports paired differences TPP - X."""

from __future__ import annotations

import numpy as np
import pytest

from learners.coactive import experiments as ex
from learners.coactive.algorithms import TPP
from learners.coactive.session import run_online
from learners.coactive.users import population
from learners.coactive.world import SyntheticWorld

CFG = ex.Config(seeds=(0, 1), users=1, tasks_per_class=1, iterations=5, candidates=8,
                train_seeds=(100,), pool=2)
KIND = "click-one-to-replace-top"


def _answers(session) -> list:
    return [(fb.index, None if fb.phi is None else fb.phi.tobytes()) for fb in session.given]


def test_two_learners_that_rank_alike_get_the_same_feedback() -> None:
    world = SyntheticWorld(0, n_candidates=8)
    [user] = population(1, seed=0, noise=1.0)
    stream = ex._task_stream(world, "human", 0, 8, 100, pool=2)
    first = run_online(TPP(), user.fork((2, 0)), stream, KIND)
    second = run_online(TPP(), user.fork((2, 0)), stream, KIND)
    assert first.feedbacks > 0 and _answers(first) == _answers(second)
    assert first.ndcg1 == second.ndcg1
    # the shared stream (the old design): the second learner meets other draws
    a, b = run_online(TPP(), user, stream, KIND), run_online(TPP(), user, stream, KIND)
    assert _answers(a) != _answers(b)
    # a fork keeps what is hidden hidden and the labels (no random numbers) equal
    twin = user.fork(3)
    assert not hasattr(twin, "weights") and repr(twin) == repr(user)
    assert np.array_equal(twin.labels(stream[0]), user.labels(stream[0]))


def test_fork_rejects_a_bad_key_and_changes_nothing() -> None:
    [user] = population(1, seed=0)
    state = user._rng.bit_generator.state
    for bad in ((), (-1,), ("a",), (1.5,)):
        with pytest.raises(ValueError, match="non-negative integers"):
            user.fork(bad)  # type: ignore[arg-type]
    assert user._rng.bit_generator.state == state


def test_a_learners_run_does_not_depend_on_who_ran_before() -> None:
    alone = ex.table21(CFG, mmp_c=1.0, algorithms=("TPP",))
    after = ex.table21(CFG, mmp_c=1.0, algorithms=("MMP-online", "Manual", "TPP"))
    assert alone["TPP"] == after["TPP"]


def test_the_table_reports_paired_differences() -> None:
    table = ex.table21(CFG, mmp_c=1.0, algorithms=("Manual", "MMP-online", "TPP"))
    assert set(table["paired"]) == {"Manual", "MMP-online"}
    for x in ("Manual", "MMP-online"):
        for cls in ("manipulation", "environment", "human", "mean"):
            for metric in ("ndcg@1", "ndcg@3"):
                d = table["paired"][x][cls][metric]
                # the mean paired difference is the difference of the means (same runs)
                want = table["TPP"][cls][metric][0] - table[x][cls][metric][0]
                assert d["mean"] == pytest.approx(want, abs=1e-12)
                assert d["se"] >= 0 and 0 <= d["ahead"] <= d["seeds"] == len(CFG.seeds)
    assert "paired" not in ex.table21(CFG, mmp_c=1.0, algorithms=("Manual",))


def test_the_bench_prints_the_paired_table(capsys: pytest.CaptureFixture[str]) -> None:
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "bench" / "coactive_table21.py"
    spec = importlib.util.spec_from_file_location("coactive_table21", path)
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    table = ex.table21(CFG, mmp_c=1.0, algorithms=("Geometric", "MMP-online", "TPP"))
    bench.print_paired(table)
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("  paired TPP - X")
    assert [ln.split()[1] for ln in lines[1:]] == ["MMP-online", "Geometric"]
    d = table["paired"]["MMP-online"]["mean"]["ndcg@1"]
    assert f"{d['mean']:+.2f}±{d['se']:.2f}" in lines[1] and "of 2]" in lines[1]
    bench.print_paired(ex.table21(CFG, mmp_c=1.0, algorithms=("Manual",)))
    assert capsys.readouterr().out == ""
