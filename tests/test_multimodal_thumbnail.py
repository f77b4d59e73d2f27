"""GET /media/{key}/thumbnail: a small PNG of an image, made once per key and size."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from fastapi.testclient import TestClient
from fixtures_api import assert_envelope
from PIL import Image

from engine.settings import Settings


def _image(w: int, h: int, fmt: str = "PNG", mode: str = "RGB") -> bytes:
    rng = np.random.default_rng(w * h)
    img = Image.fromarray(rng.integers(0, 255, (h, w, len(mode)), dtype=np.uint8), mode)
    buf = io.BytesIO()
    img.save(buf, format=fmt)
    return buf.getvalue()


def _upload(client: TestClient, data: bytes, name: str, mime: str | None = None) -> str:
    files = {"file": (name, data, mime)} if mime else {"file": (name, data)}
    r = client.post("/media", files=files)
    assert r.status_code == 201, r.text
    return r.json()["key"]


def test_thumbnail_is_small_png_keeping_aspect_and_cached(client: TestClient,
                                                          api_settings: Settings) -> None:
    key = _upload(client, _image(300, 200), "wide.png")
    r = client.get(f"/media/{key}/thumbnail?size=96")
    assert r.status_code == 200 and r.headers["content-type"] == "image/png"
    assert r.headers["x-content-type-options"] == "nosniff"
    assert "immutable" in r.headers["cache-control"] and r.headers["etag"] == f'"{key}-96"'
    thumb = Image.open(io.BytesIO(r.content))
    assert thumb.format == "PNG" and thumb.size == (96, 64)
    cached = Path(api_settings.data_dir) / "thumbnails" / f"{key}-96.png"
    assert cached.read_bytes() == r.content  # made once, by content key
    again = client.get(f"/media/{key}/thumbnail?size=96")
    assert again.content == r.content
    default = Image.open(io.BytesIO(client.get(f"/media/{key}/thumbnail").content))
    assert default.size == (128, 85)


def test_jpeg_and_transparent_png_thumbnails(client: TestClient) -> None:
    jpeg = _upload(client, _image(640, 480, "JPEG"), "cam.jpg")
    thumb = Image.open(io.BytesIO(client.get(f"/media/{jpeg}/thumbnail?size=64").content))
    assert thumb.size == (64, 48) and thumb.mode == "RGB"
    rgba = _upload(client, _image(40, 80, mode="RGBA"), "alpha.png")
    thumb = Image.open(io.BytesIO(client.get(f"/media/{rgba}/thumbnail?size=32").content))
    assert thumb.size == (16, 32) and thumb.mode == "RGBA"


def test_thumbnail_errors_change_nothing(client: TestClient, api_settings: Settings) -> None:
    cache = Path(api_settings.data_dir) / "thumbnails"
    missing = "0" * 64
    assert_envelope(client.get(f"/media/{missing}/thumbnail"), 404, "not_found")
    npz = _upload(client, b"PK\x03\x04 not an image at all", "cloud.npz", "application/x-npz")
    body = assert_envelope(client.get(f"/media/{npz}/thumbnail"), 415, "unsupported_media_type")
    assert "not an image" in body["message"]
    broken = _upload(client, b"\x89PNG\r\n\x1a\n" + b"truncated", "broken.png", "image/png")
    body = assert_envelope(client.get(f"/media/{broken}/thumbnail"), 422, "validation_error")
    assert "does not decode" in body["message"]
    key = _upload(client, _image(20, 20), "small.png")
    for size in (8, 513, "big"):
        assert_envelope(client.get(f"/media/{key}/thumbnail?size={size}"), 422)
    assert not cache.exists() or not list(cache.iterdir())
