"""Media store conformance: the same tests on the local directory and on S3 (moto_server)."""

from __future__ import annotations

import hashlib
import io
import random
import tracemalloc
import urllib.request
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from boto3.s3.transfer import TransferConfig

from engine.media import (
    InvalidMediaKey,
    LocalMediaStore,
    MediaBackendError,
    MediaConfigError,
    MediaError,
    MediaNotFound,
    MediaObject,
    MediaStore,
    MediaTooLarge,
    detect_mime,
    open_media,
    parse_s3_url,
)
from engine.media_s3 import S3MediaStore
from engine.settings import Settings

MiB = 1024 * 1024
PNG = b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(32)
JPEG = b"\xff\xd8\xff\xe0\x00\x10JFIF\x00" + bytes(32)
GIF = b"GIF89a\x01\x00\x01\x00" + bytes(32)
WEBP = b"RIFF\x24\x00\x00\x00WEBPVP8 " + bytes(32)
TIFF = b"II*\x00\x08\x00\x00\x00" + bytes(32)
BMP = b"BM\x3a\x00\x00\x00\x00\x00\x00\x00\x36\x00\x00\x00" + bytes(32)


class Generated(io.RawIOBase):
    """A non-seekable stream of ``n`` pseudo-random bytes made on demand (never all in memory);
    it hashes what it hands out, so a test knows the expected key without holding the data."""

    def __init__(self, n: int, seed: int = 0) -> None:
        self.left = n
        self.rng = random.Random(seed)
        self.sha = hashlib.sha256()

    def readable(self) -> bool:
        return True

    def readinto(self, buf: Any) -> int:
        k = min(len(buf), self.left)
        if k == 0:
            return 0
        data = self.rng.randbytes(k)
        buf[:k] = data
        self.sha.update(data)
        self.left -= k
        return k


@dataclass
class Backend:
    """One backend under test: how to make a store and how to list what it wrote."""

    name: str
    make: Callable[..., MediaStore]
    listing: Callable[[], list[str]]  # every file / object the backend wrote, temp files too
    blobs: Callable[[], list[str]]  # stored blobs only


@pytest.fixture(params=["file", "s3"])
def backend(request: pytest.FixtureRequest, tmp_path: Path) -> Backend:
    """The media store conformance fixture: each test runs once per backend."""
    if request.param == "file":
        root = tmp_path / "media"

        def make_local(**kw: Any) -> MediaStore:
            kw.setdefault("max_bytes", 16 * MiB)
            return LocalMediaStore(root, **kw)

        def files() -> list[str]:
            return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())

        return Backend(
            "file", make_local, files, lambda: [f for f in files() if not f.endswith(".json")]
        )

    s3 = request.getfixturevalue("s3_server")
    prefix = request.getfixturevalue("s3_prefix")
    client = request.getfixturevalue("s3_client")

    def make_s3(**kw: Any) -> MediaStore:
        kw.setdefault("max_bytes", 16 * MiB)
        return S3MediaStore(client, s3.bucket, prefix, **kw)

    def objects() -> list[str]:
        pages = client.get_paginator("list_objects_v2").paginate(
            Bucket=s3.bucket, Prefix=prefix + "/"
        )
        return sorted(o["Key"] for page in pages for o in page.get("Contents", []))

    return Backend("s3", make_s3, objects, objects)


def sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def read_all(store: MediaStore, key: str, chunk: int = 64 * 1024) -> bytes:
    out = bytearray()
    with store.open(key) as f:
        while block := f.read(chunk):
            out += block
    return bytes(out)


# --------------------------------------------------------------------------- conformance


def test_round_trip(backend: Backend) -> None:
    store = backend.make()
    assert isinstance(store, MediaStore)
    data = b"a point cloud, pretend" * 100
    obj = store.put(io.BytesIO(data), filename="cloud.txt")
    assert obj == MediaObject(sha(data), len(data), "text/plain")
    assert store.exists(obj.key)
    assert store.stat(obj.key) == obj
    assert read_all(store, obj.key) == data


def test_put_accepts_bytes(backend: Backend) -> None:
    store = backend.make()
    obj = store.put(PNG)
    assert (obj.key, obj.mime) == (sha(PNG), "image/png")
    assert read_all(store, obj.key) == PNG


def test_content_addressing_stores_once(backend: Backend) -> None:
    store = backend.make()
    data = b"same bytes from two feeds"
    first = store.put(io.BytesIO(data), filename="a.txt")
    second = store.put(io.BytesIO(data), filename="b.bin", mime="application/x-other")
    assert first.key == second.key == sha(data)
    assert second == first  # already stored: nothing rewritten, the first MIME type stays
    assert len(backend.blobs()) == 1
    other = store.put(io.BytesIO(data + b"!"))
    assert other.key != first.key
    assert len(backend.blobs()) == 2


def test_size_limit_error_and_nothing_written(backend: Backend) -> None:
    store = backend.make(max_bytes=1000, chunk_bytes=256)
    with pytest.raises(MediaTooLarge) as info:
        store.put(io.BytesIO(b"x" * 1001), filename="big.bin")
    err = info.value
    assert (err.limit, err.filename) == (1000, "big.bin")
    assert err.seen > 1000
    assert err.http_status == 413
    msg = str(err)
    assert "'big.bin'" in msg and "1000 bytes" in msg and "ROBOBRAIN_MEDIA_MAX_BYTES" in msg
    assert backend.listing() == []  # no blob, no sidecar, no temp file
    exact = store.put(io.BytesIO(b"x" * 1000))  # the limit itself is allowed
    assert exact.size == 1000


def test_size_limit_stops_reading(backend: Backend) -> None:
    store = backend.make(max_bytes=MiB, chunk_bytes=64 * 1024)
    stream = Generated(1024 * MiB)  # 1 GiB: must be refused after about one MiB
    with pytest.raises(MediaTooLarge):
        store.put(stream)
    assert stream.left >= 1024 * MiB - (MiB + 64 * 1024)  # read at most limit + one chunk
    assert backend.listing() == []


def test_streaming_bigger_than_chunk(backend: Backend) -> None:
    chunk = 64 * 1024
    size = 7 * MiB + 123
    store = backend.make(chunk_bytes=chunk)
    store.put(b"warm-up")  # boto3 loads its models on first use; do not count them
    stream = Generated(size, seed=7)
    tracemalloc.start()
    try:
        obj = store.put(stream, filename="weights.bin")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert obj.key == stream.sha.hexdigest()
    assert obj.size == size
    # Local: about one chunk. S3: botocore also reads 1 MiB blocks to sign the payload (per
    # part in flight for multipart uploads), so bounded by the transfer concurrency, not size.
    assert peak < size / 2, f"upload held {peak} of {size} bytes: not streamed"
    digest, n = hashlib.sha256(), 0
    with store.open(obj.key) as f:
        while block := f.read(chunk):
            assert len(block) <= chunk
            digest.update(block)
            n += len(block)
    assert (digest.hexdigest(), n) == (obj.key, size)


@pytest.mark.parametrize(
    ("data", "filename", "declared", "expected"),
    [
        (PNG, None, None, "image/png"),
        (JPEG, "photo.bin", None, "image/jpeg"),  # magic bytes beat the extension
        (GIF, "anim.gif", None, "image/gif"),
        (WEBP, None, None, "image/webp"),
        (TIFF, None, None, "image/tiff"),
        (BMP, None, None, "image/bmp"),
        (b"just text", "notes.txt", None, "text/plain"),
        (b'{"a": 1}', "params.json", None, "application/json"),
        (b"VERSION .7\nFIELDS x y z", "scan.pcd", None, "application/octet-stream"),
        (b"no name", None, None, "application/octet-stream"),
        (b"{}", "x.txt", "application/json; charset=utf-8", "application/json"),
        (PNG, "x.png", "application/octet-stream", "image/png"),  # generic type: detect
    ],
)
def test_mime_detection(
    backend: Backend, data: bytes, filename: str | None, declared: str | None, expected: str
) -> None:
    store = backend.make()
    obj = store.put(io.BytesIO(data), filename=filename, mime=declared)
    assert obj.mime == expected
    assert store.stat(obj.key).mime == expected  # kept with the object


def test_invalid_declared_mime_writes_nothing(backend: Backend) -> None:
    store = backend.make()
    with pytest.raises(MediaConfigError, match="invalid MIME type"):
        store.put(io.BytesIO(b"data"), mime="not a mime")
    assert backend.listing() == []


def test_url_fetch_returns_bytes(backend: Backend) -> None:
    store = backend.make()
    data = JPEG + b"pixels" * 1000
    obj = store.put(io.BytesIO(data), filename="mug.jpg")
    url = store.url(obj.key)
    assert url is not None
    with urllib.request.urlopen(url, timeout=10) as resp:
        assert resp.read() == data
    if backend.name == "s3":
        assert "X-Amz-Signature=" in url and "X-Amz-Expires=3600" in url
    else:
        assert url.startswith("file://")


def test_link_is_stat_and_url_in_one_look_up(backend: Backend) -> None:
    store = backend.make()
    obj = store.put(io.BytesIO(PNG), filename="mug.png")
    heads: list[str] = []
    if backend.name == "s3":  # count the requests the S3 store makes
        store.client.meta.events.register("before-call.s3.HeadObject",
                                          lambda **kw: heads.append(kw["event_name"]))
    linked, url = store.link(obj.key)
    assert linked == store.stat(obj.key) == obj
    assert url is not None and url.split("?")[0] == store.url(obj.key).split("?")[0]
    if backend.name == "s3":
        assert len(heads) == 3  # link, stat and url: one HEAD each
    from api.media_links import link_of  # what every answer with media keys calls

    heads.clear()
    assert link_of(store, obj.key)["size"] == obj.size
    assert len(heads) == (1 if backend.name == "s3" else 0)
    with pytest.raises(MediaNotFound):
        store.link(sha(b"never stored"))


def test_missing_and_invalid_keys(backend: Backend) -> None:
    store = backend.make()
    missing = sha(b"never stored")
    assert not store.exists(missing)
    for op in (store.open, store.stat, store.url, store.link):
        with pytest.raises(MediaNotFound) as info:
            op(missing)
        assert info.value.http_status == 404 and missing in str(info.value)
    for bad in ("../../etc/passwd", missing.upper(), missing[:-1], ""):
        with pytest.raises(InvalidMediaKey):
            store.exists(bad)
        with pytest.raises(InvalidMediaKey):
            store.open(bad)


# --------------------------------------------------------------------------- S3 specifics


def test_s3_large_upload_is_multipart(s3_server: Any, s3_client: Any, s3_prefix: str) -> None:
    client = s3_client
    five = 5 * MiB  # the smallest part S3 accepts
    store = S3MediaStore(
        client,
        s3_server.bucket,
        s3_prefix,
        max_bytes=64 * MiB,
        transfer_config=TransferConfig(multipart_threshold=five, multipart_chunksize=five),
    )
    stream = Generated(2 * five + 1000, seed=3)
    obj = store.put(stream)
    head = client.head_object(Bucket=s3_server.bucket, Key=store.object_key(obj.key))
    assert head["ETag"].strip('"').endswith("-3")  # three parts
    assert head["Metadata"]["sha256"] == obj.key == stream.sha.hexdigest()
    assert hashlib.sha256(read_all(store, obj.key, MiB)).hexdigest() == obj.key


def test_s3_presign_lifetime_from_settings(s3_server: Any, s3_prefix: str) -> None:
    settings = Settings(
        media=f"s3://{s3_server.bucket}/{s3_prefix}",
        s3_endpoint_url=s3_server.endpoint_url,
        s3_access_key_id=s3_server.access_key_id,
        s3_secret_access_key=s3_server.secret_access_key,
        s3_presign_expires_s=60,
    )
    store = open_media(settings)
    assert isinstance(store, S3MediaStore)
    obj = store.put(b"x")
    url = store.url(obj.key)
    assert url and "X-Amz-Expires=60" in url and f"/{s3_prefix}/{obj.key}" in url


def test_s3_presigned_urls_use_public_endpoint(s3_server: Any, s3_prefix: str) -> None:
    public = s3_server.endpoint_url.replace("127.0.0.1", "localhost")
    settings = Settings(
        media=f"s3://{s3_server.bucket}/{s3_prefix}",
        s3_endpoint_url=s3_server.endpoint_url,
        s3_public_endpoint_url=public,
        s3_access_key_id=s3_server.access_key_id,
        s3_secret_access_key=s3_server.secret_access_key,
    )
    store = open_media(settings)
    obj = store.put(PNG)
    url = store.url(obj.key)
    assert url and url.startswith(f"{public}/{s3_server.bucket}/{s3_prefix}/{obj.key}?")
    with urllib.request.urlopen(url, timeout=10) as resp:
        assert resp.read() == PNG


def test_s3_missing_bucket_says_what_to_fix(s3_client: Any) -> None:
    store = S3MediaStore(s3_client, "no-such-bucket", max_bytes=MiB)
    with pytest.raises(MediaBackendError) as info:
        store.put(b"data")
    msg = str(info.value)
    assert "'no-such-bucket' does not exist" in msg and "ROBOBRAIN_MEDIA" in msg


def test_s3_unreachable_endpoint(tmp_path: Path) -> None:
    from fixtures_s3 import _free_port

    settings = Settings(
        media="s3://robobrain/media",
        s3_endpoint_url=f"http://127.0.0.1:{_free_port()}",
        s3_access_key_id="k",
        s3_secret_access_key="s",
    )
    store = open_media(settings)
    with pytest.raises(MediaBackendError, match="cannot reach the S3 endpoint"):
        store.put(b"data")


# --------------------------------------------------------------------------- factory and units


def test_open_media_file_default(tmp_path: Path) -> None:
    store = open_media(Settings(data_dir=tmp_path, media_max_bytes=10))
    assert isinstance(store, LocalMediaStore)
    assert store.root == tmp_path / "media"
    assert store.max_bytes == 10
    obj = store.put(b"0123456789")
    assert (tmp_path / "media" / obj.key[:2] / obj.key).read_bytes() == b"0123456789"
    with pytest.raises(MediaTooLarge):
        store.put(b"0123456789A")


@pytest.mark.parametrize(
    ("spec", "bucket", "prefix"),
    [
        ("s3://robobrain/media", "robobrain", "media"),
        ("s3://robobrain", "robobrain", ""),
        ("s3://robo-brain.eu/a/b/", "robo-brain.eu", "a/b"),
    ],
)
def test_parse_s3_url(spec: str, bucket: str, prefix: str) -> None:
    assert parse_s3_url(spec) == (bucket, prefix)


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ("ftp://host/x", "unknown media store"),
        ("files", "unknown media store"),
        ("s3://", "expected s3://bucket"),
        ("s3:bucket", "expected s3://bucket"),
        ("s3://Bad_Bucket/x", "invalid S3 bucket name"),
        ("s3://ab/x", "invalid S3 bucket name"),
        ("s3://bucket/x?versionId=1", "expected s3://bucket"),
    ],
)
def test_open_media_rejects_bad_specs(spec: str, match: str) -> None:
    with pytest.raises(MediaConfigError, match=match) as info:
        open_media(Settings(media=spec))
    assert isinstance(info.value, MediaError) and isinstance(info.value, ValueError)


def test_detect_mime_units() -> None:
    assert detect_mime(b"BMW makes cars, not bitmaps") == "application/octet-stream"
    assert detect_mime(PNG, "x.txt") == "image/png"
    assert detect_mime(b"", "x.jpg") == "image/jpeg"
    assert detect_mime(b"", None, "IMAGE/PNG") == "image/png"
    with pytest.raises(MediaConfigError):
        detect_mime(b"", None, "png")
