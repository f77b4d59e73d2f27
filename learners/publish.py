"""Publishing a producer's model as knowledge: a native feed plus npz arrays by content key
(the media-then-feed path itself is ingest.publish's, shared with ingest sources).

The arrays of each parameter set are written as one npz whose bytes depend only on the
arrays (fixed zip timestamps, sorted names), so its sha256 — the media key — names the
weights: the same model publishes the same handle and the same feed (a KB no-op), different
weights never share a handle. Media are uploaded before the feed that references them, then
the feed goes through the KB (or ``POST /feeds``) like any partner's: a learner never writes
the graph store.
"""

from __future__ import annotations

import hashlib
import time
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any

from ingest.errors import FeedError
from ingest.parser import validate
from ingest.publish import (
    NPZ_MIME,
    KBSink,
    Publication,
    Published,
    Sink,
    load_npz,
    media_filename,
    npz_bytes,
    publish,
)
from learners.producer import Model, Producer, ProducerError, check_model, check_producer

if TYPE_CHECKING:
    from api.client import RoboBrainClient

__all__ = ["ClientSink", "KBSink", "NPZ_MIME", "Publication", "Published", "Sink",
           "build_publication", "load_npz", "media_filename", "npz_bytes", "parameters_handle",
           "publish", "source_of"]

HASH_CHARS = 12


def source_of(producer_name: str) -> str:
    """The feed source (and trust key) of a producer: ``learner:<name>``."""
    return f"learner:{producer_name}"


def parameters_handle(producer_name: str, concept: str, media_key: str) -> str:
    """``<producer>.<concept>@<first 12 hex of the npz sha256>``, e.g. ``tpp.fragile@3f2a..``."""
    return f"{producer_name}.{concept}@{media_key[:HASH_CHARS]}"


def build_publication(producer: Producer, model: Model) -> Publication:
    """The native feed of ``model`` (one Parameters node + one edge per parameter set)."""
    check_producer(producer)
    check_model(model)
    run = datetime.fromtimestamp(model.trained_at, UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    nodes: list[dict[str, Any]] = []
    edges: list[dict[str, Any]] = []
    media: dict[str, bytes] = {}
    handles: list[str] = []
    concepts: dict[str, dict[str, Any]] = {}
    for ps in model.parameters:
        blob = npz_bytes(ps.arrays)
        key = hashlib.sha256(blob).hexdigest()
        media[key] = blob
        handle = parameters_handle(producer.name, ps.concept, key)
        handles.append(handle)
        props = {
            "learner": producer.name, "version": str(producer.version), "run": run,
            "trained_at": model.trained_at, "concept": ps.concept,
            "hyper": dict(model.config), "data": dict(model.data),
            "metrics": dict(model.metrics),
            "arrays": {n: {"shape": list(a.shape), "dtype": str(a.dtype)}
                       for n, a in sorted(ps.arrays.items())},
            "media_key": key, **dict(ps.props),
        }
        nodes.append({"ref": handle, "handle": handle, "type": "Parameters",
                      "name": f"{producer.name} {ps.concept}", "props": props,
                      "media": [{"key": key, "mime": NPZ_MIME, "show": False}]})
        concepts.setdefault(ps.concept, {"ref": ps.concept, "handle": ps.concept,
                                         "name": ps.concept_name or ps.concept,
                                         "type": ps.concept_type})
        edges.append({"src": ps.concept, "type": ps.edge, "dst": handle})
    feed = {
        "source": source_of(producer.name), "source_version": str(producer.version),
        "source_url": f"robobrain://learners/{producer.name}",
        "feed_type": "Learned Parameters",
        "created_at": run,
        "nodes": [*concepts.values(), *nodes], "edges": edges,
        "props": {"learner": producer.name, "run": run},
    }
    try:
        validate(feed)
    except FeedError as exc:
        raise ProducerError(f"{producer.name}: the published feed is invalid: {exc}") from None
    return Publication(source_of(producer.name), float(producer.trust_prior), feed, media,
                       tuple(handles))


class ClientSink:
    """Publishes to a running server: ``POST /media`` for each npz, then ``POST /feeds``.

    The server's API key needs the contribute role. The producer's trust prior is set like
    the ``KBSink`` sets it (only when the server has no trust for the source yet), through
    ``GET`` / ``PUT /admin/trust``, which needs an admin key. ``set_trust``: ``None`` sets it
    when the key may (a contribute-only key leaves it to the operator, and ``trust_note``
    says so), ``True`` requires it (a key that may not raises ``ProducerError``), ``False``
    never touches trust.
    """

    def __init__(self, client: RoboBrainClient, *, wait_s: float = 60.0,
                 set_trust: bool | None = None) -> None:
        self.client = client
        self.wait_s = wait_s
        self.set_trust = set_trust
        self.trust_note = ""

    def put_media(self, key: str, data: bytes, mime: str = NPZ_MIME) -> None:
        obj = self.client.upload_media(data, filename=media_filename(mime), mime=mime)
        if obj.key != key:
            raise ProducerError(f"server stored key {obj.key} for content {key}")

    def ensure_trust(self, source: str, prior: float) -> None:
        from api.client import AuthError

        if self.set_trust is False:
            self.trust_note = "trust left alone (set_trust=False)"
            return
        try:
            current = self.client.trust()
            if source in current:
                self.trust_note = (f"{source} keeps the trust {current[source]} already set "
                                   "on the server")
                return
            self.client.set_trust(source, prior)
            self.trust_note = f"{source} trust prior set to {prior}"
        except AuthError as exc:
            msg = (f"the API key may not set the trust of {source} ({exc.status}: admin role "
                   f"needed); an operator can run `robobrain trust {source} {prior}`")
            if self.set_trust:
                raise ProducerError(msg) from exc
            self.trust_note = msg

    def submit(self, feed: dict[str, Any]) -> Published:
        [doc_id] = self.client.submit_feed(feed)
        doc = self.client.wait_feed(doc_id, timeout=self.wait_s)
        if doc.status == "rejected":
            raise ProducerError(f"the server rejected feed {doc_id}: {doc.reason}")
        return Published(doc_id, True, (), doc.status)


def now() -> float:
    """Training time stamp (seconds since the epoch, millisecond precision)."""
    return round(time.time(), 3)
