"""Appearance descriptors of the rendered views as DeepFeature nodes (issue 14, item 3)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from api.runtime import open_engine
from engine.media import open_media
from engine.settings import Settings
from ingest.image_features import DIMS, cosine, describe, nearest
from ingest.pybullet_objects import ingest_pybullet, load_mapping, measure_model
from learners.publish import load_npz


def test_views_of_one_model_are_each_others_nearest() -> None:
    """Leave-one-out 1-NN over the views of four models: every view's nearest other view is
    of the same model (the signal a media-aware merge would use)."""
    entries = {e.name: e for e in load_mapping()}
    feats: dict[str, np.ndarray] = {}
    for name in ("mug", "duck", "table", "panda"):
        facts = measure_model(entries[name], size=48, views=3)
        assert len(facts.features) == 3
        for i, v in enumerate(facts.features):
            assert v.shape == (DIMS,) and v.dtype == np.float32
            assert np.linalg.norm(v) == pytest.approx(1.0, abs=1e-5)
            feats[f"{name}|{i}"] = v
    for q, v in feats.items():
        [(best, sim)] = nearest(v, {k: w for k, w in feats.items() if k != q}, 1)
        assert best.split("|")[0] == q.split("|")[0], (q, best, sim)


def test_describe_checks_its_input_and_an_empty_mask() -> None:
    rgb = np.zeros((8, 8, 3), np.uint8)
    with pytest.raises(ValueError, match=r"H x W x 3 image and an H x W mask, got \(8, 8, 3\)"):
        describe(rgb, np.ones((4, 4), bool))
    assert not describe(rgb, np.zeros((8, 8), bool)).any()
    assert cosine(np.zeros(3), np.ones(3)) == 0.0
    ranked = nearest(np.ones(2), {"b": np.ones(2), "a": np.ones(2), "c": -np.ones(2)}, 2)
    assert [n for n, _ in ranked] == ["a", "b"] and ranked[0][1] == pytest.approx(1.0)


def test_feed_has_a_deepfeature_per_view_with_its_vector(tmp_path: Path) -> None:
    settings = Settings(data_dir=tmp_path / "data", starter_knowledge="none")
    engine = open_engine(settings)
    try:
        store = open_media(settings)
        ingest_pybullet(engine, store, names=["duck"], size=32, views=2, apply=True)
        images = [n for n in engine.store.iter_nodes() if n.type == "Image"]
        assert len(images) == 2
        for img in images:
            [edge] = engine.store.neighbors(img.handle, types=["UsesFeature"])
            [feat] = engine.store.get_nodes([edge.dst]).values()
            assert feat.type == "DeepFeature" and feat.props["dims"] == DIMS
            with store.open(feat.media[0]) as f:
                vector = load_npz(f.read())["vector"]
            assert vector.shape == (DIMS,) and feat.props["view"] == img.props["view"]
    finally:
        engine.close()
