"""Publishing knowledge with media: the media by content key first, then one native feed
through the KB, like any partner's. Why here: ingest sources (pybullet's models) and the
learners (``learners.publish``, which builds parameter feeds on top) publish the same way,
and DESIGN's layers let both use ingest.

npz arrays are written so their bytes depend only on the arrays (fixed zip timestamps,
sorted names): the sha256 media key then names the content, and the same content publishes
the same feed (a KB no-op).
"""

from __future__ import annotations

import io
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from ingest.parser import ParsedFeed, submit_feeds, validate

if TYPE_CHECKING:
    from engine.media import MediaStore
    from engine.runtime import Engine

__all__ = ["KBSink", "NPZ_MIME", "Publication", "PublishError", "Published", "Sink",
           "load_npz", "media_filename", "npz_bytes", "publish"]

NPZ_MIME = "application/x-npz"
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)


class PublishError(ValueError):
    """A publication that cannot land (the media store or the KB refused it), with why."""


def npz_bytes(arrays: Mapping[str, np.ndarray]) -> bytes:
    """The arrays as npz bytes that depend only on their names, dtypes, shapes and values.

    ``numpy.savez`` stamps the current time into the zip, so the same weights would get a
    new content key on every run; this writes the same ``.npy`` members with a fixed time.
    """
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for name in sorted(arrays):
            member = io.BytesIO()
            np.lib.format.write_array(member, np.ascontiguousarray(arrays[name]),
                                      allow_pickle=False)
            zf.writestr(zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_TIME), member.getvalue())
    return buf.getvalue()


def load_npz(data: bytes) -> dict[str, np.ndarray]:
    """The arrays of npz bytes (what a planner does with ``numpy.load`` directly)."""
    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        return {name: z[name] for name in z.files}


@dataclass(frozen=True)
class Publication:
    """A feed ready to submit and the media it references (key -> npz bytes; ``mime`` names
    the type of any blob that is not npz, e.g. a heatmap PNG)."""

    source: str
    trust_prior: float
    feed: dict[str, Any]
    media: dict[str, bytes]
    handles: tuple[str, ...]
    mime: Mapping[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class Published:
    """Where a publication went: the feed's KB id and the Parameters handles."""

    feed_id: str
    created: bool
    handles: tuple[str, ...]
    status: str


class Sink(Protocol):
    """Where publications go: the local KB, or a RoboBrain server through its client."""

    def put_media(self, key: str, data: bytes, mime: str = NPZ_MIME) -> None:
        """Store one blob of type ``mime``; it must land under ``key`` (its sha256)."""
        ...

    def ensure_trust(self, source: str, prior: float) -> None:
        """Give ``source`` its prior trust unless one is already set."""
        ...

    def submit(self, feed: dict[str, Any]) -> Published:
        """Submit the feed (validated against the media store) and apply it if the sink can."""
        ...


class KBSink:
    """Publishes into an Engine's KB (the same path as ``robobrain ingest``) and drains it."""

    def __init__(self, engine: Engine, media: MediaStore, *, apply: bool = True) -> None:
        self.engine = engine
        self.media = media
        self.apply = apply

    def put_media(self, key: str, data: bytes, mime: str = NPZ_MIME) -> None:
        obj = self.media.put(data, filename=media_filename(mime), mime=mime)
        if obj.key != key:
            raise PublishError(f"media store returned key {obj.key} for content {key}")

    def ensure_trust(self, source: str, prior: float) -> None:
        if source in self.engine.kb.trust():
            return  # an operator (or an earlier run) set it: the prior does not override
        body = {"source": source, "trust": prior, "user": source, "nonce": "producer-prior"}
        self.engine.kb.submit("trust", body, source=source, meta={"via": "learners"})

    def submit(self, feed: dict[str, Any]) -> Published:
        from ingest.media import attach_media

        parsed = attach_media(ParsedFeed(validate(feed), "native", None), self.media)
        [sub] = submit_feeds(self.engine.kb, [parsed])
        if self.apply:
            self.engine.drain()
        doc = self.engine.kb.get(sub.id)
        status = doc.status if doc is not None else "unknown"
        if status == "rejected":
            raise PublishError(f"the KB rejected feed {sub.id}: {doc.reason if doc else ''}")
        return Published(sub.id, sub.created, (), status)


def publish(publication: Publication, sink: Sink) -> Published:
    """Media first, then the producer's trust prior, then the feed; returns where it went."""
    for key, blob in publication.media.items():
        sink.put_media(key, blob, publication.mime.get(key, NPZ_MIME))
    sink.ensure_trust(publication.source, publication.trust_prior)
    out = sink.submit(publication.feed)
    return Published(out.feed_id, out.created, publication.handles, out.status)


def media_filename(mime: str) -> str:
    """A file name whose extension matches ``mime`` (the media store keeps it)."""
    return {"image/png": "image.png", "image/gif": "image.gif"}.get(mime, "parameters.npz")
