"""pybullet_data's models as multimodal knowledge (issue 14): after the ingest, ``mug.n.04``
has renders, a point cloud and physical props, and RQL returns them with media keys whose
bytes download through the API and the store's own URL, on the file store and on S3."""

from __future__ import annotations

import io
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from PIL import Image

from api.app import create_app
from api.runtime import open_engine
from engine.media import open_media
from engine.settings import Settings
from ingest.pybullet_objects import (
    SOURCE,
    TRUST_PRIOR,
    MappingError,
    ingest_pybullet,
    load_mapping,
)
from learners.publish import load_npz

MODELS = ["mug", "panda"]
SIZE, VIEWS = 48, 2


def _settings(tmp_path: Path, media: str, s3: Any = None) -> Settings:
    extra: dict[str, Any] = {}
    if s3 is not None:
        extra = {"s3_endpoint_url": s3.endpoint_url, "s3_access_key_id": s3.access_key_id,
                 "s3_secret_access_key": s3.secret_access_key}
    return Settings(data_dir=tmp_path / "data", starter_knowledge="none", media=media,
                    sync_interval_s=0.05, anonymous_role="contribute", **extra)


@pytest.fixture(params=["file", "s3"])
def ingested(request: pytest.FixtureRequest, tmp_path: Path
             ) -> Iterator[tuple[Any, TestClient, Any]]:
    """An engine with the two models ingested, and the app on it, per media store."""
    if request.param == "s3":
        s3 = request.getfixturevalue("s3_server")
        prefix = request.getfixturevalue("s3_prefix")
        settings = _settings(tmp_path, f"s3://{s3.bucket}/{prefix}", s3)
    else:
        settings = _settings(tmp_path, "file")
    engine = open_engine(settings)
    store = open_media(settings)
    try:
        pub = ingest_pybullet(engine, store, names=MODELS, size=SIZE,
                              views=VIEWS, apply=True)
        assert pub.status == "applied" and pub.handles == ("pybullet.mug", "pybullet.panda")
        with TestClient(create_app(settings, engine), raise_server_exceptions=False) as c:
            yield engine, c, store
    finally:
        engine.close()


def _rql(client: TestClient, program: str) -> list[dict[str, Any]]:
    resp = client.post("/rql", json={"program": program})
    assert resp.status_code == 200, resp.text
    return resp.json()["result"]


def test_mug_has_renders_cloud_and_props_that_download(
        ingested: tuple[Any, TestClient, Any]) -> None:
    _, client, media = ingested
    views = _rql(client, "fetch ({handle: 'mug.n.04'}) -> ['HasAppearance'] -> (v)")
    assert len(views) == VIEWS and {v["type"] for v in views} == {"Image"}
    for v in views:
        [key] = v["media"]
        png = client.get(f"/media/{key}")
        assert png.status_code == 200 and png.headers["content-type"] == "image/png"
        img = Image.open(io.BytesIO(png.content))
        assert img.size == (SIZE, SIZE)
        pixels = np.asarray(img)
        assert pixels.std() > 5  # a render, not a blank frame
        # the store's own URL (presigned on S3, file:// locally) gives the same bytes
        with urllib.request.urlopen(media.url(key), timeout=10) as r:
            assert r.read() == png.content
        link = client.get(f"/media/{key}/link").json()
        assert link["mime"] == "image/png" and link["url"] == f"/media/{key}"
        assert link["thumbnail_url"] == f"/media/{key}/thumbnail"
        on_s3 = type(media).__name__ == "S3MediaStore"
        assert (link["direct_url"] is not None) == on_s3
        if on_s3:  # presigned: reads the object without the API
            assert "X-Amz-Signature=" in link["direct_url"]
            with urllib.request.urlopen(link["direct_url"], timeout=10) as r:
                assert r.read() == png.content
        else:
            assert media.url(key).startswith("file://")
        thumb = client.get(f"/media/{key}/thumbnail?size=32")  # from either store
        assert thumb.status_code == 200 and Image.open(io.BytesIO(thumb.content)).size == (32, 32)
    [cloud] = _rql(client, "fetch ({handle: 'mug.n.04'}) -> ['Has3DShape'] -> (v)")
    assert cloud["type"] == "PointCloud"
    assert client.get(f"/media/{cloud['media'][0]}/link").json()["thumbnail_url"] is None
    points = load_npz(client.get(f"/media/{cloud['media'][0]}").content)["points"]
    assert points.ndim == 2 and points.shape[1] == 3 and len(points) == cloud["props"]["points"]
    # the cloud sits inside the model's bounding box (depth unprojected in the world frame)
    [obj] = _rql(client, "fetch (v) -> ['IsTypeOf'] -> ({handle: 'mug.n.04'})")
    props = obj["props"]
    extent = points.max(0) - points.min(0)
    assert np.all(extent <= np.asarray(props["bbox_m"]) + 0.01) and extent.min() > 0.03
    assert props["mass_kg"] == 1.0 and props["lateral_friction"] == 1.0
    assert props["inertia_diag"] == [1.0, 1.0, 1.0] and props["joints"] == 0
    assert 1e-4 < props["volume_m3"] < 1e-3 and props["volume_method"] == "mesh"
    attrs = _rql(client, "fetch ({handle: 'pybullet.mug'}) -> ['HasAttribute'] -> (v)")
    assert [a["handle"] for a in attrs] == ["graspable"]
    # the synset node lists its renders, so the node panel shows them
    node = client.get("/nodes/mug.n.04").json()
    assert set(node["node"]["media"] if "node" in node else node["media"]) >= {
        v["media"][0] for v in views}


def test_robot_is_articulated_heavy_and_not_graspable(
        ingested: tuple[Any, TestClient, Any]) -> None:
    _, client, _ = ingested
    [obj] = _rql(client, "fetch ({handle: 'pybullet.panda'}) -> ['IsTypeOf'] -> (v)")
    assert obj["handle"] == "automaton.n.02"
    [panda] = _rql(client, "fetch (v) -> ['HasAttribute'] -> ({handle: 'articulated'})")
    p = panda["props"]
    assert p["joint_types"] == {"fixed": 3, "prismatic": 2, "revolute": 7}
    assert p["movable_joints"] == 9 and p["mass_kg"] > 10 and p["kind"] == "robot"
    attrs = {a["handle"] for a in _rql(client, "fetch ({handle: 'pybullet.panda'}) -> "
                                       "['HasAttribute'] -> (v)")}
    assert attrs == {"articulated", "heavy"}


def test_same_models_again_are_a_no_op_and_trust_prior_is_set(tmp_path: Path) -> None:
    settings = _settings(tmp_path, "file")
    engine = open_engine(settings)
    try:
        store = open_media(settings)
        first = ingest_pybullet(engine, store, names=["duck"], size=32, views=1, apply=True)
        nodes = engine.store.count_nodes()
        again = ingest_pybullet(engine, store, names=["duck", "duck"], size=32, views=1,
                                apply=True)  # a model named twice is measured once
        assert first.created and not again.created and again.feed_id == first.feed_id
        assert engine.store.count_nodes() == nodes
        assert engine.kb.trust()[SOURCE] == pytest.approx(TRUST_PRIOR)
    finally:
        engine.close()


def test_bad_input_is_refused_and_stores_nothing(tmp_path: Path) -> None:
    settings = _settings(tmp_path, "file")
    engine = open_engine(settings)
    try:
        store = open_media(settings)
        with pytest.raises(MappingError, match="unknown model.*nonesuch.*mapping lists: mug"):
            ingest_pybullet(engine, store, names=["nonesuch"])
        with pytest.raises(MappingError, match="size 8 / views 1 out of range"):
            ingest_pybullet(engine, store, names=["mug"], size=8, views=1)
        mesh = tmp_path / "broken" / "thing.urdf"
        mesh.parent.mkdir()
        (mesh.parent / "thing.obj").write_text("v 0 0 nonsense\nf 1 2 x\n")
        mesh.write_text('<robot name="t"><link name="b"><collision><geometry>'
                        '<mesh filename="thing.obj"/></geometry></collision></link></robot>')
        from ingest.pybullet_objects import ModelEntry, measure_model

        with pytest.raises(MappingError, match="cannot read the mesh .*thing.obj of thing.urdf"):
            measure_model(ModelEntry("thing", "thing.urdf", "object", "mug.n.04"),
                          root=mesh.parent)
        bad = tmp_path / "bad.toml"
        bad.write_text('[[model]]\nname = "mug"\nurdf = "objects/mug.urdf"\nkind = "thing"\n'
                       'synset = "mug.n.04"\n')
        with pytest.raises(MappingError, match=r"#1: kind 'thing' must be 'object' or 'robot'"):
            load_mapping(bad)
        bad.write_text('[[model]]\nname = "mug"\nkind = "object"\nsynset = "mug"\n')
        with pytest.raises(MappingError, match="#1: missing or empty urdf"):
            load_mapping(bad)
        bad.write_text('[[model]]\nname = "mug"\nurdf = "no/such.urdf"\nkind = "object"\n'
                       'synset = "mug.n.04"\n')
        with pytest.raises(MappingError, match="no/such.urdf does not exist"):
            ingest_pybullet(engine, store, mapping=bad)
        assert engine.kb.queue_length() == 0 and engine.store.count_nodes() == 0
        assert not [f for f in (settings.data_dir / "media").rglob("*") if f.is_file()]
    finally:
        engine.close()


def test_every_mapping_entry_names_a_canonical_wordnet_synset() -> None:
    """The reviewed mapping stays honest: each synset exists and is the handle WordNet
    ingest gives it, and the model's file is in pybullet_data."""
    from ingest.pybullet_objects import data_path
    from ingest.wordnet import WORDNET_DIR, WordNet

    wn = WordNet(WORDNET_DIR)
    entries = load_mapping()
    assert len(entries) >= 12 and {e.kind for e in entries} == {"object", "robot"}
    for e in entries:
        assert wn.handle(wn.lookup(e.synset)) == e.synset, e
        assert (data_path() / e.urdf).is_file(), e


def test_cli_ingest_pybullet_with_progress_and_bad_model(tmp_path: Path) -> None:
    import json

    from typer.testing import CliRunner

    from api.cli import EXIT_INVALID, app

    data = ["--data-dir", str(tmp_path / "data")]
    runner = CliRunner()
    bad = runner.invoke(app, [*data, "ingest", "pybullet", "--model", "mugg"])
    assert bad.exit_code == EXIT_INVALID and "unknown model(s) mugg" in bad.output
    ok = runner.invoke(app, [*data, "ingest", "pybullet", "--model", "lego"],
                       catch_exceptions=False)
    assert ok.exit_code == 0, ok.output
    assert "rendering pybullet_data models" in ok.output and "1/1" in ok.output
    stats = json.loads(runner.invoke(app, [*data, "stats", "--json"]).stdout)
    assert stats["nodes_by_type"] == {"Attribute": 1, "Concept": 1, "DeepFeature": 4,
                                      "Image": 4, "Object": 1, "PointCloud": 1}
    assert stats["nodes_by_source"] == {"pybullet_data": 12}
