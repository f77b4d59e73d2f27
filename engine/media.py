"""Media store: content-addressed blobs (images, point clouds, weights) referenced from nodes.

Nodes carry media *keys*, never bytes: a key is the sha256 hex digest of the content, so the
same bytes uploaded twice are stored once and a key always names exactly one content. Two
backends share the ``MediaStore`` protocol: a local directory (the embedded default) and S3
(``engine.media_s3``, for deployments; MinIO or any S3-compatible server works too).

Uploads stream: the body is copied in chunks to a temporary file while it is hashed and
measured, so a big file is never held in memory and an oversized one is refused (and nothing is
written) as soon as it crosses ``media_max_bytes``.

There is deliberately no ``delete``: the KB (the single source of truth) references media by
key in feeds it never forgets, so removing a blob would break rebuilds. Reclaiming unreferenced
blobs needs a garbage collector that scans the KB; it is not part of the store.

Example::

    store = open_media(settings)
    obj = store.put(open("mug.jpg", "rb"), filename="mug.jpg")  # MediaObject(key, size, mime)
    with store.open(obj.key) as f:
        head = f.read(16)
"""

from __future__ import annotations

import hashlib
import io
import json
import mimetypes
import os
import re
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO, Protocol, runtime_checkable
from urllib.parse import urlsplit

if TYPE_CHECKING:
    from engine.settings import Settings

__all__ = [
    "CHUNK_BYTES",
    "DEFAULT_MIME",
    "InvalidMediaKey",
    "LocalMediaStore",
    "MediaBackendError",
    "MediaConfigError",
    "MediaError",
    "MediaNotFound",
    "MediaObject",
    "MediaStore",
    "MediaTooLarge",
    "detect_mime",
    "open_media",
    "parse_s3_url",
]

CHUNK_BYTES = 1024 * 1024
"""Bytes read per step while hashing / spooling an upload."""

DEFAULT_MIME = "application/octet-stream"
_SNIFF_BYTES = 32
_KEY_RE = re.compile(r"^[0-9a-f]{64}\Z")
_MIME_RE = re.compile(r"^[a-z0-9][a-z0-9!#$&^_.+-]*/[a-z0-9][a-z0-9!#$&^_.+-]*\Z")
_BUCKET_RE = re.compile(r"^[a-z0-9][a-z0-9.-]{1,61}[a-z0-9]\Z")


# --------------------------------------------------------------------------- errors


class MediaError(Exception):
    """Root of the media store's errors; ``http_status`` is what the API answers."""

    http_status = 500


class MediaTooLarge(MediaError):
    """An upload is bigger than ``media_max_bytes``; nothing was stored."""

    http_status = 413

    def __init__(self, limit: int, seen: int, filename: str | None = None) -> None:
        self.limit = limit
        self.seen = seen
        self.filename = filename
        what = f"media object {filename!r}" if filename else "media object"
        super().__init__(
            f"{what} is larger than the media size limit of {limit} bytes (read {seen} bytes "
            f"before stopping); nothing was stored. Send a smaller file, or raise the limit "
            f"with ROBOBRAIN_MEDIA_MAX_BYTES (settings.media_max_bytes)."
        )


class MediaNotFound(MediaError, LookupError):
    """No object is stored under the key."""

    http_status = 404

    def __init__(self, key: str) -> None:
        self.key = key
        super().__init__(f"no media object with key {key!r}")


class InvalidMediaKey(MediaError, ValueError):
    """A key that is not a sha256 hex digest (also what keeps paths out of keys)."""

    http_status = 400

    def __init__(self, key: object) -> None:
        self.key = key
        super().__init__(
            f"invalid media key {key!r}: a key is the sha256 of the content, "
            f"64 lowercase hex characters"
        )


class MediaConfigError(MediaError, ValueError):
    """The ``media`` setting or a MIME type given by the caller cannot be used."""

    http_status = 400


class MediaBackendError(MediaError):
    """The object store failed or is unreachable (S3 endpoint, bucket, credentials)."""

    http_status = 502


# --------------------------------------------------------------------------- protocol


@dataclass(frozen=True)
class MediaObject:
    """What the store knows about one stored blob."""

    key: str
    size: int
    mime: str


@runtime_checkable
class MediaStore(Protocol):
    """Content-addressed blob store shared by the local and S3 backends."""

    def put(
        self, stream: BinaryIO | bytes, filename: str | None = None, mime: str | None = None
    ) -> MediaObject:
        """Store the content of ``stream`` (read in chunks) and return its object.

        ``filename`` only helps MIME detection; ``mime`` overrides detection. Storing bytes
        that are already there writes nothing and returns the stored object (first MIME wins).
        Raises ``MediaTooLarge`` past the size limit, with nothing written.
        """
        ...

    def open(self, key: str) -> BinaryIO:
        """A binary stream of the content (a context manager; read it in chunks)."""
        ...

    def exists(self, key: str) -> bool:
        """Whether an object is stored under ``key``."""
        ...

    def stat(self, key: str) -> MediaObject:
        """Size and MIME type of a stored object; ``MediaNotFound`` if there is none."""
        ...

    def url(self, key: str) -> str | None:
        """A URL a client can GET the content from: presigned on S3, ``file://`` locally."""
        ...

    def link(self, key: str) -> tuple[MediaObject, str | None]:
        """``stat`` and ``url`` in one look-up (on S3 one HEAD, not one per call)."""
        ...


# --------------------------------------------------------------------------- helpers


def check_key(key: object) -> str:
    """Return ``key`` if it is a sha256 hex digest, else raise ``InvalidMediaKey``."""
    if not isinstance(key, str) or not _KEY_RE.match(key):
        raise InvalidMediaKey(key)
    return key


def _sniff(head: bytes) -> str | None:
    """MIME type of common image formats from their magic bytes."""
    if head.startswith(b"\x89PNG\r\n\x1a\n"):
        return "image/png"
    if head.startswith(b"\xff\xd8\xff"):
        return "image/jpeg"
    if head.startswith((b"GIF87a", b"GIF89a")):
        return "image/gif"
    if head[:4] == b"RIFF" and head[8:12] == b"WEBP":
        return "image/webp"
    if head.startswith((b"II*\x00", b"MM\x00*")):
        return "image/tiff"
    if head[:2] == b"BM" and len(head) >= 14 and head[6:10] == b"\x00\x00\x00\x00":
        return "image/bmp"  # 'BM' alone is too weak: the 4 reserved header bytes are zero
    return None


def detect_mime(head: bytes, filename: str | None = None, declared: str | None = None) -> str:
    """Pick the MIME type of an upload.

    Order: a declared type (unless it is the generic ``application/octet-stream``), then the
    content's magic bytes (images), then the filename's extension (stdlib ``mimetypes``), then
    ``application/octet-stream``. ``head`` is the first bytes of the content (32 are enough).

    >>> detect_mime(b"\\x89PNG\\r\\n\\x1a\\n....", "photo.txt")
    'image/png'
    """
    if declared:
        mime = declared.split(";", 1)[0].strip().lower()
        if not _MIME_RE.match(mime):
            raise MediaConfigError(
                f"invalid MIME type {declared!r}: expected type/subtype, e.g. 'image/png'"
            )
        if mime != DEFAULT_MIME:
            return mime
    sniffed = _sniff(head)
    if sniffed:
        return sniffed
    if filename:
        guessed, _ = mimetypes.guess_type(filename, strict=False)
        if guessed:
            return guessed
    return DEFAULT_MIME


@dataclass(frozen=True)
class Spooled:
    """An upload copied to a temporary file: where, its key, size and first bytes."""

    path: Path
    key: str
    size: int
    head: bytes


@contextmanager
def spool(
    stream: BinaryIO | bytes,
    *,
    max_bytes: int,
    chunk_bytes: int = CHUNK_BYTES,
    tmp_dir: Path | None = None,
    filename: str | None = None,
) -> Iterator[Spooled]:
    """Copy ``stream`` to a temp file in chunks, hashing and measuring as it goes.

    The temp file is removed when the block ends (the backend moves or uploads it before).
    Memory use is one chunk, whatever the size. Raises ``MediaTooLarge`` as soon as more than
    ``max_bytes`` have been read, without reading the rest.
    """
    if isinstance(stream, bytes | bytearray | memoryview):
        stream = io.BytesIO(stream)
    if tmp_dir is not None:
        tmp_dir.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix="upload-", suffix=".part", dir=tmp_dir)
    path = Path(name)
    try:
        digest = hashlib.sha256()
        size = 0
        head = b""
        with os.fdopen(fd, "wb") as out:
            while True:
                chunk = stream.read(chunk_bytes)
                if not chunk:
                    break
                size += len(chunk)
                if size > max_bytes:
                    raise MediaTooLarge(max_bytes, size, filename)
                if len(head) < _SNIFF_BYTES:
                    head += chunk[: _SNIFF_BYTES - len(head)]
                digest.update(chunk)
                out.write(chunk)
        yield Spooled(path, digest.hexdigest(), size, head)
    finally:
        path.unlink(missing_ok=True)


# --------------------------------------------------------------------------- local backend


class LocalMediaStore:
    """Blobs under a directory: ``root/ab/<key>`` plus a ``<key>.json`` sidecar (MIME, size).

    Writes are atomic: the upload is spooled into ``root/.tmp`` and renamed into place, so a
    reader never sees half a file and a crash leaves only a temp file behind.
    """

    def __init__(self, root: Path, *, max_bytes: int, chunk_bytes: int = CHUNK_BYTES) -> None:
        self.root = Path(root)
        self.max_bytes = max_bytes
        self.chunk_bytes = chunk_bytes

    def __repr__(self) -> str:
        return f"LocalMediaStore({str(self.root)!r})"

    def _path(self, key: str) -> Path:
        key = check_key(key)
        return self.root / key[:2] / key

    def put(
        self, stream: BinaryIO | bytes, filename: str | None = None, mime: str | None = None
    ) -> MediaObject:
        """Store a blob; see ``MediaStore.put``."""
        declared = detect_mime(b"", None, mime) if mime else None  # validate before reading
        with spool(
            stream,
            max_bytes=self.max_bytes,
            chunk_bytes=self.chunk_bytes,
            tmp_dir=self.root / ".tmp",
            filename=filename,
        ) as up:
            final = self._path(up.key)
            if final.exists():
                return self.stat(up.key)
            obj = MediaObject(up.key, up.size, detect_mime(up.head, filename, declared))
            final.parent.mkdir(parents=True, exist_ok=True)
            meta_tmp = up.path.with_suffix(".json")
            try:
                meta_tmp.write_text(json.dumps({"mime": obj.mime, "size": obj.size}))
                os.replace(meta_tmp, final.with_suffix(".json"))  # sidecar first, then blob
            finally:
                meta_tmp.unlink(missing_ok=True)
            os.chmod(up.path, 0o644)
            os.replace(up.path, final)
            return obj

    def open(self, key: str) -> BinaryIO:
        """Open the blob for reading."""
        try:
            return self._path(key).open("rb")
        except FileNotFoundError:
            raise MediaNotFound(key) from None

    def exists(self, key: str) -> bool:
        """Whether the blob is stored."""
        return self._path(key).is_file()

    def stat(self, key: str) -> MediaObject:
        """Size and MIME type of a stored blob."""
        path = self._path(key)
        try:
            size = path.stat().st_size
        except FileNotFoundError:
            raise MediaNotFound(key) from None
        try:
            mime = json.loads(path.with_suffix(".json").read_text())["mime"]
        except (OSError, ValueError, KeyError):  # sidecar lost (e.g. blobs copied by hand)
            with path.open("rb") as f:
                mime = detect_mime(f.read(_SNIFF_BYTES))
        return MediaObject(key, size, mime)

    def url(self, key: str) -> str | None:
        """A ``file://`` URL of the blob (readable by local clients only)."""
        path = self._path(key)
        if not path.is_file():
            raise MediaNotFound(key)
        return path.resolve().as_uri()

    def link(self, key: str) -> tuple[MediaObject, str | None]:
        """``stat`` and ``url`` together."""
        obj = self.stat(key)
        return obj, self._path(key).resolve().as_uri()


# --------------------------------------------------------------------------- factory


def parse_s3_url(spec: str) -> tuple[str, str]:
    """Split ``s3://bucket/prefix`` into ``(bucket, prefix)``; the prefix may be empty.

    >>> parse_s3_url("s3://robobrain/media/")
    ('robobrain', 'media')
    """
    parts = urlsplit(spec)
    bucket = parts.netloc
    if parts.scheme != "s3" or not bucket or parts.query or parts.fragment:
        raise MediaConfigError(
            f"invalid S3 media location {spec!r}: expected s3://bucket or s3://bucket/prefix"
        )
    if not _BUCKET_RE.match(bucket) or ".." in bucket:
        raise MediaConfigError(
            f"invalid S3 bucket name {bucket!r} in {spec!r}: 3-63 characters, lowercase "
            f"letters, digits, '.' and '-', starting and ending with a letter or digit"
        )
    return bucket, parts.path.strip("/")


def open_media(settings: Settings) -> MediaStore:
    """The media store the settings name: ``'file'`` (data_dir/media) or ``s3://bucket/prefix``.

    S3 connection details come from ``settings.s3_*``; without explicit credentials boto3's own
    chain (instance role, ~/.aws) applies.
    """
    spec = settings.media.strip()
    if spec == "file":
        return LocalMediaStore(settings.data_dir / "media", max_bytes=settings.media_max_bytes)
    if spec.startswith("s3:"):
        bucket, prefix = parse_s3_url(spec)
        from engine.media_s3 import S3MediaStore  # boto3 is imported only when S3 is used

        return S3MediaStore.from_settings(settings, bucket, prefix)
    raise MediaConfigError(
        f"unknown media store {settings.media!r} (ROBOBRAIN_MEDIA): use 'file' for "
        f"data_dir/media or s3://bucket/prefix"
    )
