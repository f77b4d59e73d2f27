"""The ``similar`` RQL built-in over DeepFeature vectors (issue 14, items 3 and 4), on the
memory and the Bolt store."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

import rql
from api.runtime import open_engine
from engine import features
from engine.media import open_media
from engine.runtime import Engine
from engine.settings import Settings, get_settings
from engine.store import GraphStore
from ingest.pybullet_objects import ingest_pybullet
from rql.errors import RQLNotFoundError, RQLStoreError, RQLTypeError

MODELS = ["mug", "duck", "teddy", "tray"]


@pytest.fixture
def settings(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Settings]:
    """The process settings name another, empty data dir: ``similar`` reads the media store
    of the engine that built the store (engine.features.use_media), not theirs."""
    monkeypatch.setenv("ROBOBRAIN_DATA_DIR", str(tmp_path / "elsewhere"))
    get_settings.cache_clear()
    yield Settings(data_dir=tmp_path / "data", starter_knowledge="none")
    get_settings.cache_clear()


def _ingest(settings: Settings, store: GraphStore | None = None) -> Engine:
    engine = open_engine(settings, store=store)
    ingest_pybullet(engine, open_media(settings), names=MODELS, size=40, views=3, apply=True)
    return engine


def _handles(store: GraphStore, program: str) -> list[str]:
    return [n["handle"] for n in rql.execute(store, program)["result"]]


def test_similar_ranks_by_feature_distance(settings: Settings) -> None:
    store = _ingest(settings).store
    got = _handles(store, "similar 'mug.n.04' 5")
    # the other models' synsets and objects; never mug.n.04 itself or `mug`, which has its
    # very renders
    assert len(got) == 5 and "mug.n.04" not in got and "mug" not in got
    ranked = features.similar(store, open_media(settings), "mug.n.04", 8)
    dists = [d for _, d in ranked]
    assert dists == sorted(dists) and all(0 <= d <= 1 for d in dists)
    assert got == [n.handle for n, _ in ranked[:5]]
    # an image's nearest image is another view of the same model
    images = [n for n in store.iter_nodes() if n.type == "Image"]
    for img in images:
        [best] = _handles(store, f"similar '{img.handle}' 1")
        assert best.split(".view")[0] == img.handle.split(".view")[0], (img.handle, best)
    # the answer composes: a list of nodes
    names = rql.execute(store, "map name (similar 'duck.n.01' 2)")["result"]
    assert len(names) == 2 and all(isinstance(n, str) for n in names)
    assert rql.execute(store, "similar 'mug.n.04' 0")["result"] == []
    assert rql.execute(store, "similar 'mug.n.04' 2")["truncated"] is False
    cap = features.MAX_FEATURES
    try:  # a graph with more DeepFeatures than one ranking reads says so
        features.MAX_FEATURES = 5
        answer = rql.execute(store, "similar 'mug.n.04' 2")
        assert answer["truncated"] and "first 5 DeepFeature nodes" in answer["reason"]
    finally:
        features.MAX_FEATURES = cap


def test_similar_errors(settings: Settings, tmp_path: Path) -> None:
    store = _ingest(settings).store
    with pytest.raises(RQLNotFoundError, match="no node has the handle 'mugg.n.04'"):
        rql.execute(store, "similar 'mugg.n.04' 3")
    with pytest.raises(RQLTypeError, match="'similar' expects a number here"):
        rql.execute(store, "similar 'mug.n.04' 'five'")
    with pytest.raises(RQLTypeError, match="'name' expects a node, not a list of nodes"):
        rql.execute(store, "name (similar 'mug.n.04' 2)")  # the analyzer types its answer
    with pytest.raises(RQLTypeError, match="whole number >= 0 second"):
        rql.execute(store, "similar 'mug.n.04' (0 - 2)")
    plain = Settings(data_dir=tmp_path / "plain", starter_knowledge="none")
    eng = open_engine(plain)
    eng.kb.submit("feed", {"source": "t", "nodes": [{"handle": "stone", "name": "stone"}],
                           "edges": []}, source="t")
    eng.drain()
    assert rql.execute(eng.store, "similar 'stone' 3")["result"] == []  # no features: none
    features._cache.clear()
    for key in {k for n in store.iter_nodes() if n.type == "DeepFeature" for k in n.media}:
        (settings.data_dir / "media").joinpath(key[:2], key).unlink(missing_ok=True)
    with pytest.raises(RQLStoreError, match=r"'similar': the vector of .* is not in the media"):
        rql.execute(store, "similar 'mug.n.04' 3")


def test_similar_answers_the_same_on_bolt(settings: Settings, bolt_store: GraphStore) -> None:
    """The graph rebuilt from the same KB into the Bolt store ranks alike (the built-in reads
    nodes through the store protocol; no Cypher is compiled for it)."""
    memory = _ingest(settings)
    program = "map handle (similar 'teddy.n.01' 4)"
    want = memory.store and rql.execute(memory.store, program)["result"]
    memory.close()
    bolt = open_engine(settings, store=bolt_store)
    bolt.rebuild()  # the same KB, replayed into the Bolt store
    try:
        assert bolt.store.kind != "memory"
        assert rql.execute(bolt.store, program)["result"] == want and len(want) == 4
    finally:
        bolt.close()
