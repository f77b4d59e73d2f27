"""Offline subgraphs, the RQL side: export the part of a graph some programs read, and answer
programs from the exported file with no server (engine/export.py has the file format).

    from api.offline import OfflineClient

    rb = OfflineClient("robot.rbk")        # what a robot in the field opens
    answer = rb.query("fetch ({name: 'Human'}) -> ['CanUse'] -> (v)")
    rb.download(answer.nodes[0].media_links[0])   # media travel inside the file

``OfflineClient.query`` has the signature and the ``Answer`` of ``RoboBrainClient.query``, so
a planner takes either. Saved definitions that were in scope on the server at export time
are in the file (its ``library``) and in scope offline the same way.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import rql
from api.client import Answer, MediaLink
from api.media_links import nodes_with_media
from engine.export import (
    ExportError,
    RecordingStore,
    Subgraph,
    diff,
    read_file,
    subgraph_of,
    to_store,
)
from engine.store import GraphStore

__all__ = ["OfflineClient", "export_programs", "library_prelude", "update_bytes"]

# How a program text becomes what rql.execute runs (the server's prepare, with its library)
Prepare = Callable[[str], Any]


def export_programs(store: GraphStore, programs: Sequence[str], *, position: int,
                    time: str | None, params: dict[str, Any] | None = None,
                    prepare: Prepare | None = None, library: list[dict[str, str]] | None = None,
                    limits: rql.Limits | None = None, media: Any = None,
                    include_media: bool = True) -> Subgraph:
    """Run each program on ``store`` (reading only) and keep what its fetches read.

    ``position`` / ``time``: the KB position ``store`` reflects (written into the file).
    ``prepare``: the server's program preparation (saved definitions in scope; ``library``
    then lists them for the file); None: the text alone. A program that fails raises its
    positioned ``RQLError`` and nothing is written. O(what the programs read)."""
    if not programs:
        raise ExportError("nothing to export: give at least one program (--program FILE)")
    rec = RecordingStore(store)
    for text in programs:
        rql.execute(rec, prepare(text) if prepare is not None else text, params=params or {},
                    limits=limits)
    runs = [{"program": text, "params": dict(params or {})} for text in programs]
    return subgraph_of(store, rec, position=position, time=time, programs=runs,
                       library=library, media=media, include_media=include_media)


def update_bytes(old: Subgraph, new: Subgraph) -> bytes:
    """The update file (``.rbk`` delta) that turns ``old`` into ``new``."""
    return diff(old, new).to_bytes()


def library_prelude(library: list[dict[str, str]], program: str) -> tuple[str, int]:
    """The library as a program prefix, as the server builds it (api/routers/rql.py): the
    program's own definitions replace saved ones of the same name. (text, its lines)."""
    from api.routers.rql import DEFINES

    own = set(DEFINES.findall(program))
    text = "\n".join(d["source"] for d in library if d["name"] not in own)
    return (text + "\n", text.count("\n") + 1) if text else ("", 0)


class OfflineClient:
    """``RoboBrainClient.query`` answered from an ``.rbk`` file (checked on open)."""

    def __init__(self, path: str | Path, *, limits: rql.Limits | None = None) -> None:
        self.path = Path(path)
        self.subgraph = read_file(self.path)
        self.store = to_store(self.subgraph)
        self.limits = limits

    @property
    def position(self) -> int:
        """The KB position the file reflects."""
        return self.subgraph.position

    def query(self, program: str, *, limit: int | None = None,
              params: dict[str, Any] | None = None, media_links: bool = True,
              **kw: Any) -> Answer:
        """Run ``program`` on the file; keyword arguments bind ``$parameters``. Nodes with
        media get ``media_links`` as on a server, from the file: an included object has its
        size and type (``download`` it); one exported as a key only says so."""
        from api.routers.rql import shift_error

        prelude, offset = library_prelude(self.subgraph.library, program)
        limits = self.limits
        if limit is not None:
            limits = (limits.replace(limit=limit) if limits is not None
                      else rql.limits_from({"limit": limit}, None))
        try:
            raw = rql.execute(self.store, prelude + program, params={**(params or {}), **kw},
                              limits=limits)
        except rql.RQLError as exc:
            raise shift_error(exc, offset, program) from None
        raw["as_of"] = {"position": self.position, "time": self.subgraph.time,
                        "requested": None, "offline": str(self.path)}
        if media_links:
            for node in nodes_with_media(raw.get("result")):
                node["media_links"] = [self._link(k) for k in node["media"]
                                       if isinstance(k, str)]
        return Answer(value=raw.get("result"), truncated=bool(raw.get("truncated", False)),
                      reason=raw.get("reason"), raw=raw)

    def _link(self, key: str) -> dict[str, Any]:
        """A link in the server's shape, with no URL: the bytes are in the file or nowhere."""
        info = self.subgraph.media.get(key)
        if info is None:  # a URI the node keeps as it is (nothing was copied)
            return {"key": key, "error": f"{key!r} is not a media key held by {self.path}"}
        if not info["included"]:
            return {"key": key, "mime": info["mime"], "size": info["size"],
                    "error": f"{self.path} holds only the key (exported with --no-media)"}
        return {"key": key, "mime": info["mime"], "size": info["size"], "url": None,
                "thumbnail_url": None, "direct_url": None}

    def download(self, link: MediaLink) -> bytes:
        """The bytes of a linked medium, from the file (``RoboBrainClient.download``'s
        counterpart; KeyError saying why when the file does not hold them)."""
        if link.error:
            raise KeyError(f"media {link.key} cannot be read offline: {link.error}")
        return self.media(link.key)

    def media(self, key: str) -> bytes:
        """A media object the file holds (KeyError naming the key if it holds only the key)."""
        try:
            return self.subgraph.blobs[key]
        except KeyError:
            raise KeyError(f"{self.path} holds no media object {key} (exported with "
                           "--no-media, or the node does not reference it)") from None

    def close(self) -> None:
        pass

    def __enter__(self) -> OfflineClient:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()
