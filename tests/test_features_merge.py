"""The media signal of the resolver (engine/inference/media_signal.py, issue 14 item 3): a
mention whose image looks like a node's joins it, one that looks unlike makes its own node."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from api.runtime import open_engine
from engine.asof import for_settings
from engine.inference.explain import explain
from engine.inference.media_signal import MediaSignal
from engine.media import open_media
from engine.settings import Settings
from ingest.parser import submit_feeds
from ingest.pybullet_objects import load_mapping, measure_model
from learners.publish import npz_bytes


@pytest.fixture(scope="module")
def views() -> dict[str, tuple[np.ndarray, ...]]:
    """Two renders' descriptors of the mug and of the duck."""
    entries = {e.name: e for e in load_mapping()}
    return {n: measure_model(entries[n], size=40, views=2).features for n in ("mug", "duck")}


def _feed(i: int, key: str) -> dict[str, Any]:
    """A partner's 'cup' with no context words: only its image can tell what it means."""
    img, feat = f"t.m{i}.image", f"t.m{i}.feature"
    return {"source": "partner", "nodes": [
        {"ref": "c", "name": "cup", "type": "Concept"},
        {"handle": img, "name": f"m{i} render", "type": "Image"},
        {"handle": feat, "name": f"m{i} appearance", "type": "DeepFeature",
         "media": [{"key": key, "mime": "application/x-npz"}]}],
        "edges": [{"src": "c", "type": "HasAppearance", "dst": img},
                  {"src": img, "type": "UsesFeature", "dst": feat}]}


def _run(tmp: Path, vecs: list[np.ndarray], media_aware: bool) -> tuple[list[str], Any]:
    settings = Settings(data_dir=tmp, starter_knowledge="none", inference_media=media_aware)
    engine = open_engine(settings)  # the engine's builder gets the signal from the settings
    media = open_media(settings)
    assert (engine.builder.media_signal is not None) == media_aware
    keys = [media.put(npz_bytes({"vector": v}), mime="application/x-npz").key for v in vecs]
    subs = submit_feeds(engine.kb, [_feed(i, k) for i, k in enumerate(keys)])
    engine.drain()
    home = {m[0]: n.handle for n in engine.store.iter_nodes() for m in n.mentions}
    return [home[s.id] for s in subs], engine


def test_media_splits_unlike_images_and_joins_alike_ones(tmp_path: Path, views) -> None:
    vecs = [views["mug"][0], views["duck"][0], views["mug"][1]]
    blind, engine = _run(tmp_path / "blind", vecs, media_aware=False)
    engine.close()
    assert len(set(blind)) == 3  # words only: nothing to join on, the mug's views apart too
    seen, engine = _run(tmp_path / "seen", vecs, media_aware=True)
    try:
        assert seen[0] == seen[2] != seen[1]  # the mug's two views on one node, the duck apart
        why = explain(engine.builder, seen[2])
        assert why is not None
        [resolved] = [h for h in why["history"] if h.get("reason") == "context and appearance"]
        assert resolved["doc"] in {m["doc"] for m in why["mentions"]}
        duck = explain(engine.builder, seen[1])
        assert any(str(h.get("reason", "")).startswith("new: neither its context nor its "
                                                       "appearance") for h in duck["history"])
        # the as-of replay of the KB decides the same as the live builder
        last = max(d.applied_order or 0 for d in engine.kb.applied(0))
        past = for_settings(engine.kb, Settings(data_dir=tmp_path / "seen",
                                                starter_knowledge="none")).graph(last)
        assert len({n.handle for n in past.iter_nodes() if n.name == "cup"}) == 2
        # a rebuild from the KB decides the same (vectors are content-addressed)
        engine.rebuild()
        again = {m[0]: n.handle for n in engine.store.iter_nodes() for m in n.mentions}
        assert sorted(again.values()) == sorted(seen)
    finally:
        engine.close()


def test_signal_scores_and_bad_arguments(tmp_path: Path, views) -> None:
    media = open_media(Settings(data_dir=tmp_path, starter_knowledge="none"))
    sig = MediaSignal(media, weight=0.5, pivot=0.6)
    assert sig.combine(0.2, None) == 0.2  # no appearance: the context score alone
    assert sig.combine(0.2, 1.0) == 0.6 and sig._score(0.6) == 0.5 and sig._score(1.0) == 1.0
    assert sig._score(-1.0) == 0.0
    for bad in ({"weight": 1.5}, {"pivot": 1.0}, {"weight": -0.1}):
        with pytest.raises(ValueError, match="MediaSignal needs 0 <= weight <= 1"):
            MediaSignal(media, **bad)
    assert sig.looks({"nodes": [{"ref": "c", "name": "cup"}], "edges": []}) == {}
