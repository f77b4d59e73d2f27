"""Feeds carry media: files are uploaded first and referenced by content key, on the local
store and on a real S3 API (moto_server); legacy feeds' media fields too."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest
from fixtures_core import LEGACY_EXAMPLE
from typer.testing import CliRunner

from api.cli import EXIT_INVALID, app
from engine.kb import KB
from engine.media import open_media
from engine.settings import Settings

PNG = b"\x89PNG\r\n\x1a\n" + b"\x00" * 64


@pytest.fixture(params=["file", "s3"])
def media_env(request, tmp_path, monkeypatch) -> dict:
    """CLI options + environment for one media backend."""
    if request.param == "file":
        return {"media": "file"}
    s3 = request.getfixturevalue("s3_server")
    prefix = request.getfixturevalue("s3_prefix")
    monkeypatch.setenv("ROBOBRAIN_S3_ENDPOINT_URL", s3.endpoint_url)
    monkeypatch.setenv("ROBOBRAIN_S3_ACCESS_KEY_ID", s3.access_key_id)
    monkeypatch.setenv("ROBOBRAIN_S3_SECRET_ACCESS_KEY", s3.secret_access_key)
    return {"media": f"s3://{s3.bucket}/{prefix}"}


def invoke(data: Path, media: str, *args: str):
    return CliRunner().invoke(app, ["--data-dir", str(data), "--media", media, *args],
                              catch_exceptions=False)


def test_legacy_media_uploaded_and_keyed(tmp_path, media_env):
    media_dir = tmp_path / "files"
    media_dir.mkdir()
    blobs = {"shoe_.jpg": PNG + b"1", "shoe_12_1.jpg_cr.jpg": PNG + b"2"}
    for name, content in blobs.items():
        (media_dir / name).write_bytes(content)
    feed = tmp_path / "legacy.json"
    feed.write_text(json.dumps(LEGACY_EXAMPLE))
    data = tmp_path / "data"
    result = invoke(data, media_env["media"], "ingest", str(feed), "--media-dir", str(media_dir))
    assert result.exit_code == 0, result.output

    kb = KB(data / "kb.sqlite")
    [doc] = kb.list_documents()
    kb.close()
    refs = {n.get("handle") or n["ref"]: n["media"][0] for n in doc.body["nodes"]
            if n.get("media")}
    # shoe_12_1.jpg_cr.jpg is the #$heatmap_12 hashtag's own media (as in the original)
    nodes = {"shoe_.jpg": "media:shoe_.jpg", "shoe_12_1.jpg_cr.jpg": "heatmap_12"}
    for name, content in blobs.items():
        ref = refs[nodes[name]]
        assert ref["key"] == hashlib.sha256(content).hexdigest()
        assert ref["mime"] == "image/png" and ref["uri"] == name  # sniffed, back pointer kept
    store = open_media(Settings(data_dir=data, media=media_env["media"]))
    for content in blobs.values():
        with store.open(hashlib.sha256(content).hexdigest()) as f:
            assert f.read() == content


def test_missing_media_file_rejects_the_feed(tmp_path, media_env):
    feed = tmp_path / "legacy.json"
    feed.write_text(json.dumps(LEGACY_EXAMPLE))
    data = tmp_path / "data"
    result = invoke(data, media_env["media"], "ingest", str(feed), "--media-dir", str(tmp_path))
    assert result.exit_code == EXIT_INVALID
    assert "media file 'shoe_.jpg' not found" in result.stderr
    kb = KB(data / "kb.sqlite")
    assert kb.counts() == {}
    kb.close()


def test_unknown_media_key_rejects_the_feed(tmp_path, media_env):
    feed = {"source": "lab", "nodes": [{"handle": "cup", "name": "cup", "media": [
        {"key": "ab" * 32}]}]}
    path = tmp_path / "f.json"
    path.write_text(json.dumps(feed))
    result = invoke(tmp_path / "data", media_env["media"], "ingest", str(path))
    assert result.exit_code == EXIT_INVALID
    assert "nodes.0.media.0.key" in result.stderr and "upload it first" in result.stderr
