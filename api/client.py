"""Python client of the RoboBrain HTTP API: what robots, planners and learners call.

Results are typed (frozen dataclasses); every error answer raises a ``RoboBrainError``
subclass carrying the envelope's ``type``, ``message`` and ``details``.

Example::

    from api.client import RoboBrainClient

    with RoboBrainClient("http://127.0.0.1:8000") as rb:
        answer = rb.query("fetch ({handle: $h}) -> ['IsTypeOf'] -> (v)", h="mug.n.04")
        for node in answer.value:
            print(node["handle"])
        rb.feedback(edge=("mug.n.04", "IsTypeOf", "drinking_vessel.n.01"), verdict="approve")
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import httpx

from engine import export as _export

__all__ = [
    "Answer", "AuthError", "Document", "Edge", "FeedRejected", "MediaLink", "MediaObject",
    "Neighborhood",
    "Node", "NotFoundError", "QueryError", "RoboBrainClient", "RoboBrainError", "SearchHit",
    "ServerError", "WriteResult",
]


# -- errors ----------------------------------------------------------------------------------
class RoboBrainError(Exception):
    """An error answer from the server (or no answer at all: status 0)."""

    def __init__(self, status: int, type: str, message: str, details: Any = None) -> None:
        super().__init__(f"{status} {type}: {message}")
        self.status = status
        self.type = type
        self.message = message
        self.details = details


class AuthError(RoboBrainError):
    """401 / 403: no key, a wrong key, or a role too small."""


class NotFoundError(RoboBrainError):
    """404: no such node, feed, media object or definition."""


class FeedRejected(RoboBrainError):
    """422 on a feed: ``issues`` has each problem's field path, line and column."""

    @property
    def issues(self) -> list[dict[str, Any]]:
        return list((self.details or {}).get("issues", []))


class QueryError(RoboBrainError):
    """An RQL error: ``line``, ``column``, ``excerpt`` and ``expected`` from the compiler."""

    @property
    def line(self) -> int:
        return int((self.details or {}).get("line") or 0)

    @property
    def column(self) -> int:
        return int((self.details or {}).get("column") or 0)

    @property
    def excerpt(self) -> str:
        return str((self.details or {}).get("excerpt") or "")


class ServerError(RoboBrainError):
    """5xx, or the server could not be reached."""


def _raise_for(resp: httpx.Response) -> None:
    if resp.status_code < 400:
        return
    try:
        err = resp.json()["error"]
        type_, message, details = err["type"], err["message"], err.get("details")
    except (ValueError, KeyError, TypeError):
        type_, message, details = "http_error", resp.text[:500] or resp.reason_phrase, None
    status = resp.status_code
    if type_.startswith("rql_"):
        cls: type[RoboBrainError] = QueryError
    elif status in (401, 403):
        cls = AuthError
    elif status == 404:
        cls = NotFoundError
    elif type_ == "invalid_feed":
        cls = FeedRejected
    elif status >= 500:
        cls = ServerError
    else:
        cls = RoboBrainError
    raise cls(status, type_, message, details)


# -- results ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class MediaLink:
    """Where a node's medium downloads from (an RQL answer's ``media_links``): ``url`` is the
    API's path, ``direct_url`` a presigned URL of the object store (S3) or None; ``missing``
    when the store lacks the key, ``error`` when the store failed."""

    key: str
    mime: str | None = None
    size: int | None = None
    url: str | None = None
    thumbnail_url: str | None = None
    direct_url: str | None = None
    missing: bool = False
    error: str | None = None

    @classmethod
    def of(cls, d: dict[str, Any]) -> MediaLink:
        return cls(key=d["key"], mime=d.get("mime"), size=d.get("size"), url=d.get("url"),
                   thumbnail_url=d.get("thumbnail_url"), direct_url=d.get("direct_url"),
                   missing=bool(d.get("missing", False)), error=d.get("error"))


@dataclass(frozen=True)
class Node:
    handle: str
    name: str
    type: str
    belief: float
    id: str = ""
    props: dict[str, Any] = field(default_factory=dict)
    media: list[str] = field(default_factory=list)
    sources: list[str] = field(default_factory=list)
    approvals: int = 0
    disapprovals: int = 0
    media_links: list[MediaLink] = field(default_factory=list)

    @classmethod
    def of(cls, d: dict[str, Any]) -> Node:
        return cls(handle=d["handle"], name=d["name"], type=d.get("type", ""),
                   belief=d.get("belief", 0.0),
                   id=d.get("id", ""), props=d.get("props") or {}, media=d.get("media") or [],
                   sources=d.get("sources") or [], approvals=d.get("approvals", 0),
                   disapprovals=d.get("disapprovals", 0),
                   media_links=[MediaLink.of(m) for m in d.get("media_links") or []])


@dataclass(frozen=True)
class Edge:
    src: str
    type: str
    dst: str
    belief: float
    props: dict[str, Any] = field(default_factory=dict)
    sources: list[str] = field(default_factory=list)
    approvals: int = 0
    disapprovals: int = 0

    @property
    def key(self) -> tuple[str, str, str]:
        return (self.src, self.type, self.dst)

    @classmethod
    def of(cls, d: dict[str, Any]) -> Edge:
        return cls(src=d["src"], type=d["type"], dst=d["dst"], belief=d["belief"],
                   props=d.get("props") or {}, sources=d.get("sources") or [],
                   approvals=d.get("approvals", 0), disapprovals=d.get("disapprovals", 0))


@dataclass(frozen=True)
class Neighborhood:
    node: Node
    degree: int
    counts: dict[str, dict[str, int]]
    edges: list[Edge]
    neighbors: dict[str, Node]
    total: int
    next_offset: int | None


@dataclass(frozen=True)
class SearchHit:
    handle: str
    name: str
    type: str
    belief: float
    match: str
    score: float


@dataclass(frozen=True)
class Answer:
    """An RQL answer: ``value`` in the compiler's JSON shape (rql/answer.py: nodes, edges,
    paths, records, lists, scalars), whether a limit ``truncated`` it and why, the whole JSON
    as ``raw``."""

    value: Any
    truncated: bool
    reason: str | None
    raw: dict[str, Any]

    @property
    def nodes(self) -> list[Node]:
        """The answer's nodes (top level), e.g. of ``fetch (u) -> [e] -> (v)``."""
        items = self.value if isinstance(self.value, list) else [self.value]
        return [Node.of(x) for x in items if isinstance(x, dict) and x.get("kind") == "node"]

    @property
    def media_links(self) -> dict[str, MediaLink]:
        """Every medium the answer's nodes link (at any depth), by key."""
        from api.media_links import nodes_with_media

        return {m["key"]: MediaLink.of(m) for n in nodes_with_media(self.value)
                for m in n.get("media_links") or []}


@dataclass(frozen=True)
class Document:
    id: str
    kind: str
    source: str
    status: str
    reason: str | None
    applied_order: int | None
    meta: dict[str, Any]


@dataclass(frozen=True)
class WriteResult:
    id: str
    kind: str
    status: str
    node: Node | None
    edge: Edge | None


@dataclass(frozen=True)
class MediaObject:
    key: str
    size: int
    mime: str
    url: str


# -- the client ------------------------------------------------------------------------------
class RoboBrainClient:
    """A thin, typed wrapper over httpx (one connection pool; use as a context manager)."""

    def __init__(self, base_url: str = "http://127.0.0.1:8000", api_key: str | None = None,
                 *, timeout: float = 30.0, transport: httpx.BaseTransport | None = None
                 ) -> None:
        headers = {"User-Agent": "robobrain-client/0.1"}
        if api_key:
            headers["X-API-Key"] = api_key
        self._http = httpx.Client(base_url=base_url.rstrip("/"), headers=headers,
                                  timeout=timeout, transport=transport)

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> RoboBrainClient:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    def _call(self, method: str, path: str, **kw: Any) -> httpx.Response:
        try:
            resp = self._http.request(method, path, **kw)
        except httpx.HTTPError as exc:
            raise ServerError(0, "unreachable", f"{method} {path}: {exc}") from exc
        _raise_for(resp)
        return resp

    # -- RQL ----------------------------------------------------------------------------------
    def query(self, program: str, *, limit: int | None = None,
              params: dict[str, Any] | None = None, as_of: int | str | None = None,
              media_links: bool = True, **kw: Any) -> Answer:
        """Run ``program``; keyword arguments bind its ``$parameters`` (``params=`` for
        names that clash with ``limit``, ``params`` or ``as_of``). ``as_of``: answer as the
        graph stood at that KB position or ISO 8601 time (``raw["as_of"]`` says which
        position); offline, ``api.offline.OfflineClient`` answers the same way.
        ``media_links=False``: nodes carry media keys only (no store look-ups on the server;
        ``download`` a :class:`MediaLink` otherwise)."""
        body: dict[str, Any] = {"program": program, "params": {**(params or {}), **kw}}
        if not media_links:
            body["media_links"] = False
        if limit is not None:
            body["limit"] = limit
        if as_of is not None:
            body["as_of"] = as_of
        raw = self._call("POST", "/rql", json=body).json()
        return Answer(value=raw.get("result"), truncated=bool(raw.get("truncated", False)),
                      reason=raw.get("reason"), raw=raw)

    # -- offline subgraphs (docs/asof.md) ----------------------------------------------------
    def export(self, programs: str | list[str], *, params: dict[str, Any] | None = None,
               since: int | None = None, media: bool = True) -> bytes:
        """The ``.rbk`` file of what ``programs`` read (``since``: only the update from the
        export at that KB position)."""
        query: dict[str, Any] = {"program": [programs] if isinstance(programs, str)
                                 else list(programs), "media": str(media).lower()}
        if params:
            query["params"] = json.dumps(params)
        if since is not None:
            query["since"] = since
        return self._call("GET", "/export", params=query).content

    def export_file(self, path: str | Path, programs: str | list[str], *,
                    params: dict[str, Any] | None = None, media: bool = True) -> Path:
        """Download the export of ``programs`` to ``path`` (checked before it is written)."""
        data = self.export(programs, params=params, media=media)
        _export.read(data, "the server's export")  # verify before replacing anything
        return _export.save(data, Path(path))

    def update_file(self, path: str | Path) -> int:
        """Bring the export at ``path`` up to the server's graph with an update holding only
        what changed since its KB position; returns the number of records changed."""
        path = Path(path)
        old = _export.read_file(path)
        progs = [p["program"] for p in old.programs]
        params = old.programs[0]["params"] if old.programs else {}
        media = all(m.get("included") for m in old.media.values()) if old.media else True
        delta = _export.read_delta(self.export(progs, params=params, since=old.position,
                                               media=media), "the server's update")
        _export.save(_export.write(_export.apply_delta(old, delta)), path)
        return delta.changes

    def explain(self, program: str, **params: Any) -> dict[str, Any]:
        """The plan and the Cypher of ``program`` (nothing is run)."""
        return self._call("POST", "/rql/explain",
                          json={"program": program, "params": params}).json()

    def definitions(self) -> list[dict[str, Any]]:
        return self._call("GET", "/definitions").json()["definitions"]

    def define(self, source: str) -> dict[str, Any]:
        """Save ``name params := expr`` in the server's library."""
        name = source.split(":=", 1)[0].split()[0] if ":=" in source else ""
        return self._call("PUT", f"/definitions/{name or '_'}", json={"source": source}).json()

    def undefine(self, name: str) -> None:
        self._call("DELETE", f"/definitions/{name}")

    # -- operator actions (admin role) -------------------------------------------------------
    def trust(self) -> dict[str, float]:
        """The trust table: source -> trust, for the sources given one (the others get the
        server's ``default_source_trust``)."""
        return self._call("GET", "/admin/trust").json().get("trust", {})

    def set_trust(self, source: str, trust: float) -> dict[str, Any]:
        """Set ``source``'s trust; every belief is recomputed. Returns the trust table
        (``trust``, ``default``) as it stands after the change was applied or queued."""
        return self._call("PUT", f"/admin/trust/{source}", json={"trust": trust}).json()

    # -- knowledge in ---------------------------------------------------------------------------
    def submit_feed(self, feed: dict[str, Any] | list[dict[str, Any]] | str | Path) -> list[str]:
        """Submit one feed, a list of feeds, JSON Lines text or a feed file; returns the ids."""
        if isinstance(feed, Path):
            content = feed.read_bytes()
        elif isinstance(feed, str):
            content = feed.encode()
        else:
            content = json.dumps(feed).encode()
        resp = self._call("POST", "/feeds", content=content,
                          headers={"Content-Type": "application/json"})
        return list(resp.json()["ids"])

    def feed_status(self, doc_id: str) -> Document:
        d = self._call("GET", f"/feeds/{doc_id}").json()
        return Document(d["id"], d["kind"], d["source"], d["status"], d["reason"],
                        d["applied_order"], d["meta"])

    def wait_feed(self, doc_id: str, *, timeout: float = 60.0, poll: float = 0.1) -> Document:
        """Poll until the feed is applied or rejected (or ``timeout`` passes)."""
        import time

        deadline = time.monotonic() + timeout
        while True:
            doc = self.feed_status(doc_id)
            if doc.status != "queued" or time.monotonic() >= deadline:
                return doc
            time.sleep(poll)

    def upload_media(self, data: bytes | BinaryIO | Path, *, filename: str | None = None,
                     mime: str | None = None) -> MediaObject:
        """Store a media object; reference its ``key`` from a node's ``media``."""
        if isinstance(data, Path):
            filename = filename or data.name
            with open(data, "rb") as f:
                return self.upload_media(f, filename=filename, mime=mime)
        files = {"file": (filename or "upload", data, mime or "application/octet-stream")}
        form = {"mime": mime} if mime else None
        d = self._call("POST", "/media", files=files, data=form).json()
        return MediaObject(d["key"], d["size"], d["mime"], d["url"])

    def media(self, key: str) -> bytes:
        return self._call("GET", f"/media/{key}").content

    def download(self, link: MediaLink, *, direct: bool = True) -> bytes:
        """The bytes of a linked medium: from the object store's presigned URL when there
        is one (``direct``; no API round trip), else through the API."""
        if link.missing or link.error:
            raise NotFoundError(404, "media_not_found", f"media {link.key} cannot be "
                                f"downloaded: {link.error or 'not in the media store'}")
        if direct and link.direct_url:
            try:
                resp = httpx.get(link.direct_url, timeout=self._http.timeout)
            except httpx.HTTPError as exc:
                raise ServerError(0, "unreachable", f"{link.direct_url}: {exc}") from None
            _raise_for(resp)
            return resp.content
        return self.media(link.key)

    # -- feedback and edits --------------------------------------------------------------------
    def feedback(self, *, verdict: str, node: str | None = None,
                 edge: tuple[str, str, str] | None = None, user: str | None = None
                 ) -> WriteResult:
        """approve / disapprove (contributors) or success / failure (robots) on a node
        (its handle) or an edge ``(src, type, dst)``; returns its new state."""
        if (node is None) == (edge is None):
            raise ValueError("give exactly one of node= or edge=")
        target = {"handle": node} if node is not None else dict(zip(("src", "type", "dst"),
                                                                     edge, strict=True))
        body: dict[str, Any] = {"target": target, "verdict": verdict}
        if user:
            body["user"] = user
        return self._write(self._call("POST", "/feedback", json=body).json())

    def edit(self, op: str, *, node: dict[str, Any] | None = None,
             edge: dict[str, Any] | None = None) -> WriteResult:
        """add_node / delete_node / add_edge / delete_edge."""
        body: dict[str, Any] = {"op": op}
        if node is not None:
            body["node"] = node
        if edge is not None:
            body["edge"] = edge
        return self._write(self._call("POST", "/edits", json=body).json())

    @staticmethod
    def _write(d: dict[str, Any]) -> WriteResult:
        return WriteResult(d["id"], d["kind"], d["status"],
                           Node.of(d["node"]) if d.get("node") else None,
                           Edge.of(d["edge"]) if d.get("edge") else None)

    # -- reading the graph ---------------------------------------------------------------------
    def node(self, handle: str, *, direction: str = "both", types: list[str] | None = None,
             limit: int = 50, offset: int = 0) -> Neighborhood:
        params: dict[str, Any] = {"direction": direction, "limit": limit, "offset": offset}
        if types:
            params["type"] = types
        d = self._call("GET", f"/nodes/{handle}", params=params).json()
        return Neighborhood(
            node=Node.of(d["node"]), degree=d["degree"], counts=d["counts"],
            edges=[Edge.of(e) for e in d["edges"]],
            neighbors={h: Node.of(n) for h, n in d["neighbors"].items()},
            total=d["page"]["total"], next_offset=d["page"]["next_offset"])

    def search(self, q: str, *, limit: int = 20, type: str | None = None) -> list[SearchHit]:
        params: dict[str, Any] = {"q": q, "limit": limit}
        if type:
            params["type"] = type
        hits = self._call("GET", "/search", params=params).json()["hits"]
        return [SearchHit(h["handle"], h["name"], h["type"], h["belief"], h["match"],
                          h["score"]) for h in hits]

    def stats(self) -> dict[str, Any]:
        return self._call("GET", "/stats").json()

    def ready(self) -> bool:
        try:
            return self._http.get("/readyz").status_code == 200
        except httpx.HTTPError:
            return False
