"""Coactive learning (chapter 2) on tiny configurations: features, hidden users, feedback,
TPP / MMP-online / Oracle-SVM / baselines, nDCG, regret against eq. A.2, the experiments."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from learners.coactive import experiments as ex
from learners.coactive.algorithms import TPP, Geometric, Manual, MMPOnline, OracleSVM, ranking
from learners.coactive.session import Session, evaluate_ranker, ndcg, run_online
from learners.coactive.users import FEEDBACK_KINDS, Feedback, User, likert, population
from learners.coactive.world import CONCEPTS, N_E, N_O, SyntheticWorld, attribute_mask

TINY = ex.Config(seeds=(0, 1), users=1, tasks_per_class=1, iterations=4, candidates=8,
                 pretrain=4, train_seeds=(100,))


@pytest.fixture(scope="module")
def world() -> SyntheticWorld:
    return SyntheticWorld(0, n_candidates=12)


def test_features_have_the_dimensions_of_section_2_5(world: SyntheticWorld) -> None:
    ctx = world.context("human", "knife", 1, 0)
    assert ctx.phi_O.shape == (12, 6, 6, 4) and ctx.phi_E.shape == (12, N_E) == (12, 75)
    assert ctx.phi.shape == (12, N_O + N_E) and ctx.expanded().shape == (12, 7 * 219)
    # phi_O[p, q] is zero unless the held object has attribute q (eq. 2.3): a knife is sharp
    sharp = 2
    assert not np.delete(ctx.phi_O, sharp, axis=2).any()
    # the expanded map scores sum_a w_a . phi over the object's concepts
    W = np.random.default_rng(0).normal(size=(7, 219))
    assert np.allclose(ctx.expanded() @ W.ravel(), ctx.phi @ (ctx.mask @ W))


def test_contexts_are_deterministic_and_samples_differ(world: SyntheticWorld) -> None:
    a = world.context("environment", "egg", 2, 5)
    b = SyntheticWorld(0, n_candidates=12).context("environment", "egg", 2, 5)
    c = world.context("environment", "egg", 2, 6)
    assert np.array_equal(a.phi, b.phi) and not np.array_equal(a.phi, c.phi)


def test_bad_world_input_names_the_choices(world: SyntheticWorld) -> None:
    with pytest.raises(ValueError, match="unknown task class 'kitchen'"):
        world.context("kitchen", "egg", 0, 0)
    with pytest.raises(ValueError, match="no object 'anvil' in task class 'human'"):
        world.context("human", "anvil", 0, 0)
    with pytest.raises(ValueError, match="unknown attribute"):
        attribute_mask(["squishy"])


def test_ndcg_matches_the_definition() -> None:
    labels = np.array([3, 2, 3, 1, 2])
    ranked = labels[[0, 1, 2]]  # shown order: 3, 2, 3
    dcg = 3 + 2 / np.log2(3) + 3 / np.log2(4)
    idcg = 3 + 3 / np.log2(3) + 2 / np.log2(4)
    assert ndcg(ranked, labels, 3) == pytest.approx(dcg / idcg)
    assert ndcg(labels[[3]], labels, 1) == pytest.approx(1 / 3)
    assert ndcg(np.sort(labels)[::-1], labels, 3) == pytest.approx(1.0)


def test_likert_labels_are_1_to_5_and_follow_the_scores() -> None:
    s = np.sort(np.random.default_rng(0).normal(size=500))
    lab = likert(s)
    assert lab.min() == 1 and lab.max() == 5 and (np.diff(lab) >= 0).all()


def test_users_weights_are_not_reachable_through_the_object() -> None:
    [user] = population(1, seed=0)
    for name in User.__slots__:
        assert not isinstance(getattr(user, name), np.ndarray), name
    assert not hasattr(user, "__dict__")
    # learners' API takes a context and feedback, never a user
    for cls in (TPP, MMPOnline):
        params = inspect.signature(cls.update).parameters
        assert list(params) == ["self", "ctx", "shown", "feedback"]


@pytest.mark.parametrize("kind", FEEDBACK_KINDS)
def test_feedback_is_alpha_informative_in_expectation(world: SyntheticWorld, kind: str) -> None:
    [user] = population(1, seed=3, task_specific=0.0)
    rng = np.random.default_rng(0)
    rooms, gains = [], []
    for i in range(60):
        ctx = world.context("manipulation", "mug", i % 6, 100 + i)
        order = rng.permutation(ctx.n)
        fb = user.feedback(ctx, order, kind)
        room, gain, _ = user.regret_terms(ctx, int(order[0]), fb)
        rooms.append(room)
        gains.append(gain)
    rooms, gains = np.array(rooms), np.array(gains)
    assert gains.mean() > 0.05 * rooms.mean()  # E[s*(ybar)] - s*(y) >= alpha (room) - xi
    assert (gains <= rooms + 1e-9).all()  # nobody improves past the best candidate


def test_unknown_feedback_kind_is_refused(world: SyntheticWorld) -> None:
    [user] = population(1)
    ctx = world.context("manipulation", "mug", 0, 0)
    with pytest.raises(ValueError, match="unknown feedback kind 'wink'"):
        user.feedback(ctx, np.arange(ctx.n), "wink")


def test_tpp_update_is_algorithm_1(world: SyntheticWorld) -> None:
    ctx = world.context("environment", "pan", 0, 1)
    tpp = TPP()
    tpp.update(ctx, 0, Feedback("click-one-to-replace-top", 3))
    assert np.allclose(tpp.W, np.outer(ctx.mask, ctx.phi[3] - ctx.phi[0]))
    before = tpp.W.copy()
    tpp.update(ctx, 3, Feedback("click-one-to-replace-top", None))  # top kept: no update
    assert np.array_equal(tpp.W, before)
    corrected = ctx.phi[0] + 0.5
    tpp.update(ctx, 0, Feedback("waypoint-correction", None, corrected))
    assert np.allclose(tpp.W - before, np.outer(ctx.mask, corrected - ctx.phi[0]))
    rows = tpp.rows()
    assert list(rows) == list(CONCEPTS)
    assert rows["fragile"][0].shape == (6, 6, 4) and rows["fragile"][1].shape == (75,)


def test_tpp_learns_a_task_and_beats_geometric(world: SyntheticWorld) -> None:
    [user] = population(1, seed=1)
    stream = [world.context("human", "knife", 2, s) for s in range(40)]
    session = run_online(TPP(), user, stream, "click-one-to-replace-top")
    geometric = run_online(Geometric(), user, stream, "click-one-to-replace-top")
    assert np.mean(session.ndcg3[-15:]) > np.mean(session.ndcg3[:3])
    assert np.mean(session.ndcg3[-15:]) > np.mean(geometric.ndcg3[-15:])
    assert session.feedbacks > 0


def test_mmp_online_trains_on_all_feedback(world: SyntheticWorld) -> None:
    [user] = population(1, seed=2)
    stream = [world.context("environment", "egg", 0, s) for s in range(6)]
    mmp = MMPOnline(C=1.0)
    session = run_online(mmp, user, stream, "click-one-from-5")
    # one example per feedback (an accepted top is none), each retrained on with the rest
    assert 0 < session.feedbacks < 6 and len(mmp.examples) == session.feedbacks
    assert np.abs(mmp.W).sum() > 0
    accepting = MMPOnline(C=1.0, accept_top=True)
    run_online(accepting, population(1, seed=2)[0], stream, "click-one-from-5")
    assert len(accepting.examples) == 6


def test_oracle_svm_ranks_what_it_was_labelled_on(world: SyntheticWorld) -> None:
    [user] = population(1, seed=4)
    contexts = world.contexts("manipulation", 8)
    oracle = OracleSVM(C=1.0).fit(contexts, [user.labels(c) for c in contexts])
    assert evaluate_ranker(oracle, contexts, user)["ndcg@3"] > 0.8
    flat = [np.full(c.n, 3) for c in contexts]
    with pytest.raises(ValueError, match="different labels"):
        OracleSVM().fit(contexts, flat)


def test_baselines_rank_by_their_rules(world: SyntheticWorld) -> None:
    ctx = world.context("manipulation", "bottle", 0, 0)
    assert ranking(Geometric(), ctx)[0] == int(np.argmin(ctx.length))
    assert Manual().scores(ctx).shape == (ctx.n,)


def test_regret_stays_under_the_bound_of_eq_a2() -> None:
    out = ex.regret(ex.Config(seeds=(0,), users=1, candidates=10), T=15,
                    kinds=("click-one-to-replace-top",))
    r = out["click-one-to-replace-top"]
    assert all(a <= b for a, b in zip(r["regret"], r["bound"], strict=True))


def test_experiments_run_on_a_tiny_configuration() -> None:
    table = ex.table21(TINY, mmp_c=1.0)
    for alg in ("Geometric", "Manual", "MMP-online", "TPP"):
        for cls in ("manipulation", "environment", "human", "mean"):
            (m1, se1), (m3, _) = table[alg][cls]["ndcg@1"], table[alg][cls]["ndcg@3"]
            assert 0 <= m1 <= 1 and 0 <= m3 <= 1 and se1 >= 0
    gen = ex.generalization(TINY)
    assert set(gen) == set(ex.SETTINGS)
    assert len(gen["new object"]["TPP pre-trained"]["mean"]) == TINY.iterations
    fb = ex.feedback_types(TINY, kinds=("click-one-to-replace-top", "approximate-argmax"))
    assert 0 < fb["click-one-to-replace-top"]["alpha"] <= 1
    oracle = ex.oracle_crossover(TINY)
    assert len(oracle["Oracle-SVM"]["mean"]) == TINY.iterations


def test_crossover_is_the_first_iteration_staying_ahead() -> None:
    assert ex.crossover([0.1, 0.2, 0.9, 0.9, 0.9, 0.9], 0.6) == 2
    assert ex.crossover([0.9, 0.1, 0.1, 0.1], 0.5) is None


def test_manipulation_world_contexts_have_the_planners_features(tmp_path) -> None:
    from learners.coactive.sim import ManipulationWorld
    from planners.manipulation import FEATURE_NAMES

    world = ManipulationWorld(0, n_candidates=4, cache_dir=tmp_path)
    ctx = world.context("human", "knife", 0, 0)
    assert ctx.phi.shape == (ctx.n, len(FEATURE_NAMES)) and 1 <= ctx.n <= 4
    assert ctx.obj.attributes == ("sharp",) and (ctx.length > 0).all()
    cached = ManipulationWorld(0, n_candidates=4, cache_dir=tmp_path).context("human", "knife",
                                                                              0, 0)
    assert np.array_equal(cached.phi, ctx.phi)  # the cache gives back what was sampled
    with pytest.raises(ValueError, match="no object 'anvil'"):
        world.context("human", "anvil", 0, 0)


def test_users_prefer_in_units_of_feature_spread(world: SyntheticWorld) -> None:
    from learners.coactive.users import feature_scale

    contexts = world.contexts("manipulation", 3)
    scale = feature_scale(contexts)
    assert scale.shape == (219,) and np.isinf(scale[:N_O]).any()  # never-varying phi_O dims
    [unit] = population(1, seed=0, task_specific=0.0, scale=scale)
    [wide] = population(1, seed=0, task_specific=0.0, scale=scale * 10)
    for ctx in contexts:  # every spread x 10: every score / 10, the same labels
        assert np.array_equal(unit.labels(ctx), wide.labels(ctx))
        assert unit.regret_terms(ctx, 0, Feedback("x", 1))[0] == pytest.approx(
            10 * wide.regret_terms(ctx, 0, Feedback("x", 1))[0])


IMPROVING = ["click-one-to-replace-top", "click-one-from-5", "waypoint-correction",
             "re-rank-or-zero-g"]


def _gains(world: SyntheticWorld, user, kind: str, n: int = 80
           ) -> tuple[np.ndarray, np.ndarray, list[tuple]]:
    """(rooms, gains) of ``n`` feedbacks on random rankings, and (ctx, top, fb) of each."""
    rng = np.random.default_rng(1)
    rooms, gains, given = [], [], []
    for i in range(n):
        ctx = world.context("environment", "egg", i % 6, 300 + i)
        order = rng.permutation(ctx.n)
        fb = user.feedback(ctx, order, kind)
        room, gain, _ = user.regret_terms(ctx, int(order[0]), fb)
        rooms.append(room)
        gains.append(gain)
        given.append((ctx, int(order[0]), fb))
    return np.array(rooms), np.array(gains), given


@pytest.mark.parametrize("judgment", ["truthful", "likert"])
@pytest.mark.parametrize("kind", IMPROVING)
def test_improvement_feedback_is_never_worse_than_the_top(world: SyntheticWorld,
                                                          kind: str, judgment: str) -> None:
    # truthful: perception noise only picks which truly better one; likert: the expert's
    # grade of the feedback is above the top's (so its s* is too)
    [user] = population(1, seed=5, noise=1.0, judgment=judgment)
    _, gains, given = _gains(world, user, kind)
    clicked = [g for g, (_, _, fb) in zip(gains, given, strict=True)
               if fb.index is not None or fb.phi is not None]
    assert len(clicked) > 30 and min(clicked) > 0
    if judgment == "likert":
        for ctx, top, fb in given:
            if fb.index is not None:
                lab = user.labels(ctx)
                assert lab[fb.index] > lab[top]


@pytest.mark.parametrize("kind", IMPROVING)
def test_noisy_feedback_is_alpha_informative_with_slack(world: SyntheticWorld,
                                                        kind: str) -> None:
    # section 2.4: a user who perceives s* with noise now and then calls a worse trajectory
    # better (that violation is the slack xi_t), yet improves on the top in expectation
    [user] = population(1, seed=5, noise=1.0)
    assert user.judgment == "noisy"  # the default
    rooms, gains, given = _gains(world, user, kind, n=120)
    clicked = np.array([fb.index is not None or fb.phi is not None for _, _, fb in given])
    assert (gains[clicked] < 0).any()  # some feedback is truly worse than the top
    assert gains.mean() > 0.05 * rooms.mean()  # E[s*(ybar)] - s*(y) >= alpha (room) - xi
    s = Session(regret=rooms.tolist(), gain=gains.tolist())
    alpha, xi = s.alpha_slack()
    assert 0 < alpha <= 1 and sum(xi) > 0


def test_an_unknown_judgment_is_refused_with_the_choices() -> None:
    with pytest.raises(ValueError, match="unknown judgment 'psychic'.*noisy, truthful, likert"):
        population(1, judgment="psychic")


def _rescaled(ctx, factor: np.ndarray):
    from learners.coactive.world import Context

    phi = ctx.phi * factor
    return Context(ctx.key, ctx.task_class, ctx.obj, ctx.environment,
                   phi[:, :N_O].reshape(ctx.n, 6, 6, 4), phi[:, N_O:], ctx.length)


def test_standardized_learners_do_not_depend_on_feature_units(world: SyntheticWorld) -> None:
    # pybullet features span 1e-4 (spectral powers) to ~3 (angles): a learner that sees
    # phi / spread ranks the same whatever the units, and publishes raw-unit weights
    from learners.coactive.users import feature_scale

    stream = [world.context("human", "knife", 1, s) for s in range(12)]
    scale = feature_scale(world.contexts("human", 6, start=500))
    factor = 10.0 ** np.random.default_rng(0).uniform(-4, 1, N_O + N_E)
    [user] = population(1, seed=2)
    for make in (lambda sc: TPP(scale=sc), lambda sc: MMPOnline(C=1.0, scale=sc)):
        a, b = make(scale), make(scale * factor)
        for ctx in stream:
            big = _rescaled(ctx, factor)
            assert np.array_equal(ranking(a, ctx), ranking(b, big))
            fb = user.feedback(ctx, ranking(a, ctx), "click-one-to-replace-top")
            top = int(ranking(a, ctx)[0])
            a.update(ctx, top, fb)
            b.update(big, top, fb)
        raw = b.raw_weights()
        assert np.allclose(big.phi @ (big.mask @ raw), b.scores(big))
    w_O, w_E = b.rows()["sharp"]
    assert np.allclose(np.concatenate([w_O.ravel(), w_E]), raw[CONCEPTS.index("sharp")])
    with pytest.raises(ValueError, match="scale must be 219 positive numbers"):
        TPP(scale=np.ones(5))


def test_waypoint_correction_on_the_pybullet_world_edits_real_trajectories(tmp_path) -> None:
    from learners.coactive.sim import ManipulationWorld

    world = ManipulationWorld(0, n_candidates=4, cache_dir=tmp_path)
    ctx = world.context("environment", "mug", 0, 3)
    assert ctx.correct is not None
    options = ctx.correct(0, 1, 0.5)
    assert options and all(o.shape == (N_O + N_E,) for o in options)
    assert not any(np.allclose(o, ctx.phi[0]) or np.allclose(o, ctx.phi[1]) for o in options)
    # the features are the planner's of an edited trajectory, not an interpolation of phi
    blend = ctx.phi[0] + 0.5 * (ctx.phi[1] - ctx.phi[0])
    assert not any(np.allclose(o, blend) for o in options)
    [user] = population(1, seed=0, task_specific=0.0, judgment="truthful")  # truly better
    gains = []
    for s in range(4):
        c = world.context("environment", "mug", 0, s)
        fb = user.feedback(c, np.arange(c.n), "waypoint-correction")
        if fb.phi is not None:
            gains.append(user.regret_terms(c, 0, fb)[1])
    assert gains and all(g > 0 for g in gains)


def test_a_context_cached_without_trajectories_is_resampled_for_a_correction(tmp_path) -> None:
    from learners.coactive.sim import ManipulationWorld
    from learners.publish import load_npz, npz_bytes

    world = ManipulationWorld(0, n_candidates=3, cache_dir=tmp_path)
    first = world.context("human", "knife", 1, 0)
    [path] = list(tmp_path.glob("*.npz"))
    old = {k: v for k, v in load_npz(path.read_bytes()).items() if k in ("phi", "length")}
    path.write_bytes(npz_bytes(old))  # as caches written before the joints were kept
    again = ManipulationWorld(0, n_candidates=3, cache_dir=tmp_path).context("human", "knife",
                                                                             1, 0)
    assert np.array_equal(again.phi, first.phi)
    assert [o.tolist() for o in again.correct(0, 1, 0.4)] == [
        o.tolist() for o in first.correct(0, 1, 0.4)]
    assert "joints" in load_npz(path.read_bytes())  # kept from now on


def test_an_unexplained_taste_is_fixed_per_trajectory(world: SyntheticWorld) -> None:
    # the realizability probe: s* = w* . phi + a taste for each trajectory itself, the same
    # at every showing (so it is a preference, not noise), absent by default
    def s(user, ctx) -> np.ndarray:  # s* up to a constant, through the regret terms only
        return -np.array([user.regret_terms(ctx, j, Feedback("x", None))[0]
                          for j in range(ctx.n)])

    ctx = world.context("human", "knife", 0, 7)
    [linear] = population(1, seed=0, task_specific=0.0)
    [again] = population(1, seed=0, task_specific=0.0, unexplained=0.0)
    [taste] = population(1, seed=0, task_specific=0.0, unexplained=1.0)
    [same] = population(1, seed=0, task_specific=0.0, unexplained=1.0)
    assert np.array_equal(s(linear, ctx), s(again, ctx))
    extra = s(taste, ctx) - s(linear, ctx)
    assert np.array_equal(s(taste, ctx), s(same, ctx))  # deterministic per trajectory
    assert np.std(extra) > 0.3 * np.std(s(linear, ctx))
    assert not np.array_equal(taste.labels(ctx), linear.labels(ctx))


def test_experiments_give_their_users_the_configured_judgment() -> None:
    from dataclasses import replace

    cfg = ex.Config(seeds=(0,), users=2, candidates=6)
    assert cfg.judgment == "noisy"
    for judgment in ("truthful", "likert"):
        got = [u.judgment for _, _, u in ex._runs(replace(cfg, judgment=judgment), (0,))]
        assert got == [judgment, judgment]
    with pytest.raises(ValueError, match="unknown judgment 'sloppy'"):
        list(ex._runs(replace(cfg, judgment="sloppy"), (0,)))
