"""The learner platform pinned field by field: the producer protocol's refusals, the registry,
the npz and feed layout a publication has, the KB sink, and the coactive update rules (TPP,
MMP-online, the baselines) on contexts small enough to work out by hand.

Why: the mutation run of issue 17 (docs/mutation.md) showed which of these the other tests
only check for direction or shape; every number here is computed in the comments, not by the
code under test.
"""

from __future__ import annotations

import hashlib
import io
import math
import zipfile
from pathlib import Path

import numpy as np
import pytest

from engine.media import open_media
from engine.runtime import Engine
from ingest.publish import (
    NPZ_MIME,
    KBSink,
    Publication,
    PublishError,
    load_npz,
    media_filename,
    npz_bytes,
    publish,
)
from learners.coactive.algorithms import (
    TPP,
    Geometric,
    LinearModel,
    Manual,
    MMPOnline,
    OracleSVM,
    inverse_scale,
    ranking,
)
from learners.coactive.producer import TPPProducer
from learners.coactive.users import Feedback
from learners.coactive.world import CONCEPTS, LIFT, N_E, N_O, UPRIGHT, Context, ObjectSpec
from learners.producer import Model, ParameterSet, ProducerError, check_model, check_producer
from learners.publish import build_publication, now, parameters_handle, source_of
from learners.registry import Registry, UnknownProducer, default_registry

D = N_O + N_E
T0 = 1_797_300_000.5  # 2026-12-15T02:00:00.5Z


def _model(*sets: ParameterSet, metrics: dict | None = None, producer: str = "tpp") -> Model:
    return Model(producer, sets or (ParameterSet("fragile", "HasTrajectory", {"w": np.eye(2)}),),
                 {"algorithm": "tpp"}, {"world": "test"}, T0, metrics or {})


# -- the producer protocol --------------------------------------------------------------------


class _Fake:
    """A complete producer by duck typing (the protocol is structural)."""

    name, version, trust_prior, description = "fake", "2", 0.5, "a test producer"

    def config(self, *, quick: bool = False, seed: int = 0) -> dict:
        return {}

    def train(self, config, progress=None) -> Model:
        return _model(producer=self.name)

    def evaluate(self, model: Model) -> dict[str, float]:
        return {}

    def publish(self, model: Model) -> Publication:
        return build_publication(self, model)


def _fake(**attrs: object) -> _Fake:
    p = _Fake()
    for k, v in attrs.items():
        setattr(p, k, v)
    return p


def test_check_producer_lists_every_missing_member_in_protocol_order() -> None:
    class Bare:
        pass

    with pytest.raises(ProducerError) as err:
        check_producer(Bare())
    assert str(err.value).endswith("is not a producer: missing name, version, trust_prior, "
                                   "description, config, train, evaluate, publish "
                                   "(see learners/producer.py)")
    assert check_producer(_fake()).name == "fake"


@pytest.mark.parametrize("name", ["a", "tpp", "frnn_el", "s2"])
def test_producer_names_that_become_handles(name: str) -> None:
    assert check_producer(_fake(name=name)).name == name


@pytest.mark.parametrize("name", ["", "Tpp", "1tpp", "_tpp", "tp-p", "tpp\n", "tpp "],
                         ids=["empty", "capital", "digit", "underscore", "dash", "newline",
                              "space"])
def test_producer_names_that_are_refused(name: str) -> None:
    with pytest.raises(ProducerError, match=r"producer name .* must be lowercase letters, "
                                            r"digits and '_', starting with a letter"):
        check_producer(_fake(name=name))


@pytest.mark.parametrize("prior", [0, 0.0, 1, 1.0, 0.25])
def test_trust_priors_in_the_closed_unit_interval(prior: float) -> None:
    assert check_producer(_fake(trust_prior=prior)).trust_prior == prior


@pytest.mark.parametrize("prior", [-0.01, 1.01, "0.5", None, float("nan")])
def test_trust_priors_outside_it_are_refused(prior: object) -> None:
    with pytest.raises(ProducerError) as err:
        check_producer(_fake(trust_prior=prior))
    assert str(err.value) == (f"producer 'fake': trust_prior must be in [0, 1], got {prior!r}")


@pytest.mark.parametrize("version", ["", "  ", "\t"], ids=["empty", "spaces", "tab"])
def test_an_empty_version_is_refused(version: str) -> None:
    with pytest.raises(ProducerError) as err:
        check_producer(_fake(version=version))
    assert str(err.value) == "producer 'fake': version is empty"
    assert check_producer(_fake(version=3)).version == 3  # any printable version


def _set(concept: str = "fragile", edge: str = "HasTrajectory", **arrays: object
         ) -> ParameterSet:
    return ParameterSet(concept, edge, arrays or {"w": np.eye(2)})


@pytest.mark.parametrize("sets, message", [
    ((), "model of 'tpp' has no parameter sets to publish"),
    ((_set(), _set(" ")), "tpp: parameters[1] (' '): concept handle is empty"),
    ((_set(),  _set("hot"), _set("fragile")),
     "tpp: parameters[2] ('fragile'): concept published twice in one model; one parameter "
     "set per concept"),
    ((_set(edge="HasTrajectorie"),), "tpp: parameters[0] ('fragile'): unknown edge type "
                                     "'HasTrajectorie'"),
    ((ParameterSet("fragile", "HasTrajectory", {}),), "tpp: parameters[0] ('fragile'): no arrays"),
    ((_set(**{"1w": np.ones(1)}),), "array name '1w' is not an identifier"),
    ((_set(**{"w\n": np.ones(1)}),), "array name 'w\\n' is not an identifier"),
    ((_set(w=[1.0, 2.0]),), "array 'w' must be a numeric numpy array, got list"),
    ((_set(w=np.array([{}], dtype=object)),), "array 'w' must be a numeric numpy array, got "
                                              "ndarray"),
    ((_set(w=np.array([1.0, np.inf])),), "array 'w' has NaN or infinite values"),
    ((_set(w=np.array([np.nan], dtype=np.float32)),), "array 'w' has NaN or infinite values"),
], ids=["no_sets", "empty_concept", "concept_twice", "edge_type", "no_arrays", "array_digit",
        "array_newline", "array_list", "array_object", "array_inf", "array_nan32"])
def test_check_model_names_the_parameter_set_and_the_problem(sets: tuple, message: str) -> None:
    model = Model("tpp", sets, {}, {}, T0)
    with pytest.raises(ProducerError) as err:
        check_model(model)
    assert message in str(err.value)


def test_check_model_accepts_integer_arrays_names_with_underscores_and_finite_metrics() -> None:
    check_model(_model(_set(**{"_w": np.arange(3), "W_2": np.ones(2, dtype=np.int8)}),
                       metrics={"ndcg@1": 1, "ndcg@3": 0.5}))


@pytest.mark.parametrize("value", [float("nan"), float("inf"), "0.5", None])
def test_check_model_refuses_a_metric_that_is_not_a_finite_number(value: object) -> None:
    with pytest.raises(ProducerError) as err:
        check_model(_model(metrics={"ndcg@3": value}))
    assert str(err.value) == f"tpp: metric 'ndcg@3' is not a finite number: {value!r}"


def test_with_metrics_keeps_everything_else_and_copies_the_metrics() -> None:
    model = Model("tpp", (_set(),), {"c": 1}, {"d": 2}, T0, {"old": 0.1}, state=("private",))
    metrics = {"ndcg@3": 0.75}
    out = model.with_metrics(metrics)
    metrics["ndcg@3"] = 0.0
    assert (out.producer, out.parameters, out.config, out.data, out.trained_at, out.state) == (
        "tpp", model.parameters, {"c": 1}, {"d": 2}, T0, ("private",))
    assert out.metrics == {"ndcg@3": 0.75}
    assert model.metrics == {"old": 0.1}


# -- the registry -----------------------------------------------------------------------------


def test_the_built_in_registry_builds_each_producer_under_its_own_name() -> None:
    reg = default_registry()
    assert reg.names() == ["frnn_el", "planit", "srnn", "tpp"]
    built = list(reg)
    assert [p.name for p in built] == reg.names()
    assert [type(p).__name__ for p in built] == ["FRNNELProducer", "PlanItProducer",
                                                  "SRNNProducer", "TPPProducer"]
    assert reg.get("tpp") is not reg.get("tpp")  # a new instance per use


def test_unknown_producer_messages_with_and_without_a_close_name() -> None:
    reg = Registry()
    reg.register("zeta", _Fake)  # registered out of order: names() sorts
    reg.register("fake", _Fake)
    assert reg.names() == ["fake", "zeta"]
    with pytest.raises(UnknownProducer) as err:
        reg.get("fakee")
    assert str(err.value) == ("no producer named 'fakee'; did you mean 'fake'? (registered: "
                              "fake, zeta; list them with: robobrain learners)")
    assert isinstance(err.value, LookupError) and isinstance(err.value, ProducerError)
    with pytest.raises(UnknownProducer) as err:
        reg.get("qqqq")
    assert str(err.value) == ("no producer named 'qqqq' (registered: fake, zeta; list them "
                              "with: robobrain learners)")
    with pytest.raises(UnknownProducer, match=r"\(registered: none; "):
        Registry().get("tpp")


def test_registry_checks_what_a_factory_builds() -> None:
    reg = Registry()
    reg.register("other", _Fake)  # builds a producer named 'fake'
    with pytest.raises(ProducerError) as err:
        reg.get("other")
    assert str(err.value) == "producer registered as 'other' calls itself 'fake'"
    reg.register("bad", lambda: _fake(trust_prior=2.0))
    with pytest.raises(ProducerError, match="trust_prior must be in"):
        reg.get("bad")
    reg.register("fake", _Fake)
    with pytest.raises(ProducerError) as err:
        reg.register("fake", _Fake)
    assert str(err.value) == "producer 'fake' is already registered"
    assert isinstance(reg.get("fake"), _Fake)


# -- npz bytes and the publication ------------------------------------------------------------


def test_npz_members_are_sorted_stored_uncompressed_with_a_fixed_time_and_c_order() -> None:
    x = np.arange(6, dtype=np.float64).reshape(2, 3)
    blob = npz_bytes({"b": np.asfortranarray(x), "a": np.ones(2, dtype=np.int32)})
    with zipfile.ZipFile(io.BytesIO(blob)) as zf:
        infos = zf.infolist()
        assert [i.filename for i in infos] == ["a.npy", "b.npy"]
        assert all(i.date_time == (1980, 1, 1, 0, 0, 0) for i in infos)
        assert all(i.compress_type == zipfile.ZIP_STORED for i in infos)
        member = io.BytesIO()
        np.lib.format.write_array(member, x)  # C order, whatever order the caller had
        assert zf.read("b.npy") == member.getvalue()
    assert npz_bytes({"b": x, "a": np.ones(2, dtype=np.int32)}) == blob
    back = load_npz(blob)
    assert list(back) == ["a", "b"] and back["a"].dtype == np.int32
    assert np.array_equal(back["b"], x)


def test_npz_refuses_object_arrays_both_ways() -> None:
    with pytest.raises(ValueError, match="allow_pickle"):
        npz_bytes({"w": np.array([{}], dtype=object)})
    buf = io.BytesIO()
    np.savez(buf, w=np.array([{}], dtype=object))
    with pytest.raises(ValueError, match="allow_pickle"):
        load_npz(buf.getvalue())


def test_source_and_handle_names() -> None:
    assert source_of("tpp") == "learner:tpp"
    key = "0123456789abcdef" * 4
    assert parameters_handle("tpp", "fragile", key) == "tpp.fragile@0123456789ab"


def test_now_is_seconds_with_millisecond_precision() -> None:
    import time

    before = time.time()
    t = now()
    assert before - 0.001 <= t <= time.time() + 0.001
    assert round(t, 3) == t


def test_a_publication_is_the_documented_feed_field_by_field() -> None:
    arrays_f = {"w_E": np.arange(3.0), "w_O": np.ones((1, 2), dtype=np.float32)}
    arrays_h = {"w": np.eye(2)}
    model = Model("tpp", (ParameterSet("fragile", "HasTrajectory", arrays_f,
                                       concept_type="Attribute", concept_name="Fragile",
                                       props={"note": "hand", "concept": "overridden"}),
                          ParameterSet("hot", "HasParameters", arrays_h)),
                  {"algorithm": "tpp", "epochs": 2}, {"world": "test"}, T0, {"ndcg@3": 0.5})
    pub = build_publication(_fake(name="tpp", version=7, trust_prior=1), model)
    key_f = hashlib.sha256(npz_bytes(arrays_f)).hexdigest()
    key_h = hashlib.sha256(npz_bytes(arrays_h)).hexdigest()
    h_f, h_h = f"tpp.fragile@{key_f[:12]}", f"tpp.hot@{key_h[:12]}"
    assert pub.source == "learner:tpp" and pub.handles == (h_f, h_h)
    assert pub.trust_prior == 1.0 and isinstance(pub.trust_prior, float)
    assert pub.media == {key_f: npz_bytes(arrays_f), key_h: npz_bytes(arrays_h)}
    assert pub.mime == {}
    run = "2026-12-15T02:00:00Z"
    props_f = {"learner": "tpp", "version": "7", "run": run, "trained_at": T0,
               "concept": "overridden", "hyper": {"algorithm": "tpp", "epochs": 2},
               "data": {"world": "test"}, "metrics": {"ndcg@3": 0.5},
               "arrays": {"w_E": {"shape": [3], "dtype": "float64"},
                          "w_O": {"shape": [1, 2], "dtype": "float32"}},
               "media_key": key_f, "note": "hand"}  # the set's own props come last
    props_h = {**{k: v for k, v in props_f.items() if k != "note"}, "concept": "hot",
               "arrays": {"w": {"shape": [2, 2], "dtype": "float64"}}, "media_key": key_h}
    assert pub.feed == {
        "source": "learner:tpp", "source_version": "7",
        "source_url": "robobrain://learners/tpp", "feed_type": "Learned Parameters",
        "created_at": run,
        "nodes": [
            {"ref": "fragile", "handle": "fragile", "name": "Fragile", "type": "Attribute"},
            {"ref": "hot", "handle": "hot", "name": "hot", "type": "Concept"},
            {"ref": h_f, "handle": h_f, "type": "Parameters", "name": "tpp fragile",
             "props": props_f, "media": [{"key": key_f, "mime": NPZ_MIME, "show": False}]},
            {"ref": h_h, "handle": h_h, "type": "Parameters", "name": "tpp hot",
             "props": props_h, "media": [{"key": key_h, "mime": NPZ_MIME, "show": False}]},
        ],
        "edges": [{"src": "fragile", "type": "HasTrajectory", "dst": h_f},
                  {"src": "hot", "type": "HasParameters", "dst": h_h}],
        "props": {"learner": "tpp", "run": run},
    }


def test_a_publication_the_feed_schema_refuses_is_a_producer_error() -> None:
    model = _model(ParameterSet("fragile", "HasTrajectory", {"w": np.eye(2)},
                                concept_type="not a type"))
    with pytest.raises(ProducerError) as err:
        build_publication(TPPProducer(), model)
    assert str(err.value).startswith("tpp: the published feed is invalid: ")
    assert "nodes.0.type" in str(err.value)
    with pytest.raises(ProducerError, match="trust_prior"):
        build_publication(_fake(trust_prior=3), _model())
    with pytest.raises(ProducerError, match="no parameter sets"):
        build_publication(TPPProducer(), Model("tpp", (), {}, {}, T0))


# -- the KB sink ----------------------------------------------------------------------------------


def test_kb_sink_puts_media_by_content_key_and_refuses_another_key(engine: Engine) -> None:
    media = open_media(engine.settings)
    sink = KBSink(engine, media)
    png = b"\x89PNG\r\n\x1a\n" + b"\0" * 8
    key = hashlib.sha256(png).hexdigest()
    sink.put_media(key, png, "image/png")
    assert media.stat(key).mime == "image/png"
    with pytest.raises(PublishError) as err:
        sink.put_media("0" * 64, b"other bytes")
    other = hashlib.sha256(b"other bytes").hexdigest()
    assert str(err.value) == f"media store returned key {other} for content {'0' * 64}"
    assert media.stat(other).mime == NPZ_MIME  # the default type of a blob


def test_media_file_names_follow_the_type() -> None:
    assert media_filename("image/png") == "image.png"
    assert media_filename("image/gif") == "image.gif"
    assert media_filename(NPZ_MIME) == "parameters.npz"
    assert media_filename("image/jpeg") == "parameters.npz"


def test_kb_sink_gives_a_new_source_its_prior_once(engine: Engine) -> None:
    sink = KBSink(engine, open_media(engine.settings))
    sink.ensure_trust("learner:fake", 0.25)
    engine.drain()
    assert engine.kb.trust() == {"learner:fake": 0.25}
    [doc] = engine.kb.list_documents(kind="trust")
    assert doc.source == "learner:fake"
    assert doc.body == {"source": "learner:fake", "trust": 0.25, "user": "learner:fake",
                        "nonce": "producer-prior"}
    assert doc.meta == {"via": "learners"}
    sink.ensure_trust("learner:fake", 0.9)  # already set: left alone
    engine.drain()
    assert engine.kb.trust() == {"learner:fake": 0.25}
    assert engine.kb.counts() == {"applied": 1}


def test_publish_sends_media_then_trust_then_the_feed(engine: Engine) -> None:
    media = open_media(engine.settings)
    pub = build_publication(TPPProducer(), _model())
    [key] = pub.media
    queued = publish(pub, KBSink(engine, media, apply=False))
    assert media.exists(key) and queued.handles == pub.handles
    [feed_doc] = engine.kb.list_documents(kind="feed")
    assert queued.feed_id == feed_doc.id
    assert feed_doc.meta["format"] == "native"  # a producer's feed is a native feed
    assert queued.created and queued.status == "queued"
    assert engine.kb.trust() == {}  # the trust document waits in the queue with the feed
    applied = publish(pub, KBSink(engine, media))
    assert applied.feed_id == queued.feed_id and not applied.created
    assert applied.status == "applied" and applied.handles == pub.handles
    assert engine.kb.trust() == {"learner:tpp": 0.7}
    [node] = [n for n in engine.store.iter_nodes() if n.type == "Parameters"]
    assert node.handle == pub.handles[0] and node.belief == pytest.approx(0.7)


def test_kb_sink_says_when_the_builder_rejects_a_feed_the_schema_accepted(
        engine: Engine) -> None:
    """An edge type this process registered only (an extension, ``register_edge_type``)
    passes the feed schema; the builder checks the KB's registry and rejects the feed."""
    from engine.model import EDGE_TYPES, register_edge_type

    register_edge_type("ProbeOnlyHere", "known to this process, not to the KB")
    try:
        sink = KBSink(engine, open_media(engine.settings))
        with pytest.raises(PublishError) as err:
            sink.submit({"source": "learner:fake", "nodes": [{"handle": "x"}, {"handle": "y"}],
                         "edges": [{"src": "x", "type": "ProbeOnlyHere", "dst": "y"}]})
    finally:
        EDGE_TYPES.pop("ProbeOnlyHere", None)
    [doc] = engine.kb.list_documents(kind="feed")
    assert doc.status == "rejected" and doc.reason.startswith(
        "unknown edge type 'ProbeOnlyHere'")
    assert str(err.value) == f"the KB rejected feed {doc.id}: {doc.reason}"
    assert engine.store.count_nodes() == 0


def test_publish_gives_each_blob_its_own_type(engine: Engine, tmp_path: Path) -> None:
    media = open_media(engine.settings)
    gif = b"GIF89a" + b"\0" * 8
    key = hashlib.sha256(gif).hexdigest()
    pub = build_publication(TPPProducer(), _model())
    pub = Publication(pub.source, pub.trust_prior, pub.feed, {**pub.media, key: gif},
                      pub.handles, {key: "image/gif"})
    publish(pub, KBSink(engine, media))
    assert media.stat(key).mime == "image/gif"
    [npz] = [k for k in pub.media if k != key]
    assert media.stat(npz).mime == NPZ_MIME


# -- the coactive update rules --------------------------------------------------------------------

A, B = N_O + 0, N_O + 1  # two features of phi_E: candidate 0 has e_A, candidate 1 has e_B


def _ctx(phi_e: list[list[float]], attrs: tuple[str, ...] = (), length=None) -> Context:
    e = np.zeros((len(phi_e), N_E))
    for i, row in enumerate(phi_e):
        e[i, :len(row)] = row
    n = len(phi_e)
    return Context("k", "manipulation", ObjectSpec("thing", attrs), "env",
                   np.zeros((n, 6, 6, 4)), e,
                   np.arange(n, 0, -1, dtype=float) if length is None else np.asarray(length))


def test_ranking_breaks_ties_by_index() -> None:
    assert ranking(Geometric(), _ctx([[0]] * 3, length=[1.0, 1.0, 1.0])).tolist() == [0, 1, 2]
    assert ranking(Geometric(), _ctx([[0]] * 3, length=[2.0, 1.0, 1.0])).tolist() == [1, 2, 0]
    assert Geometric().scores(_ctx([[0]] * 2, length=[2.0, 3.5])).tolist() == [-2.0, -3.5]


def test_inverse_scale() -> None:
    assert np.array_equal(inverse_scale(None), np.ones(D))
    s = np.full(D, 4.0)
    s[3], s[7] = np.inf, 0.5
    inv = inverse_scale(s)
    assert inv[0] == 0.25 and inv[3] == 0.0 and inv[7] == 2.0
    for bad in (np.ones(D - 1), np.where(np.arange(D) == 5, np.nan, 1.0),
                np.where(np.arange(D) == 5, 0.0, 1.0), np.where(np.arange(D) == 5, -1.0, 1.0)):
        with pytest.raises(ValueError) as err:
            inverse_scale(bad)
        assert str(err.value) == (f"scale must be {D} positive numbers (inf allowed), got "
                                  f"shape {bad.shape}")


def test_linear_model_weights_features_and_rows_by_hand() -> None:
    with pytest.raises(ValueError) as err:
        LinearModel(np.zeros((7, 3)))
    assert str(err.value) == "weights must have shape (7, 219), got (7, 3)"
    W = np.zeros((7, D))
    W[0, A], W[2, A], W[2, 5] = 1.0, 10.0, 3.0  # any_object and fragile rows
    scale = np.ones(D)
    scale[A] = 2.0
    m = LinearModel(W, scale=scale)
    W[0, A] = 99.0  # the model keeps its own copy
    ctx = _ctx([[4.0], [0.0, 1.0]], attrs=("fragile",))
    assert m.features(ctx)[0, A] == 2.0  # 4 / 2
    # candidate 0: (1 + 10) * 2 = 22; candidate 1 sees neither row's weights
    assert m.scores(ctx).tolist() == [22.0, 0.0]
    ex = m.expanded(ctx).reshape(2, 7, D)
    assert ex[0, 0, A] == ex[0, 2, A] == 2.0 and ex[0, 1, A] == 0.0 and ex.sum() == 2 * 2 + 2
    raw = m.raw_weights()
    assert raw[0, A] == 0.5 and raw[2, A] == 5.0 and raw[2, 5] == 3.0
    assert np.allclose(ctx.phi @ (ctx.mask @ raw), m.scores(ctx))
    rows = m.rows()
    assert list(rows) == list(CONCEPTS)
    w_o, w_e = rows["fragile"]
    assert w_o.shape == (6, 6, 4) and w_e.shape == (N_E,)
    assert w_o[0, 1, 1] == 3.0 and w_e[0] == 5.0  # index 5 = (0, 1, 1); A = phi_E[0]
    w_o[0, 1, 1] = -1.0
    assert m.W[2, 5] == 3.0  # rows are copies


def test_tpp_update_in_standardized_units() -> None:
    scale = np.ones(D)
    scale[B] = 4.0
    tpp = TPP(scale=scale)
    ctx = _ctx([[1.0, 0.0], [0.0, 2.0]], attrs=("hot",))  # mask: any_object and hot
    tpp.update(ctx, 0, Feedback("click-one-to-replace-top", 1))
    # w += phi(ybar) - phi(y) on rows 0 and 4 (hot): e_B * 2 / 4 - e_A
    assert tpp.W[0, A] == tpp.W[4, A] == -1.0 and tpp.W[0, B] == tpp.W[4, B] == 0.5
    assert np.abs(tpp.W).sum() == 3.0
    fixed = np.zeros(D)
    fixed[B] = 8.0
    tpp.update(ctx, 1, Feedback("waypoint-correction", None, fixed))  # a corrected trajectory
    # + (8 / 4 - 2 / 4) e_B
    assert tpp.W[0, B] == tpp.W[4, B] == 2.0
    tpp.update(ctx, 1, Feedback("click-one-to-replace-top", None))  # top kept
    assert tpp.W[0, B] == 2.0 and np.abs(tpp.W).sum() == 6.0


def test_mmp_online_subgradient_steps_by_hand() -> None:
    # one example: candidates e_A (shown) and e_B (the demonstration); loss = (sqrt 2, 0).
    # w_0 = 0; per epoch t: grad = w (+ C (e_A - e_B) when sqrt2 + w_A > w_B, the argmax is
    # candidate 0); w -= grad / (t + 1):
    #   t = 1: grad = (1, -1)           -> w = (-1/2, 1/2)
    #   t = 2: grad = (1/2, -1/2)       -> w = (-2/3, 2/3)
    #   t = 3: grad = (1/3, -1/3)       -> w = (-3/4, 3/4)
    #   t = 4: sqrt2 - 3/4 < 3/4: candidate 1 (the demo itself) is the argmax, no hinge:
    #          grad = (-3/4, 3/4)      -> w = (-3/5, 3/5)
    ctx = _ctx([[1.0], [0.0, 1.0]])
    for epochs, want in ((1, 0.5), (3, 0.75), (4, 0.6)):
        mmp = MMPOnline(C=1.0, epochs=epochs)
        mmp.update(ctx, 0, Feedback("click-one-to-replace-top", 1))
        assert mmp.W[0, A] == pytest.approx(-want) and mmp.W[0, B] == pytest.approx(want)
        assert np.abs(mmp.W).sum() == pytest.approx(2 * want)  # only the any_object row
    # C = 2, one epoch: w = -(2 (e_A - e_B)) / 2
    mmp = MMPOnline(C=2.0, epochs=1)
    mmp.update(ctx, 0, Feedback("click-one-to-replace-top", 1))
    assert mmp.W[0, A] == pytest.approx(-1.0) and mmp.W[0, B] == pytest.approx(1.0)
    assert (MMPOnline().C, MMPOnline().epochs) == (1.0, 60)


def test_mmp_online_adds_no_example_when_the_user_gives_no_feedback() -> None:
    # section 2.4 Step 2: letting the robot execute the top is no feedback, and section
    # 2.6.1 makes "each feedback" a demonstration: T and the weights stay as they were
    ctx = _ctx([[1.0], [0.0, 1.0]])
    mmp = MMPOnline(epochs=1)
    assert mmp.accept_top is False
    mmp.update(ctx, 0, Feedback("click-one-to-replace-top", None))
    assert mmp.examples == [] and not mmp.W.any()
    mmp.update(ctx, 0, Feedback("click-one-to-replace-top", 1))
    before = mmp.W.copy()
    mmp.update(ctx, 1, Feedback("click-one-to-replace-top", None))
    assert len(mmp.examples) == 1 and np.array_equal(mmp.W, before)  # no retrain either


def test_mmp_online_keeps_every_example_and_takes_an_accepted_top_as_one() -> None:
    # accept_top (the other reading, the default until 2026-12-15): the user keeps the top
    # (candidate 0): it is the demonstration, its loss is 0 and the hinge
    # sqrt2 + w.e_B - w.e_A is active while w_B - w_A > -sqrt2
    ctx = _ctx([[1.0], [0.0, 1.0]])
    mmp = MMPOnline(epochs=1, accept_top=True)
    mmp.update(ctx, 0, Feedback("click-one-to-replace-top", None))
    [(expanded, demo_x, loss)] = mmp.examples
    assert expanded.shape == (2, 7 * D) and demo_x[A] == 1.0 and demo_x.sum() == 1.0
    assert loss.tolist() == [0.0, pytest.approx(math.sqrt(2))]
    assert mmp.W[0, A] == pytest.approx(0.5) and mmp.W[0, B] == pytest.approx(-0.5)
    # a second example: both trained together, n = 2 in the step size 1 / (t + n)
    mmp.update(ctx, 0, Feedback("click-one-to-replace-top", 1))
    assert len(mmp.examples) == 2
    # t = 1, w = (1/2, -1/2): example 1 hinge sqrt2 - 1 > 0 -> + (e_B - e_A); example 2
    # hinge sqrt2 + 1/2 + 1/2 > 0 -> + (e_A - e_B); they cancel: grad = w, w -= w / 3
    assert mmp.W[0, A] == pytest.approx(1 / 3) and mmp.W[0, B] == pytest.approx(-1 / 3)


def test_manual_ranks_by_violation_then_length_by_hand() -> None:
    from planners.manipulation.execute import SPILL_TILT_DEG

    limit = math.cos(math.radians(SPILL_TILT_DEG))  # the least upright a liquid may be
    phi_e = np.zeros((3, N_E))
    phi_e[:, UPRIGHT] = [[1.0, 1.0, 1.0], [1.0, limit / 2, 1.0], [limit, 1.0, 1.0]]
    phi_e[:, LIFT] = [[0.1, 0.15, 0.0], [0.45, 0.0, 0.0], [0.0, 0.0, 0.0]]
    length = np.array([4.0, 1.0, 2.0])

    def scores(attrs: tuple[str, ...]) -> list[float]:
        return Manual().scores(Context("k", "manipulation", ObjectSpec("o", attrs), "env",
                                       np.zeros((3, 6, 6, 4)), phi_e, length)).tolist()

    # candidate 1 tilts half way past the limit (excess 0.5) and lifts 0.45 (0.30 over the
    # 0.15 allowed: excess 2); 0 and 2 sit exactly on the limits. A violator loses
    # span * (1 + excess), span = (4 - 1) + 1 = 4, so it never outranks a compliant path.
    assert scores(()) == [-4.0, -1.0, -2.0]
    assert scores(("liquid",)) == [-4.0, -1.0 - 4 * 1.5, -2.0]
    assert scores(("fragile",)) == pytest.approx([-4.0, -1.0 - 4 * 3.0, -2.0])
    assert scores(("liquid", "fragile")) == pytest.approx([-4.0, -1.0 - 4 * 3.5, -2.0])
    assert length.tolist() == [4.0, 1.0, 2.0]  # scores never write into the context
    assert Manual.FRAGILE_LIFT == 0.15


def test_oracle_svm_learns_the_labelled_feature_and_refuses_flat_labels() -> None:
    # three candidates per context, labelled by feature A: 3 pairs per context
    contexts = [_ctx([[float(i)], [float(i + 1)], [float(i + 2)]]) for i in range(4)]
    labels = [np.array([1, 2, 3])] * 4
    oracle = OracleSVM(C=1.0).fit(contexts, labels)
    assert oracle.W.shape == (7, D)
    assert oracle.W[0, A] > 0.5 and np.abs(oracle.W).sum() == pytest.approx(oracle.W[0, A])
    assert [ranking(oracle, c).tolist() for c in contexts] == [[2, 1, 0]] * 4
    with pytest.raises(ValueError) as err:
        OracleSVM().fit(contexts, [np.array([2, 2, 2])] * 4)
    assert str(err.value) == "Oracle-SVM needs pairs of trajectories with different labels"


def _oracle_reference(contexts: list[Context], labels: list[np.ndarray], *, C: float,
                      pairs: int, seed: int, inv: np.ndarray) -> np.ndarray:
    """SVM-rank as the docstring says, written out: every (better, worse) pair of a context,
    ``pairs`` of them drawn without replacement when there are more, each difference with a
    random sign; a linear SVM without intercept on those rows."""
    from sklearn.svm import LinearSVC

    rng = np.random.default_rng(seed)
    rows, ys = [], []
    for ctx, lab in zip(contexts, labels, strict=True):
        x = (ctx.mask[None, :, None] * (ctx.phi * inv)[:, None, :]).reshape(ctx.n, -1)
        both = [(i, j) for i in range(ctx.n) for j in range(ctx.n) if lab[i] > lab[j]]
        if len(both) > pairs:
            both = [both[k] for k in rng.choice(len(both), pairs, replace=False)]
        for i, j in both:
            sign = 1 if rng.uniform() < 0.5 else -1
            rows.append(sign * (x[i] - x[j]))
            ys.append(sign)
    svm = LinearSVC(C=C, fit_intercept=False, dual=len(rows) <= len(rows[0]), max_iter=20000,
                    tol=1e-6)
    return svm.fit(np.asarray(rows), np.asarray(ys)).coef_.reshape(7, D)


def test_oracle_svm_defaults_and_fit_equal_svm_rank_written_out() -> None:
    oracle = OracleSVM()
    assert (oracle.C, oracle.pairs_per_context, oracle.seed) == (0.1, 80, 0)
    scale = np.full(D, 2.0)
    assert np.array_equal(OracleSVM(scale=scale).inv, np.full(D, 0.5))  # the scale passed on
    gen = np.random.default_rng(7)
    contexts = [_ctx([list(gen.normal(size=4)) for _ in range(6)]) for _ in range(5)]
    labels = [gen.permutation(6) for _ in range(5)]  # 15 ordered pairs per context
    for C, pairs, seed in [(0.1, 80, 0), (1.0, 4, 3), (0.5, 9, 11), (1.0, 15, 2)]:  # 15: all
        got = OracleSVM(C, pairs_per_context=pairs, seed=seed).fit(contexts, labels).W
        want = _oracle_reference(contexts, labels, C=C, pairs=pairs, seed=seed,
                                 inv=np.ones(D))
        assert got == pytest.approx(want, abs=2e-3), (C, pairs, seed)
    # the seed decides which pairs and signs: another seed, other weights
    a = OracleSVM(1.0, pairs_per_context=4, seed=3).fit(contexts, labels).W
    b = OracleSVM(1.0, pairs_per_context=4, seed=4).fit(contexts, labels).W
    assert np.abs(a - b).max() > 0.01


def test_the_run_stamp_is_utc_whatever_the_local_zone(monkeypatch: pytest.MonkeyPatch) -> None:
    import time

    monkeypatch.setenv("TZ", "Asia/Tokyo")
    time.tzset()
    try:
        pub = build_publication(TPPProducer(), _model())
    finally:
        monkeypatch.undo()
        time.tzset()
    assert pub.feed["created_at"] == "2026-12-15T02:00:00Z"


def test_client_sink_on_a_running_server(live_server: str) -> None:
    from api.client import RoboBrainClient
    from learners import ClientSink

    pub = build_publication(TPPProducer(), _model())
    with RoboBrainClient(live_server) as client:
        sink = ClientSink(client, set_trust=False)
        assert (sink.wait_s, sink.trust_note) == (60.0, "")
        blob = b"not an image, typed by the caller"
        key = hashlib.sha256(blob).hexdigest()
        sink.put_media(key, blob, "image/png")
        again = client.upload_media(blob)  # the first type stays
        assert (again.key, again.mime) == (key, "image/png")
        with pytest.raises(ProducerError) as err:
            sink.put_media("0" * 64, blob)
        assert str(err.value) == f"server stored key {key} for content {'0' * 64}"
        done = publish(pub, sink)
        assert sink.trust_note == "trust left alone (set_trust=False)"
        assert len(done.feed_id) == 32 and done.created and done.status == "applied"
        assert done.handles == pub.handles


def _mmp_reference(examples: list[tuple[np.ndarray, np.ndarray, np.ndarray]], C: float,
                   epochs: int, w: np.ndarray) -> np.ndarray:
    """Algorithm 2's subgradient steps written out one example at a time (no padding),
    warm-started at ``w`` as each update retrains."""
    w = w.copy()
    for t in range(1, epochs + 1):
        grad = w.copy()
        for expanded, demo_x, loss in examples:
            aug = expanded @ w + loss
            j = int(np.argmax(aug))
            if aug[j] - demo_x @ w > 0:
                grad += C * (expanded[j] - demo_x)
        w = w - grad / (t + len(examples))
    return w


def test_mmp_online_with_contexts_of_different_sizes_and_a_corrected_demo() -> None:
    small = _ctx([[1.0], [0.0, 1.0]])
    large = _ctx([[1.0], [0.0, 1.0], [0.5, 0.5, 2.0]])
    fixed = np.zeros(D)
    fixed[B] = 3.0  # a correction better than every candidate: the hinge goes quiet
    mmp = MMPOnline(C=0.5, epochs=7)
    w = np.zeros(7 * D)
    for i, (ctx, shown, fb) in enumerate([
            (large, 0, Feedback("click-one-to-replace-top", 2)),
            (small, 0, Feedback("waypoint-correction", None, fixed)),
            (small, 1, Feedback("click-one-to-replace-top", 1))]):
        mmp.update(ctx, shown, fb)
        w = _mmp_reference(mmp.examples[:i + 1], 0.5, 7, w)
        assert np.allclose(mmp.W.ravel(), w)
    assert [len(loss) for _, _, loss in mmp.examples] == [3, 2, 2]
    assert np.abs(w).sum() > 0


def test_oracle_svm_samples_at_most_its_pairs_per_context() -> None:
    contexts = [_ctx([[float(i)], [float(i + 1)], [float(i + 2)], [float(i + 3)]])
                for i in range(4)]
    labels = [np.array([1, 2, 3, 4])] * 4  # 6 pairs per context, 2 kept
    oracle = OracleSVM(C=1.0, pairs_per_context=2, seed=3).fit(contexts, labels)
    assert [ranking(oracle, c).tolist() for c in contexts] == [[3, 2, 1, 0]] * 4


def test_user_judgments_by_hand() -> None:
    # s* = phi_E[:, A]: candidates 0..3 score 0, 1, 2, 3 (std 1.118); the robot shows
    # [2, 0, 1, 3] (top = 2). With noise 1.0 and seed 6 the user perceives
    # default_rng(6).normal(0, 1.118, 4) added: [1.18, 2.99, -0.85, 2.85], so the top looks
    # worst. noisy: the first shown after the top that looks better is 0 (truly worse: the
    # slack of section 2.4); truthful: the first truly better one that looks better, 3;
    # likert: z = (s - 1.5) / 1.118 = -1.34, -0.45, .45, 1.34 -> labels 1, 1, 2, 4: the
    # first label above 2 is 3. Seed 14 perceives [.78, -.10, .24, -.27]: noisy 0,
    # truthful nothing (3 does not look better), likert 3 (grades have no noise).
    from learners.coactive.users import JUDGMENTS, User, population

    W = np.zeros((len(CONCEPTS), D))
    W[CONCEPTS.index("any_object"), A] = 1.0
    ctx = _ctx([[0.0], [1.0], [2.0], [3.0]])
    shown = np.array([2, 0, 1, 3])
    kind = "click-one-to-replace-top"
    for seed, want in ((6, {"noisy": 0, "truthful": 3, "likert": 3}),
                       (14, {"noisy": 0, "truthful": None, "likert": 3})):
        for judgment in JUDGMENTS:
            user = User("u", W, noise=1.0, seed=seed, judgment=judgment)
            assert user.feedback(ctx, shown, kind) == Feedback(kind, want[judgment]), (
                seed, judgment)
    assert JUDGMENTS == ("noisy", "truthful", "likert")
    # the defaults, changed consciously on 2026-12-15 (docs/learners.md, "User models")
    assert population(1)[0].judgment == "noisy" and User("u", W).judgment == "noisy"
    with pytest.raises(ValueError) as err:
        User("u", W, judgment="oracle")
    assert str(err.value) == ("unknown judgment 'oracle' for user 'u': use one of noisy, "
                              "truthful, likert")
