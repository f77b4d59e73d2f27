"""Maneuver anticipation on the real Brain4Cars features (issue 12, docs/anticipation.md).

The files are read from ../shared/data/brain4cars beside the repository (CI keeps a copy of
shared/ there); every model is trained in a reduced configuration so the file runs in
seconds. The full-size run is bench/anticipation_table.py.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import rql
from engine.media import open_media
from engine.runtime import Engine
from learners import KBSink, load_npz, publish
from learners.anticipation.baselines import Chance, FlatClassifier, HMMAnticipator
from learners.anticipation.data import (
    DataError,
    augment,
    data_dir,
    load,
    stratified_folds,
    validation_split,
)
from learners.anticipation.evaluate import (
    THRESHOLDS,
    anticipate,
    best_threshold,
    macro_scores,
    scores,
)
from learners.anticipation.experiment import run_cv, summarize
from learners.anticipation.producer import FRNNELProducer, predictor_from

DATA = data_dir()
if not (DATA / "brain4cars_all.npz").is_file():
    pytest.fail(f"Brain4Cars features missing: expected {DATA}/brain4cars_all.npz (a copy of "
                "shared/data/brain4cars beside the repository)", pytrace=False)


@pytest.fixture(scope="module")
def ds13():
    return load("all", 13)


def test_the_released_files_load_with_the_readme_counts(ds13) -> None:
    assert ds13.X.shape == (487, 7, 13) and ds13.X.dtype == np.float32
    assert ds13.classes[0] == "end_action"
    assert ds13.counts() == {"end_action": 130, "lchange": 121, "lturn": 58, "rchange": 123,
                             "rturn": 55}
    assert ds13.inside == tuple(range(9)) and ds13.outside == (9, 10, 11, 12)
    ds16 = load("all", 16)
    assert ds16.X.shape == (462, 7, 16) and ds16.outside == (12, 13, 14, 15)
    assert load("lane").classes == ("end_action", "lchange", "rchange")
    assert load("turns").classes == ("end_action", "lturn", "rturn")


def test_a_missing_directory_or_setting_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(DataError, match=r"not found at .*brain4cars_all\.npz.*README"):
        load("all", 13, directory=tmp_path)
    with pytest.raises(DataError, match=r"no Brain4Cars file for setting 'lane' with 16-dim"):
        load("lane", 16)


def test_folds_are_a_stratified_partition_fixed_by_the_seed(ds13) -> None:
    folds = stratified_folds(ds13.y, 5, seed=3)
    allidx = np.concatenate(folds)
    assert np.array_equal(np.sort(allidx), np.arange(ds13.y.size))
    for c in range(len(ds13.classes)):
        per = [int((ds13.y[f] == c).sum()) for f in folds]
        assert max(per) - min(per) <= 1
    assert all(np.array_equal(a, b) for a, b in zip(folds, stratified_folds(ds13.y, 5, 3),
                                                     strict=True))
    assert not np.array_equal(folds[0], stratified_folds(ds13.y, 5, seed=4)[0])
    fit, val = validation_split(folds[0], ds13.y, 0.2, seed=0)
    assert np.intersect1d(fit, val).size == 0 and set(fit) | set(val) == set(folds[0])


def test_augmentation_keeps_the_first_step_pads_left_and_balances(ds13) -> None:
    X, y = ds13.X[:60], ds13.y[:60]
    Xa, ya = augment(X, y, copies=3, min_len=4, seed=0)
    counts = np.bincount(ya)
    assert counts[counts > 0].min() == counts.max() == np.bincount(y).max() * 4
    firsts = {tuple(np.round(x, 6)) for x in X[:, 0]}
    for seq in Xa:
        real = np.abs(seq).sum(-1) > 0
        n = int(real.sum())
        assert n >= 4 and real[-n:].all()  # zeros only on the left
        assert tuple(np.round(seq[7 - n], 6)) in firsts  # the first real step is a step 0
    # every event is there once as it is
    rows = {x.tobytes() for x in Xa}
    assert all(x.tobytes() in rows for x in X)


def test_the_authors_augmentation_is_step_0_then_a_contiguous_run(ds13) -> None:
    """createData of the authors' code: ll = [0] + range(s0, s1), a contiguous window from a
    random start (NeuralModels' sampleSubSequences), so early contexts end the sequence."""
    X = np.arange(7, dtype=np.float32)[None, :, None].repeat(40, 0) + 1.0  # step k holds k + 1
    y = np.repeat([0, 1], 20)
    Xa, _ = augment(X, y, copies=5, min_len=4, seed=1, scheme="window")
    ends = set()
    for seq in Xa[:, :, 0]:
        steps = seq[seq > 0].astype(int) - 1
        assert steps.size >= 4 and steps[0] == 0
        run = steps[1:] if steps.size > 1 and steps[1] != 1 else steps
        assert (np.diff(run) == 1).all(), steps  # contiguous after the kept first step
        ends.add(int(steps[-1]))
    assert min(ends) <= 4  # runs that stop before the last step (early contexts) occur
    # the first version's subsets skip steps; "window" never does
    Xs, _ = augment(X, y, copies=5, min_len=4, seed=1, scheme="subset")
    gaps = [np.diff(s[s > 0]).max() for s in Xs[:, :, 0]]
    assert max(gaps) > 1
    with pytest.raises(DataError, match="unknown augmentation scheme 'shuffle'"):
        augment(X, y, scheme="shuffle")


def test_algorithm_3_and_the_section_4_9_3_metrics_by_hand() -> None:
    # 3 events, 2 steps, classes (straight, left, right)
    probs = np.array([
        [[0.2, 0.7, 0.1], [0.1, 0.8, 0.1]],    # left, fires at step 1 (p > 0.6)
        [[0.9, 0.05, 0.05], [0.3, 0.2, 0.5]],  # right at step 2 is below 0.6: straight
        [[0.3, 0.1, 0.6], [0.0, 0.0, 1.0]],    # fires right at step 2 (0.6 is not > 0.6)
    ])
    pred, first = anticipate(probs, 0.6)
    assert pred.tolist() == [1, 0, 2] and first.tolist() == [0, -1, 1]
    y = np.array([1, 2, 0])  # tp, missed, false positive
    s = scores(y, pred, first)
    assert (s["tp"], s["fp"], s["fpp"], s["mp"]) == (1, 0, 1, 1)
    assert s["fpp_rate"] == 1.0  # Table 4.2: the one straight event got a prediction
    assert scores(np.array([0, 0, 1]), pred, first)["fpp_rate"] == pytest.approx(0.5)
    assert s["precision"] == pytest.approx(0.5) and s["recall"] == pytest.approx(0.5)
    assert s["time_to_maneuver_s"] == pytest.approx(6.0 - 0.8)
    # the released scripts' macro metric: left is 1/1 called right and 1/1 found, right is
    # never called (precision 0) and 0/1 found: (1 + 0) / 2 for both
    assert s["macro_precision"] == pytest.approx(0.5) and s["macro_recall"] == pytest.approx(0.5)
    m = macro_scores(np.array([1, 1, 1, 2, 0, 0]), np.array([1, 1, 0, 2, 2, 1]),
                     np.array([0, 1, -1, 2, 0, 0]))
    # left: called 3 times, 2 right (2/3), found 2 of 3; right: called twice, 1 right, 1 of 1
    assert m["macro_precision"] == pytest.approx((2 / 3 + 1 / 2) / 2)
    assert m["macro_recall"] == pytest.approx((2 / 3 + 1) / 2)
    assert m["macro_time_s"] == pytest.approx(((5.2 + 4.4) / 2 + 3.6) / 2)
    # at 0.3 event 2 fires right at step 2 (a tp): Pr 2/3, Re 1, F1 0.8; 0.75 gives 0.5
    p_th, f1 = best_threshold(probs, y, grid=(0.3, 0.6, 0.75, 0.95))
    assert p_th == 0.3 and f1 == pytest.approx(0.8)


def test_the_threshold_grid_reaches_past_0_95() -> None:
    """A model whose early steps are confidently wrong (0.96) and whose last step is right
    with 0.995 needs p_th above 0.96; the first grid stopped at 0.95 and could not pick it."""
    probs = np.array([[[0.02, 0.96, 0.02], [0.003, 0.002, 0.995]]] * 4
                     + [[[0.02, 0.02, 0.96], [0.003, 0.995, 0.002]]] * 4)
    y = np.array([2] * 4 + [1] * 4)
    p_th, f1 = best_threshold(probs, y)
    assert 0.96 <= p_th < 0.995 and f1 == pytest.approx(1.0)
    assert max(THRESHOLDS) >= 0.99 and list(THRESHOLDS) == sorted(THRESHOLDS)


def test_every_baseline_answers_step_probabilities(ds13) -> None:
    idx = np.concatenate([np.flatnonzero(ds13.y == c)[:12] for c in range(5)])
    X, y = ds13.X[idx], ds13.y[idx]
    Xa, ya = augment(X, y, copies=1, seed=0)
    for model in (Chance(5), FlatClassifier("svm", 5), FlatClassifier("random_forest", 5),
                  HMMAnticipator(ds13.outside, 5, states=2),
                  HMMAnticipator((*ds13.inside, *ds13.outside), 5, states=2)):
        p = model.fit(Xa, ya).predict_steps(X)
        assert p.shape == (X.shape[0], 7, 5)
        assert np.allclose(p.sum(-1), 1.0, atol=1e-5) and (p >= 0).all()


def test_rnn_sizes_and_the_exponential_loss() -> None:
    from learners.anticipation.models import build_rnn, n_parameters

    frnn = build_rnn("frnn_el", 13, 5, range(9), range(9, 13), 64, 64)
    two = build_rnn("frnn_el", 13, 5, range(9), range(9, 13), 64, 64, road_hidden=64)
    simple = build_rnn("simple_rnn", 13, 5, range(9), range(9, 13), 64, 64)
    # section 4.9.2's sizes, the road features straight into the fusion layer as in the
    # authors' released network ("nearly 25,000"); torch's LSTM has two bias vectors per gate
    assert n_parameters(frnn) == 4 * 64 * (9 + 64 + 2) + (4 + 64) * 64 + 64 + 64 * 5 + 5 \
        == 23941
    assert n_parameters(two) == 4 * 64 * (9 + 64 + 2) + 4 * 64 * (4 + 64 + 2) + 128 * 64 \
        + 64 + 64 * 5 + 5
    assert n_parameters(simple) == 4 * 64 * (13 + 64 + 2) + 64 * 5 + 5
    with pytest.raises(ValueError, match="road_hidden must be >= 0"):
        build_rnn("frnn_el", 13, 5, range(9), range(9, 13), road_hidden=-1)
    with pytest.raises(ValueError, match="unknown RNN kind"):
        build_rnn("lstm", 13, 5, (), ())


def test_streaming_one_step_at_a_time_equals_the_batch_prediction(ds13) -> None:
    from learners.anticipation.models import RNNAnticipator, StreamState

    idx = np.arange(0, 487, 5)
    net = RNNAnticipator("frnn_el", 13, 5, ds13.inside, ds13.outside, hidden=8, fusion=8,
                         epochs=2, eval_every=1).fit(*augment(ds13.X[idx], ds13.y[idx],
                                                               copies=1))
    batch = net.predict_steps(ds13.X[:10])
    for i in range(10):
        stream = StreamState()
        steps = np.stack([net.step(ds13.X[i, t], stream) for t in range(7)])
        assert stream.steps == 7
        np.testing.assert_allclose(steps, batch[i], rtol=0, atol=1e-6)


def test_cv_is_reproducible_and_the_authors_protocol_is_optimistic(ds13) -> None:
    cfg = {"folds": 2, "copies": 1}
    a = run_cv(ds13, "random_forest", cfg, seed=0)
    b = run_cv(ds13, "random_forest", cfg, seed=0)
    assert [r["p_th"] for r in a.nested] == [r["p_th"] for r in b.nested]
    s_n, s_a = summarize(a.nested), summarize(a.authors)
    assert s_a["f1"][0] >= s_n["f1"][0] - 1e-12  # choosing on the test fold is optimistic
    assert 0.0 <= s_n["precision"][0] <= 1.0


def test_frnn_el_fetched_back_through_rql_predicts_bit_for_bit(engine: Engine) -> None:
    producer = FRNNELProducer()
    model = producer.train(producer.config(quick=True, seed=0))
    model = model.with_metrics(producer.evaluate(model))
    media = open_media(engine.settings)
    done = publish(producer.publish(model), KBSink(engine, media))
    assert done.status == "applied" and done.handles[0].startswith("frnn_el.driver@")
    [node] = rql.execute(engine.store, "take 1 (reverse (sort_by 'trained_at' (fetch "
                         "({handle: 'driver'}) -> ['HasParameters'] -> (v:Parameters))))"
                         )["result"]
    assert node["handle"] == done.handles[0]
    props = node["props"]
    assert props["protocol"].startswith("held-out") and 0.0 < props["p_th"] < 1.0
    with media.open(props["media_key"]) as f:
        fetched = predictor_from(props, load_npz(f.read()))
    X = load("all", 13).X
    mine = model.state["net"].predict_steps(X)
    theirs = fetched.predict_steps(X)
    assert mine.tobytes() == theirs.tobytes()
    assert (anticipate(mine, props["p_th"])[0] == anticipate(theirs, props["p_th"])[0]).all()


def test_the_producer_trains_on_the_authors_augmentation_and_checks_the_key() -> None:
    from learners.producer import ProducerError

    producer = FRNNELProducer()
    assert producer.config()["augment"] == producer.config(quick=True)["augment"] == "window"
    bad = {**producer.config(quick=True), "augment": "shuffle"}
    with pytest.raises(ProducerError, match=r"config.augment must be one of window, subset"):
        producer.train(bad)


def test_a_model_published_before_road_hidden_rebuilds_with_its_road_lstm() -> None:
    from learners.anticipation.models import RNNAnticipator

    old = RNNAnticipator("frnn_el", 13, 5, tuple(range(9)), (9, 10, 11, 12), hidden=8,
                         fusion=8, road_hidden=64)
    props = {"classes": ["end_action", "lchange", "lturn", "rchange", "rturn"], "dims": 13,
             "hidden": 8, "fusion": 8, "inside_columns": list(range(9)),
             "outside_columns": [9, 10, 11, 12]}  # no road_hidden: the first published form
    X = load("all", 13).X[:20]
    back = predictor_from(props, old.arrays())
    assert back.predict_steps(X).tobytes() == old.predict_steps(X).tobytes()
