"""Offline subgraphs: the ``.rbk`` file a robot takes into the field, and its updates.

Why: a robot without a network still asks its programs. ``robobrain export`` runs them on
the server's graph through :class:`RecordingStore`, which remembers every node and edge the
fetches read; the file holds exactly those records (beliefs included), the media their nodes
reference (or only the keys), the KB position they reflect and the programs. Answered on
the file, the same programs give the same answers, because every read a fetch makes
(handle, name or type lookup, a node's edges) finds there exactly what it found on the
server (docs/asof.md, "Offline subgraphs").

The file is a zip archive, written deterministically (sorted members, fixed timestamps):

- ``manifest.json``: ``format``, ``version``, KB ``position`` and its ``time``, the
  ``programs`` (text + params), the ``library`` of saved definitions in scope, ``counts``,
  ``graph_sha256``, ``media`` (key -> mime, size, included) and ``checksum`` (SHA-256 of the
  manifest without it);
- ``graph.json``: ``{"nodes": [...], "edges": [...]}``, canonical JSON, sorted by handle / key;
- ``media/<key>``: each included object (its key is the SHA-256 of its content).

An update (``format`` ``robobrain-subgraph-delta``) names its base (position and
``graph_sha256``) and holds only what changed since: records put and deleted, new media.
Applying it to the base gives, byte for byte, the file a fresh export would write.
"""

from __future__ import annotations

import hashlib
import io
import zipfile
from collections.abc import Collection, Iterable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import orjson

from engine.memory import MemoryStore
from engine.model import Edge, EdgeKey, Node
from engine.store import Direction, GraphStore

__all__ = [
    "DELTA_FORMAT", "FORMAT", "VERSION", "Delta", "ExportError", "RecordingStore", "Subgraph",
    "apply_delta", "diff", "read", "read_delta", "read_file", "save", "subgraph_of", "to_store",
    "write",
]

FORMAT = "robobrain-subgraph"
DELTA_FORMAT = "robobrain-subgraph-delta"
VERSION = 1
_EPOCH = (1980, 1, 1, 0, 0, 0)  # zip member timestamps: fixed, so equal content, equal bytes


class ExportError(ValueError):
    """A file that is not a valid subgraph (or update), or an update for another base."""


def _json(value: Any) -> bytes:
    return orjson.dumps(value, option=orjson.OPT_SORT_KEYS)


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


# -- recording what programs read ---------------------------------------------------------------
class RecordingStore:
    """A read-only GraphStore over ``inner`` that remembers every node and edge it returns.

    Any read that sees the whole graph (a scan, a count) records all of it: a program that
    scans needs the whole graph offline too."""

    kind = "recording"

    def __init__(self, inner: GraphStore) -> None:
        self.inner = inner
        self.nodes: set[str] = set()
        self.edges: set[EdgeKey] = set()
        self.everything = False

    def _n(self, nodes: Iterable[Node]) -> None:
        self.nodes.update(n.handle for n in nodes)

    def _e(self, edges: Iterable[Edge]) -> None:
        self.edges.update(e.key for e in edges)

    def _all(self) -> None:
        self.everything = True

    # reads
    def get_nodes(self, handles: Iterable[str]) -> dict[str, Node]:
        got = self.inner.get_nodes(handles)
        self._n(got.values())
        return got

    def get_edges(self, keys: Iterable[EdgeKey]) -> dict[EdgeKey, Edge]:
        got = self.inner.get_edges(keys)
        self._e(got.values())
        return got

    def find_nodes(self, *, name: str | None = None, type: str | None = None,
                   props: dict[str, object] | None = None, limit: int | None = None
                   ) -> list[Node]:
        got = self.inner.find_nodes(name=name, type=type, props=props, limit=limit)
        self._n(got)
        return got

    def neighbors(self, handle: str, *, types: Collection[str] | None = None,
                  direction: Direction = "out", limit: int | None = None, offset: int = 0
                  ) -> list[Edge]:
        # the whole list is recorded: an offset page offline must start where it did here
        got = self.inner.neighbors(handle, types=types, direction=direction)
        self._e(got)
        self.nodes.add(handle)
        end = None if limit is None else offset + limit
        return got[offset:end]

    def degree(self, handle: str, *, types: Collection[str] | None = None,
               direction: Direction = "both") -> int:
        return len(self.neighbors(handle, types=types, direction=direction))

    def iter_nodes(self) -> Iterator[Node]:
        self._all()
        return self.inner.iter_nodes()

    def iter_edges(self) -> Iterator[Edge]:
        self._all()
        return self.inner.iter_edges()

    def count_nodes(self) -> int:
        self._all()
        return self.inner.count_nodes()

    def count_edges(self) -> int:
        self._all()
        return self.inner.count_edges()

    def counts_by_type(self) -> tuple[dict[str, int], dict[str, int]]:
        self._all()
        return self.inner.counts_by_type()

    # writes: refused (an export only reads)
    def _refuse(self, *_: Any, **__: Any) -> None:
        raise ExportError("an export reads the graph only: nothing may write through it")

    put_nodes = put_edges = delete_nodes = delete_edges = clear = _refuse

    def close(self) -> None:
        pass


# -- the file's content ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Subgraph:
    """What an ``.rbk`` file holds (see the module docstring)."""

    position: int
    time: str | None
    programs: list[dict[str, Any]]
    library: list[dict[str, str]] = field(default_factory=list)
    nodes: list[dict[str, Any]] = field(default_factory=list)
    edges: list[dict[str, Any]] = field(default_factory=list)
    media: dict[str, dict[str, Any]] = field(default_factory=dict)  # key -> mime, size, included
    blobs: dict[str, bytes] = field(default_factory=dict)

    def graph_bytes(self) -> bytes:
        return _json({"nodes": self.nodes, "edges": self.edges})

    def manifest(self) -> dict[str, Any]:
        body = {
            "format": FORMAT, "version": VERSION, "position": self.position, "time": self.time,
            "programs": self.programs, "library": self.library,
            "counts": {"nodes": len(self.nodes), "edges": len(self.edges),
                       "media": len(self.media)},
            "graph_sha256": _sha(self.graph_bytes()), "media": self.media,
        }
        return {**body, "checksum": _sha(_json(body))}


def subgraph_of(store: GraphStore, rec: RecordingStore, *, position: int, time: str | None,
                programs: list[dict[str, Any]], library: list[dict[str, str]] | None = None,
                media: Any = None, include_media: bool = True) -> Subgraph:
    """The records ``rec`` saw on ``store`` as a :class:`Subgraph` (the ends of every edge
    included). ``media``: the media store to copy referenced objects from (None or
    ``include_media=False``: keys only)."""
    if rec.everything:
        nodes = {n.handle: n for n in store.iter_nodes()}
        edges = {e.key: e for e in store.iter_edges()}
    else:
        edges = store.get_edges(rec.edges)
        ends = {h for key in edges for h in (key[0], key[2])}
        nodes = store.get_nodes(rec.nodes | ends)
    node_dicts = [nodes[h].to_dict() for h in sorted(nodes)]
    edge_dicts = [edges[k].to_dict() for k in sorted(edges)]
    refs: dict[str, dict[str, Any]] = {}
    blobs: dict[str, bytes] = {}
    for n in node_dicts:
        for ref in n["media"]:
            if ref in refs or not _is_key(ref):
                continue  # a URI stays a URI: the node keeps it, there is nothing to copy
            info: dict[str, Any] = {"mime": None, "size": None, "included": False}
            if media is not None and include_media and media.exists(ref):
                with media.open(ref) as f:
                    data = f.read()
                blobs[ref] = data
                info = {"mime": media.stat(ref).mime, "size": len(data), "included": True}
            refs[ref] = info
    return Subgraph(position, time, programs, list(library or []), node_dicts, edge_dicts,
                    dict(sorted(refs.items())), blobs)


def _is_key(ref: str) -> bool:
    return len(ref) == 64 and all(c in "0123456789abcdef" for c in ref)


def to_store(sub: Subgraph) -> MemoryStore:
    """A memory store holding the subgraph (what offline programs run on)."""
    store = MemoryStore()
    store.put_nodes(Node.from_dict(d) for d in sub.nodes)
    store.put_edges(Edge.from_dict(d) for d in sub.edges)
    return store


# -- writing and reading -------------------------------------------------------------------------
def _zip(members: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name in sorted(members):
            info = zipfile.ZipInfo(name, date_time=_EPOCH)
            info.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(info, members[name])
    return buf.getvalue()


def _unzip(data: bytes, where: str) -> dict[str, bytes]:
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as z:
            return {name: z.read(name) for name in z.namelist()}
    except (zipfile.BadZipFile, zipfile.LargeZipFile, KeyError, OSError) as exc:
        raise ExportError(f"{where}: not a RoboBrain export (not a readable zip archive: "
                          f"{exc}); export it again with `robobrain export`") from None


def write(sub: Subgraph) -> bytes:
    """The ``.rbk`` bytes of ``sub`` (equal subgraphs give equal bytes)."""
    members = {"manifest.json": _json(sub.manifest()), "graph.json": sub.graph_bytes()}
    members.update({f"media/{k}": v for k, v in sub.blobs.items()})
    return _zip(members)


def save(data: bytes, path: Path) -> Path:
    """Write file bytes to ``path`` atomically (temp file + rename): a robot never holds half
    a file."""
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    tmp.write_bytes(data)
    tmp.replace(path)
    return path


def _manifest(members: dict[str, bytes], where: str, want: str) -> dict[str, Any]:
    raw = members.get("manifest.json")
    if raw is None:
        raise ExportError(f"{where}: no manifest.json: not a RoboBrain export")
    try:
        manifest = orjson.loads(raw)
    except orjson.JSONDecodeError as exc:
        raise ExportError(f"{where}: manifest.json is not JSON ({exc})") from None
    if not isinstance(manifest, dict) or manifest.get("format") not in (FORMAT, DELTA_FORMAT):
        raise ExportError(f"{where}: manifest format is {manifest.get('format')!r}, not "
                          f"{want!r}: not a RoboBrain export")
    if manifest["format"] != want:
        what = "an update" if manifest["format"] == DELTA_FORMAT else "a full export"
        raise ExportError(f"{where} is {what} ({manifest['format']}), not {want}")
    if manifest.get("version") != VERSION:
        raise ExportError(f"{where}: format version {manifest.get('version')!r}; this "
                          f"RoboBrain reads version {VERSION}: export it again with this one")
    body = {k: v for k, v in manifest.items() if k != "checksum"}
    if manifest.get("checksum") != _sha(_json(body)):
        raise ExportError(f"{where}: manifest checksum mismatch: the file is damaged; export "
                          "it again")
    return manifest


def _blobs(members: dict[str, bytes], where: str) -> dict[str, bytes]:
    blobs = {}
    for name, data in members.items():
        if name.startswith("media/"):
            key = name[len("media/"):]
            if _sha(data) != key:
                raise ExportError(f"{where}: media object {key} is damaged (its content does "
                                  "not hash to its key); export it again")
            blobs[key] = data
    return blobs


def read(data: bytes, where: str = "the file") -> Subgraph:
    """The subgraph in ``.rbk`` bytes, every checksum verified (ExportError naming what is
    wrong otherwise)."""
    members = _unzip(data, where)
    m = _manifest(members, where, FORMAT)
    graph = members.get("graph.json", b"")
    if _sha(graph) != m["graph_sha256"]:
        raise ExportError(f"{where}: graph.json checksum mismatch: the file is damaged; export "
                          "it again")
    g = orjson.loads(graph)
    blobs = _blobs(members, where)
    missing = [k for k, info in m["media"].items() if info.get("included") and k not in blobs]
    if missing:
        raise ExportError(f"{where}: media objects listed but missing: {missing[:3]}")
    return Subgraph(m["position"], m["time"], m["programs"], m["library"], g["nodes"],
                    g["edges"], m["media"], blobs)


def read_file(path: Path) -> Subgraph:
    """:func:`read` of a file, with its name in every error."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise ExportError(f"cannot read {path}: {exc.strerror or exc}") from None
    return read(data, str(path))


# -- updates ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Delta:
    """What changed between two exports of the same programs (see the module docstring)."""

    base_position: int
    base_sha256: str
    target: dict[str, Any]  # the new manifest less its records: position, time, programs, ...
    put_nodes: list[dict[str, Any]]
    del_nodes: list[str]
    put_edges: list[dict[str, Any]]
    del_edges: list[list[str]]
    blobs: dict[str, bytes]

    def manifest(self) -> dict[str, Any]:
        body = {"format": DELTA_FORMAT, "version": VERSION,
                "base": {"position": self.base_position, "graph_sha256": self.base_sha256},
                "target": self.target, "put_nodes": self.put_nodes, "del_nodes": self.del_nodes,
                "put_edges": self.put_edges, "del_edges": self.del_edges}
        return {**body, "checksum": _sha(_json(body))}

    def to_bytes(self) -> bytes:
        members = {"manifest.json": _json(self.manifest())}
        members.update({f"media/{k}": v for k, v in self.blobs.items()})
        return _zip(members)

    @property
    def changes(self) -> int:
        return (len(self.put_nodes) + len(self.del_nodes) + len(self.put_edges)
                + len(self.del_edges))


def _edge_key(d: dict[str, Any]) -> tuple[str, str, str]:
    return (d["src"], d["type"], d["dst"])


def diff(old: Subgraph, new: Subgraph) -> Delta:
    """The update that turns ``old`` into ``new``: only the records that differ, and the
    media objects ``old`` does not hold."""
    old_n = {d["handle"]: d for d in old.nodes}
    new_n = {d["handle"]: d for d in new.nodes}
    old_e = {_edge_key(d): d for d in old.edges}
    new_e = {_edge_key(d): d for d in new.edges}
    target = {k: v for k, v in new.manifest().items() if k not in ("checksum",)}
    return Delta(
        old.position, _sha(old.graph_bytes()), target,
        [d for h, d in new_n.items() if old_n.get(h) != d], sorted(set(old_n) - set(new_n)),
        [d for k, d in new_e.items() if old_e.get(k) != d],
        [list(k) for k in sorted(set(old_e) - set(new_e))],
        {k: v for k, v in new.blobs.items() if k not in old.blobs})


def read_delta(data: bytes, where: str = "the update") -> Delta:
    """An update's content, its checksums verified."""
    members = _unzip(data, where)
    m = _manifest(members, where, DELTA_FORMAT)
    return Delta(m["base"]["position"], m["base"]["graph_sha256"], m["target"], m["put_nodes"],
                 m["del_nodes"], m["put_edges"], m["del_edges"], _blobs(members, where))


def apply_delta(base: Subgraph, delta: Delta) -> Subgraph:
    """``base`` updated by ``delta``; refused (ExportError) if ``delta`` was made for another
    base, and checked against the checksum of the export it stands for."""
    have = _sha(base.graph_bytes())
    if (base.position, have) != (delta.base_position, delta.base_sha256):
        raise ExportError(f"this update is for the export at KB position "
                          f"{delta.base_position} (graph {delta.base_sha256[:12]}), not this "
                          f"one at position {base.position} (graph {have[:12]}): ask for an "
                          "update since this file, or export afresh")
    nodes = {d["handle"]: d for d in base.nodes}
    for h in delta.del_nodes:
        nodes.pop(h, None)
    nodes.update((d["handle"], d) for d in delta.put_nodes)
    edges = {_edge_key(d): d for d in base.edges}
    for k in delta.del_edges:
        edges.pop((k[0], k[1], k[2]), None)
    edges.update((_edge_key(d), d) for d in delta.put_edges)
    t = delta.target
    media = t["media"]
    blobs = {k: v for k, v in {**base.blobs, **delta.blobs}.items()
             if media.get(k, {}).get("included")}
    out = replace(base, position=t["position"], time=t["time"], programs=t["programs"],
                  library=t["library"], nodes=[nodes[h] for h in sorted(nodes)],
                  edges=[edges[k] for k in sorted(edges)], media=media, blobs=blobs)
    if _sha(out.graph_bytes()) != t["graph_sha256"]:
        raise ExportError("the updated graph does not match the update's checksum: the "
                          "update is damaged or not for this file; export afresh")
    return out
