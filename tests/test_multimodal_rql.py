"""Media-aware RQL answers (issue 14 item 4): after ``robobrain ingest pybullet --model mug``,
POST /rql gives each node with media its ``media_links`` (MIME type, size, the API's URL, a
thumbnail URL for images, a presigned URL on S3), whose bytes download, on the file store and
on S3 (moto_server); the Python client reads and downloads them."""

from __future__ import annotations

import hashlib
import io
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from PIL import Image
from typer.testing import CliRunner

from api.app import create_app
from api.cli import app as cli
from api.client import MediaLink, RoboBrainClient
from api.media_links import link_answer
from engine.settings import Settings

RENDERS = "fetch ({handle: 'mug.n.04'}) -> ['HasAppearance'] -> (v)"
Served = tuple[TestClient, Settings, dict[str, str]]
SHAPE = "fetch (u {handle: 'mug.n.04'}) -> ['Has3DShape'] -> (v)"  # records: links at depth


@pytest.fixture(scope="module", params=["file", "s3"])
def served(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
           ) -> Iterator[tuple[TestClient, Settings, dict[str, str]]]:
    """The mug ingested through the CLI, the app on that data dir, and the environment a
    served process needs for the same media store."""
    data = tmp_path_factory.mktemp(f"mm-rql-{request.param}") / "data"
    env: dict[str, str] = {}
    media = "file"
    if request.param == "s3":
        s3 = request.getfixturevalue("s3_server")
        media = f"s3://{s3.bucket}/mm-rql-{data.parent.name}"
        env = {"ROBOBRAIN_S3_ENDPOINT_URL": s3.endpoint_url,
               "ROBOBRAIN_S3_ACCESS_KEY_ID": s3.access_key_id,
               "ROBOBRAIN_S3_SECRET_ACCESS_KEY": s3.secret_access_key}
    out = CliRunner().invoke(cli, ["--data-dir", str(data), "--media", media, "ingest",
                                   "pybullet", "--model", "mug"], env=env,
                             catch_exceptions=False)
    assert out.exit_code == 0, out.output
    settings = Settings(data_dir=data, media=media, starter_knowledge="none",
                        anonymous_role="contribute",
                        **{k.removeprefix("ROBOBRAIN_").lower(): v for k, v in env.items()})
    with TestClient(create_app(settings), raise_server_exceptions=False) as client:
        yield client, settings, {"ROBOBRAIN_MEDIA": media, **env}


def _answer(client: TestClient, program: str, **extra: Any) -> dict[str, Any]:
    resp = client.post("/rql", json={"program": program, **extra})
    assert resp.status_code == 200, resp.text
    return resp.json()


def test_renders_come_with_links_whose_bytes_download(served: Served
                                                      ) -> None:
    client, settings, _ = served
    views = _answer(client, RENDERS)["result"]
    assert len(views) >= 2 and {v["type"] for v in views} == {"Image"}
    on_s3 = settings.media.startswith("s3://")
    for v in views:
        [key] = v["media"]  # the keys stay as they were
        [link] = v["media_links"]
        assert link["key"] == key and link["mime"] == "image/png"
        assert link["url"] == f"/media/{key}"
        assert link["thumbnail_url"] == f"/media/{key}/thumbnail"
        body = client.get(link["url"]).content
        assert hashlib.sha256(body).hexdigest() == key and len(body) == link["size"]
        assert Image.open(io.BytesIO(body)).format == "PNG"
        thumb = client.get(link["thumbnail_url"] + "?size=32")
        assert thumb.status_code == 200 and max(Image.open(io.BytesIO(thumb.content)).size) == 32
        if on_s3:  # presigned: the object store itself gives the bytes, no API key needed
            assert "X-Amz-Signature=" in link["direct_url"]
            with urllib.request.urlopen(link["direct_url"], timeout=10) as r:
                assert r.read() == body
        else:
            assert link["direct_url"] is None
        # the same body GET /media/{key}/link answers (a presigned URL is signed anew)
        same = client.get(f"/media/{key}/link").json()
        assert {**same, "direct_url": None} == {**link, "direct_url": None}


def test_links_reach_nodes_inside_records_and_non_images(served: Served
                                                         ) -> None:
    client, _, _ = served
    [rec] = _answer(client, SHAPE)["result"]
    mug, cloud = rec["fields"]["u"], rec["fields"]["v"]
    assert [m["key"] for m in mug["media_links"]] == mug["media"]  # the synset's renders
    [link] = cloud["media_links"]
    assert cloud["type"] == "PointCloud" and link["thumbnail_url"] is None
    assert not link["mime"].startswith("image/")
    assert hashlib.sha256(client.get(link["url"]).content).hexdigest() == link["key"]


def test_opt_out_gives_the_keys_only(served: Served) -> None:
    client, _, _ = served
    plain = _answer(client, RENDERS, media_links=False)
    assert plain["result"] and all("media_links" not in v and v["media"]
                                   for v in plain["result"])
    bad = client.post("/rql", json={"program": RENDERS, "media_links": "sometimes"})
    assert bad.status_code == 422 and "media_links" in bad.text


def test_python_client_reads_and_downloads_links(served: Served) -> None:
    """Through a real ``robobrain serve`` process on the same data dir and media store."""
    from fixtures_api import start_server, stop_server

    _, settings, env = served
    proc, url = start_server(settings.data_dir, env=env)
    try:
        _client_reads_and_downloads(url, settings)
    finally:
        stop_server(proc)


def _client_reads_and_downloads(url: str, settings: Settings) -> None:
    with RoboBrainClient(url) as rb:
        answer = rb.query(RENDERS)
        links = answer.media_links
        assert set(links) == {k for n in answer.nodes for k in n.media}
        for node in answer.nodes:
            [link] = node.media_links
            assert isinstance(link, MediaLink) and link.mime == "image/png"
            body = rb.download(link)  # presigned straight from S3, or through the API
            assert hashlib.sha256(body).hexdigest() == link.key
            assert rb.download(link, direct=False) == body
            assert (link.direct_url is not None) == settings.media.startswith("s3://")
        assert all(not n.media_links for n in rb.query(RENDERS, media_links=False).nodes)


def test_a_key_the_store_lacks_is_marked_missing_and_the_answer_stands(tmp_path: Path) -> None:
    from engine.media import open_media

    settings = Settings(data_dir=tmp_path / "data", starter_knowledge="none")
    store = open_media(settings)
    have = store.put(b"\x89PNG not really", mime="image/png").key
    gone = "0" * 64
    answer = {"result": [{"kind": "node", "handle": "a", "media": [have, gone]},
                         {"kind": "node", "handle": "b", "media": []}, 3, "x"]}
    assert link_answer(answer, store) == 2
    first, second = answer["result"][0]["media_links"]
    assert first["key"] == have and first["mime"] == "image/png" and first["size"] == 15
    assert second == {"key": gone, "missing": True}
    assert "media_links" not in answer["result"][1]
    assert "media_links_truncated" not in answer
    with RoboBrainClient("http://127.0.0.1:9") as rb:  # refused before any request
        with pytest.raises(Exception, match=f"media {gone} cannot be downloaded"):
            rb.download(MediaLink.of(second))


def test_past_the_key_budget_nodes_keep_keys_and_the_answer_says_so(tmp_path: Path) -> None:
    from engine.media import open_media

    store = open_media(Settings(data_dir=tmp_path / "data", starter_knowledge="none"))
    keys = [store.put(bytes([i]) * 10).key for i in range(3)]
    answer = {"result": [{"kind": "node", "handle": f"n{i}", "media": [k]}
                         for i, k in enumerate(keys)]}
    assert link_answer(answer, store, max_keys=2) == 2
    assert [("media_links" in n) for n in answer["result"]] == [True, True, False]
    assert answer["media_links_truncated"] is True


def test_links_are_cached_per_key_and_presigned_ones_renewed(tmp_path: Path) -> None:
    from collections import OrderedDict

    from api.media_links import link_of
    from engine.media import MediaNotFound, open_media

    settings = Settings(data_dir=tmp_path / "data", starter_knowledge="none")
    store = open_media(settings)
    key = store.put(b"some bytes", mime="text/plain").key
    cache: OrderedDict[str, Any] = OrderedDict()
    first = link_of(store, key, cache=cache)
    assert first["thumbnail_url"] is None and first["direct_url"] is None
    for f in (settings.data_dir / "media").rglob(f"{key}*"):
        f.unlink()  # gone from the store: the cached link is served without asking it
    assert link_of(store, key, cache=cache) == first
    with pytest.raises(MediaNotFound):
        link_of(store, key)  # uncached: the store is asked
    # a presigned URL past half its lifetime is signed anew (here: the store is asked again)
    cache[key] = {**first, "direct_url": "http://s3.example/x?X-Amz-Signature=1", "_at": -1e9}
    with pytest.raises(MediaNotFound):
        link_of(store, key, cache=cache, presign_expires_s=3600)
