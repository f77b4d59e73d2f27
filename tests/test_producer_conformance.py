"""The producer conformance suite (DESIGN.md section 8, docs/learners.md).

Every producer of ``default_registry()``, on every graph backend (memory, and bolt on the
ArcadeDB the run starts): tiny train -> evaluate -> publish through the KB -> the feed is
applied -> RQL returns each Parameters node and its edge from the concept -> the arrays come
back from the media store bit for bit -> republishing is a no-op -> another run adds a
version and keeps the first. A new learner registers itself and passes this file as is.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

import rql
from engine.media import open_media
from engine.runtime import Engine
from engine.settings import Settings
from engine.store import GraphStore
from learners import KBSink, default_registry, load_npz, publish
from learners.producer import Model, Producer
from learners.publish import NPZ_MIME, parameters_handle, source_of

PRODUCERS = default_registry().names()


@pytest.fixture(params=PRODUCERS)
def producer(request: pytest.FixtureRequest) -> Producer:
    return default_registry().get(request.param)


@pytest.fixture
def engine(store: GraphStore, tmp_path: Path) -> Iterator[Engine]:
    eng = Engine(Settings(data_dir=tmp_path / "data", starter_knowledge="none"), store=store)
    yield eng
    eng.close()


def _trained(producer: Producer, seed: int) -> Model:
    model = producer.train(producer.config(quick=True, seed=seed))
    return model.with_metrics(producer.evaluate(model))


def _fetch_params(engine: Engine, concept: str, edge: str) -> list[dict]:
    program = f"fetch ({{handle: $c}}) -> ['{edge}'] -> (v:Parameters)"
    return rql.execute(engine.store, program, params={"c": concept})["result"]


def test_registry_is_not_empty() -> None:
    assert PRODUCERS, "no producer is registered in learners/registry.py"


def test_train_publish_fetch_round_trip(producer: Producer, engine: Engine) -> None:
    model = _trained(producer, seed=0)
    assert model.metrics and all(np.isfinite(v) for v in model.metrics.values())
    media = open_media(engine.settings)
    publication = producer.publish(model)
    done = publish(publication, KBSink(engine, media))
    assert done.status == "applied", done
    assert len(done.handles) == len(model.parameters)

    for ps, handle in zip(model.parameters, done.handles, strict=True):
        [node] = rql.execute(engine.store, "fetch ({handle: $h})", params={"h": handle})["result"]
        assert node["type"] == "Parameters"
        props = node["props"]
        key = props["media_key"]
        assert handle == parameters_handle(producer.name, ps.concept, key)
        assert node["media"] == [key]
        assert props["learner"] == producer.name and props["version"] == producer.version
        assert props["concept"] == ps.concept
        assert props["metrics"] == dict(model.metrics)
        assert props["arrays"] == {n: {"shape": list(a.shape), "dtype": str(a.dtype)}
                                   for n, a in ps.arrays.items()}
        assert media.stat(key).mime == NPZ_MIME
        # the concept's edge leads to it (what a planner's RQL follows)
        handles = [v["handle"] for v in _fetch_params(engine, ps.concept, ps.edge)]
        assert handle in handles
        # bit for bit after the media round trip
        with media.open(key) as f:
            arrays = load_npz(f.read())
        assert set(arrays) == set(ps.arrays)
        for name, arr in ps.arrays.items():
            assert arrays[name].dtype == arr.dtype and arrays[name].shape == arr.shape
            assert np.array_equal(arrays[name], arr)
            assert arrays[name].tobytes() == np.ascontiguousarray(arr).tobytes()

    # the producer's source got its trust prior, and the nodes their belief from it
    assert engine.kb.trust()[source_of(producer.name)] == pytest.approx(producer.trust_prior)

    # the same model again: the same document, nothing new
    again = publish(producer.publish(model), KBSink(engine, media))
    assert again.feed_id == done.feed_id and not again.created


def test_a_new_run_is_a_new_version_and_the_old_one_stays(producer: Producer,
                                                          engine: Engine) -> None:
    media = open_media(engine.settings)
    first = publish(producer.publish(_trained(producer, seed=0)), KBSink(engine, media))
    second = publish(producer.publish(_trained(producer, seed=1)), KBSink(engine, media))
    assert set(first.handles).isdisjoint(second.handles)
    ps = _trained(producer, seed=0).parameters[0]
    found = {v["handle"] for v in _fetch_params(engine, ps.concept, ps.edge)}
    old = [h for h in first.handles if h.split("@")[0] == f"{producer.name}.{ps.concept}"]
    new = [h for h in second.handles if h.split("@")[0] == f"{producer.name}.{ps.concept}"]
    assert set(old) | set(new) <= found
    # the newest is the one with the largest trained_at
    newest = rql.execute(
        engine.store,
        "take 1 (reverse (sort_by 'trained_at' (fetch ({handle: $c}) -> ['" + ps.edge
        + "'] -> (v:Parameters))))", params={"c": ps.concept})["result"]
    assert [v["handle"] for v in newest] == new


def test_failure_feedback_moves_rank_to_the_other_version(producer: Producer,
                                                          engine: Engine) -> None:
    media = open_media(engine.settings)
    first = publish(producer.publish(_trained(producer, seed=0)), KBSink(engine, media))
    second = publish(producer.publish(_trained(producer, seed=1)), KBSink(engine, media))
    old, new = first.handles[0], second.handles[0]
    concept = old.split("@")[0].split(".", 1)[1]
    edge = _trained(producer, seed=0).parameters[0].edge
    program = ("take 1 (rank (fetch ({handle: $c}) -> ['" + edge + "'] -> (v:Parameters)))")
    for i in range(3):  # a robot that used the newest version failed three times
        engine.kb.submit("feedback", {"target": {"handle": new}, "verdict": "failure",
                                      "user": "robot", "nonce": str(i)}, source="user:robot")
    engine.drain()
    [best] = rql.execute(engine.store, program, params={"c": concept})["result"]
    assert best["handle"] == old
