"""Table 2.1's protocol and baselines as the dissertation has them: a task's labelled pool
re-ranked at every iteration, and a Manual planner written from task knowledge only."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from learners.coactive import experiments as ex
from learners.coactive.algorithms import Manual, MMPOnline, ranking
from learners.coactive.users import population
from learners.coactive.world import LIFT, UPRIGHT, Context, SyntheticWorld, pooled


@pytest.fixture(scope="module")
def world() -> SyntheticWorld:
    return SyntheticWorld(0, n_candidates=6)


def test_a_pool_is_the_candidates_of_its_samples(world: SyntheticWorld) -> None:
    parts = [world.context("environment", "egg", 1, s) for s in (3, 4, 5)]
    pool = world.pool("environment", "egg", 1, [3, 4, 5])
    assert pool.n == sum(p.n for p in parts) == 18
    assert np.array_equal(pool.phi, np.concatenate([p.phi for p in parts]))
    assert np.array_equal(pool.length, np.concatenate([p.length for p in parts]))
    assert (pool.task_class, pool.obj, pool.environment) == (
        parts[0].task_class, parts[0].obj, parts[0].environment)
    other = world.context("environment", "box", 1, 3)
    with pytest.raises(ValueError, match="a pool holds samples of one task"):
        pooled([parts[0], other])
    with pytest.raises(ValueError, match="at least one context"):
        pooled([])


def test_a_pool_holds_each_trajectory_once_and_corrects_the_samples_candidates(
        world: SyntheticWorld) -> None:
    # section 2.5.3: diverse candidates; the sampler's repeated straight path is kept once
    a, b = (world.context("environment", "egg", 1, s) for s in (3, 4))
    calls: list[tuple[int, int]] = []

    def correct(top: int, target: int, step: float) -> list[np.ndarray]:
        calls.append((top, target))
        return []

    pool = pooled([a, a, b], correct=correct)
    assert pool.n == a.n + b.n == 12
    assert np.array_equal(pool.phi, np.concatenate([a.phi, b.phi]))
    assert np.array_equal(pool.length, np.concatenate([a.length, b.length]))
    pool.correct(0, a.n, 0.5)  # b's first candidate is the samples' candidate 2 * a.n
    assert calls == [(0, 2 * a.n)]
    assert pooled([a]).n == a.n and np.array_equal(pooled([a]).phi, a.phi)


def test_the_pool_protocol_re_ranks_one_labelled_set(world: SyntheticWorld) -> None:
    stream = ex._task_stream(world, "human", 0, 5, 100, pool=2)
    assert len(stream) == 5 and all(c is stream[0] for c in stream)
    assert stream[0].n == 12
    fresh = ex._task_stream(world, "human", 0, 5, 100)
    assert len({c.key for c in fresh}) == 5
    with pytest.raises(ValueError, match="pool must be 0"):
        ex._task_stream(world, "human", 0, 5, 100, pool=-1)
    cfg = ex.Config(seeds=(0,), users=1, tasks_per_class=1, iterations=3, candidates=6,
                    train_seeds=(100,), pool=2)
    table = ex.table21(cfg, mmp_c=1.0, algorithms=("TPP", "MMP-online"))
    assert 0 < table["TPP"]["mean"]["ndcg@1"][0] <= 1


def test_mmp_online_meets_contradictions_only_on_a_pool(world: SyntheticWorld) -> None:
    """Section 2.6.2: MMP-online 'accumulates many contradictory training examples'. Two
    demonstrations contradict when each is a non-demonstrated candidate of the other's
    example: possible only when iterations share candidates, as in a labelled pool."""
    [user] = population(1, seed=2)

    def contradictions(stream: list[Context]) -> int:
        mmp = MMPOnline(C=1.0)
        demos: list[tuple[str, int]] = []
        for ctx in stream:
            order = ranking(mmp, ctx)
            fb = user.feedback(ctx, order, "click-one-to-replace-top")
            if fb.index is not None:
                demos.append((ctx.key, fb.index))
            mmp.update(ctx, int(order[0]), fb)
        return sum(1 for i, a in enumerate(demos) for b in demos[i + 1:]
                   if a[0] == b[0] and a[1] != b[1])

    assert contradictions(ex._task_stream(world, "environment", 0, 12, 200)) == 0
    assert contradictions(ex._task_stream(world, "environment", 0, 12, 200, pool=2)) > 0


def _edited(ctx: Context, upright: list[float], lift: list[float], length: list[float]
            ) -> Context:
    phi_e = ctx.phi_E[:3].copy()
    for i in range(3):
        phi_e[i, UPRIGHT] = upright[i]
        phi_e[i, LIFT] = lift[i]
    return Context(ctx.key, ctx.task_class, ctx.obj, ctx.environment, ctx.phi_O[:3],
                   phi_e, np.array(length, dtype=float))


def test_manual_keeps_a_liquid_within_the_spill_limit_before_the_shortest_path(
        world: SyntheticWorld) -> None:
    # a mug: 0 is shortest but tilts 37 degrees (past the executor's 30), 1 stays within 26
    ctx = _edited(world.context("manipulation", "mug", 0, 0), [0.8, 0.9, 0.5],
                  [0.1, 0.1, 0.1], [2.0, 4.0, 1.0])
    assert ranking(Manual(), ctx).tolist() == [1, 0, 2]  # then the least violation


def test_manual_keeps_a_fragile_object_low_then_takes_the_shortest(
        world: SyntheticWorld) -> None:
    ctx = _edited(world.context("manipulation", "tomato", 0, 0), [1.0, 1.0, 1.0],
                  [0.40, 0.12, 0.05], [1.0, 3.0, 3.5])
    assert ranking(Manual(), ctx).tolist() == [1, 2, 0]
    box = _edited(world.context("manipulation", "cereal_box", 0, 0), [0.0, 1.0, 1.0],
                  [0.9, 0.1, 0.1], [1.0, 3.0, 3.5])
    assert ranking(Manual(), box).tolist() == [0, 1, 2]  # no attribute: geometry only


def test_the_pool_on_the_pybullet_world_corrects_towards_another_sample(tmp_path) -> None:
    from learners.coactive.sim import ManipulationWorld

    world = ManipulationWorld(0, n_candidates=3, cache_dir=tmp_path)
    pool = world.pool("environment", "mug", 0, [3, 4])
    first = world.context("environment", "mug", 0, 3)
    assert pool.n == first.n + world.context("environment", "mug", 0, 4).n
    assert pool.correct is not None
    options = pool.correct(0, pool.n - 1, 0.5)  # the top of sample 3 towards one of sample 4
    assert options and all(o.shape == pool.phi[0].shape for o in options)
    assert not any(np.allclose(o, pool.phi[0]) for o in options)
    cfg = replace(ex.Config(), world=ManipulationWorld.name)
    assert cfg.pool == 0  # the experiments' default stays the fresh protocol; benches set it


def test_re_rank_or_zero_g_clicks_among_the_top_three_else_corrects(
        world: SyntheticWorld) -> None:
    from learners.coactive.users import Feedback

    [user] = population(1, seed=5, noise=0.0, task_specific=0.0)
    ctx = world.pool("environment", "egg", 2, [0, 1])
    true = -np.array([user.regret_terms(ctx, j, Feedback("none", None))[0]
                      for j in range(ctx.n)])
    by = np.argsort(-true)  # best first
    kind = "re-rank-or-zero-g"
    # a better trajectory at rank 2: clicked, as a re-rank
    fb = user.feedback(ctx, np.array([by[3], by[0], *by[1:3], *by[4:]]), kind)
    assert fb.index == by[0] and fb.phi is None
    # the top three all worse than the top, better ones further down: a correction
    order = np.array([by[5], by[-1], by[-2], *by[:5], *by[6:-2]])
    fb = user.feedback(ctx, order, kind)
    assert fb.index is None and fb.phi is not None
    assert user.regret_terms(ctx, int(by[5]), fb)[1] > 0  # an improvement on the top
    # the best at the top: nothing to improve
    assert user.feedback(ctx, by, kind) == Feedback(kind, None)


def test_the_converged_ssvm_probe_reaches_a_lower_objective_with_a_certificate(
        world: SyntheticWorld) -> None:
    # bench/coactive_why.py --part solver: Train-SSVM solved to a duality gap, beside the
    # 60 warm-started subgradient steps MMP-online takes, on the very same examples
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "bench"))
    from coactive_why import ConvergedMMP, ssvm_objective

    [user] = population(1, seed=2)
    quick, exact = MMPOnline(C=1.0), ConvergedMMP(C=1.0, tol=1e-3)
    for s in range(8):
        ctx = world.context("human", "knife", 0, s)
        fb = user.feedback(ctx, ranking(quick, ctx), "click-one-to-replace-top")
        quick.update(ctx, int(ranking(quick, ctx)[0]), fb)
        if quick.examples:  # no feedback adds no example (and trains nothing)
            exact.examples = list(quick.examples)
            exact._train()
    assert len(exact.blocks) == len(quick.examples) >= 4
    # weak duality: primal - gap is a lower bound of the optimum, which the 60 steps cannot beat
    gap = exact.duality_gap()
    assert gap == pytest.approx(exact.gap) and gap >= -1e-9
    assert ssvm_objective(exact) - gap <= ssvm_objective(quick) + 1e-9
    assert ssvm_objective(exact) <= ssvm_objective(quick) + 1e-9


def test_the_accepted_top_reading_is_an_option_of_the_experiments() -> None:
    # Config.mmp_accept_top (bench/coactive_table21.py --mmp-accept-top) reaches MMP-online:
    # truthful users often keep the top, so the two readings of Algorithm 2 rank differently
    cfg = ex.Config(seeds=(0,), users=1, tasks_per_class=1, iterations=8, candidates=8,
                    train_seeds=(100,), pool=2, judgment="truthful")
    runs = [ex.table21(replace(cfg, mmp_accept_top=a), mmp_c=1.0, algorithms=("MMP-online",))
            ["MMP-online"] for a in (False, True)]
    assert runs[0] != runs[1]
