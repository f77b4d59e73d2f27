"""The memory graph's snapshot file: records in small chunks, document ids written once.

Why this format (version 3): the snapshot is a cache of the KB's applied log, written when a
batch ends (``robobrain ingest wordnet``'s worker writes it before the command returns) and
read at every start. Version 2 pickled one list of field tuples made by ``attrgetter``: all
of WordNet made 108 MB, a quarter of it the 32-char document ids of the ``sources`` lists,
and in the ingest's worker the write took about 1.05 s of CPU: 95 MB of row tuples made
before the first byte was written (with a generic attribute lookup per field), then walked
again by the pickler, when the records were no longer in the CPU's caches. Version 3 makes
the rows of ``CHUNK`` records at a time (attribute reads the interpreter specializes) and
pickles them at once, while they are still cached; each distinct ``sources`` list and type
name is written once per file and then as a small int, which also gives the loaded graph one
string per document id, as the built graph has. (Column-wise coding of every field, tried
first, made a 43 MB file but cost 1.7 s: each column pass touches every record again.)

The graph loaded is the graph saved, value for value and type for type. A table merges equal
values, so a chunk is coded only where its new table entries are ``str`` (type names) and
tuples of ``str`` (sources), else its rows are written as they are (an int among the sources,
an unhashable value). One exception, which no KB document can make (their values are JSON):
a ``str`` subclass as a type name or document id, equal to one in the table, comes back as
the plain ``str`` (checking every value's class would cost a tenth of the write). Each chunk
is pickled without the memo; a cyclic value, which no feed makes, is pickled with the memo.

Layout, pickles one after another: the header (``version``, ``meta``, the field names, the
record counts), ``("n", new type names, new sources, rows, coded)`` per node chunk, the same
with ``"e"`` per edge chunk (the edges of ``CHUNK`` node pairs, in the order the store made
the pairs: see ``MemoryStore``), then ``("end",)``. A file of another version or other fields,
or cut short, raises ValueError (the callers replay the KB instead).
"""

from __future__ import annotations

import dataclasses
import pickle
from collections.abc import Iterable, Iterator, Mapping
from itertools import chain, islice
from operator import attrgetter
from typing import Any, BinaryIO

from engine.model import Edge, Node

__all__ = ["CHUNK", "EDGE_FIELDS", "NODE_FIELDS", "SNAPSHOT_VERSION", "SnapshotReader",
           "write_snapshot"]

SNAPSHOT_VERSION = 3
CHUNK = 1024  # records (nodes) or node pairs (edges) per chunk: its rows stay in cache

NODE_FIELDS = tuple(f.name for f in dataclasses.fields(Node))
EDGE_FIELDS = tuple(f.name for f in dataclasses.fields(Edge))
# The coded rows below name the fields one by one, in this order.
_CODED_NODE = ("handle", "name", "type", "belief", "props", "media", "sources", "created_at",
               "updated_at", "id", "approvals", "disapprovals", "mentions")
_CODED_EDGE = ("src", "type", "dst", "belief", "props", "sources", "created_at",
               "updated_at", "approvals", "disapprovals")
if (NODE_FIELDS, EDGE_FIELDS) != (_CODED_NODE, _CODED_EDGE):  # a model change: update here
    raise ImportError("engine.snapshot: Node / Edge fields changed; update the coded rows "
                      "and bump SNAPSHOT_VERSION")
_node_row = attrgetter(*NODE_FIELDS)  # a chunk written as it is
_edge_row = attrgetter(*EDGE_FIELDS)


class _Table(dict):
    """value -> code in order of first sight; a chunk's new entries can be taken back."""

    def __init__(self) -> None:
        super().__init__()
        self.order: list[Any] = []

    def __missing__(self, key: Any) -> int:
        code = self[key] = len(self.order)
        self.order.append(key)
        return code

    def new_since(self, n: int) -> list[Any]:
        return self.order[n:]

    def take_back(self, n: int) -> None:
        for key in self.order[n:]:
            del self[key]
        del self.order[n:]


def write_snapshot(f: BinaryIO, meta: dict[str, Any], nodes: Mapping[str, Node],
                   pairs: Iterable[Mapping[str, Edge]], n_edges: int) -> None:
    """Write a store's records to ``f`` (binary, at its start): ``nodes`` by handle and the
    edges of each node pair (``type -> Edge``, the pairs in the order they were made), read
    in their own order, which a load gives back; ``n_edges`` is how many edges ``pairs``
    hold (the reader checks the counts)."""
    _dump(f, {"version": SNAPSHOT_VERSION, "meta": meta, "node_fields": NODE_FIELDS,
              "edge_fields": EDGE_FIELDS, "nodes": len(nodes), "edges": n_edges})
    types, sources = _Table(), _Table()
    it = iter(nodes.values())
    while chunk := list(islice(it, CHUNK)):
        t0, s0 = len(types), len(sources)
        try:
            rows: list[tuple[Any, ...]] = [
                (n.handle, n.name, types[n.type], n.belief, n.props, n.media,
                 sources[tuple(n.sources)], n.created_at, n.updated_at, n.id, n.approvals,
                 n.disapprovals, n.mentions) for n in chunk]
        except TypeError:  # an unhashable value where a type name or a document id goes
            rows = []
        _dump(f, _chunk("n", rows, chunk, _node_row, types, t0, sources, s0))
    types, sources = _Table(), _Table()
    groups = iter(pairs)
    while group := list(islice(groups, CHUNK)):
        t0, s0 = len(types), len(sources)
        try:
            rows = [(e.src, types[e.type], e.dst, e.belief, e.props, sources[tuple(e.sources)],
                     e.created_at, e.updated_at, e.approvals, e.disapprovals)
                    for keyed in group for e in keyed.values()]
        except TypeError:
            rows = []
        if rows or any(group):
            _dump(f, _chunk("e", rows, group, _edge_row, types, t0, sources, s0))
    _dump(f, ("end",))


def _chunk(tag: str, rows: list[tuple[Any, ...]], records: list[Any],
           row: attrgetter[Any], types: _Table, t0: int, sources: _Table,
           s0: int) -> tuple[Any, ...]:
    """A chunk's coded rows, or its records' rows as they are where the new table entries
    are not all str (a table would merge values that are equal but not the same)."""
    new_types, new_sources = types.new_since(t0), sources.new_since(s0)
    if rows and all(type(t) is str for t in new_types) and all(
            type(d) is str for d in chain.from_iterable(new_sources)):
        return (tag, new_types, new_sources, rows, True)
    types.take_back(t0)
    sources.take_back(s0)
    if tag == "e":  # records: the chunk's node pairs' edges by type
        records = [e for keyed in records for e in keyed.values()]
    return (tag, [], [], list(map(row, records)), False)


def _dump(f: BinaryIO, obj: Any) -> None:
    """Pickle ``obj`` without the memo (no table entry per string, dict and list: much
    faster on a graph's records, which are acyclic JSON values); a cyclic value, which the
    memo-less pickler refuses, is written with the memo instead."""
    start = f.tell()
    pickler = pickle.Pickler(f, protocol=pickle.HIGHEST_PROTOCOL)
    pickler.fast = True  # documented as deprecated, still the one memo switch (CPython 3.13)
    try:
        pickler.dump(obj)
    except ValueError:  # "fast mode: can't pickle cyclic objects"
        f.seek(start)
        f.truncate()
        pickle.dump(obj, f, protocol=pickle.HIGHEST_PROTOCOL)


class SnapshotReader:
    """Reads a snapshot file: the header at once (ValueError if it is not this version's),
    then the records chunk by chunk (``chunks``), so a store is filled as the file is read."""

    def __init__(self, f: BinaryIO, name: object = "snapshot") -> None:
        self.f, self.name = f, name
        try:
            header = pickle.load(f)
        except Exception as exc:
            raise ValueError(f"{name}: not a graph snapshot ({exc}); replay instead") from exc
        if not isinstance(header, dict) or header.get("version") != SNAPSHOT_VERSION or (
                tuple(header.get("node_fields", ())), tuple(header.get("edge_fields", ()))
        ) != (NODE_FIELDS, EDGE_FIELDS):
            raise ValueError(f"{name}: snapshot format is not this version's "
                             f"({SNAPSHOT_VERSION}); replay instead")
        self.meta: dict[str, Any] = header["meta"]
        self.counts: tuple[int, int] = (header["nodes"], header["edges"])

    def chunks(self) -> Iterator[tuple[str, list[Node] | list[Edge]]]:
        """``("n", nodes)`` chunks, then ``("e", edges)``; ValueError where the file is cut
        short, out of order or holds other counts than its header says."""
        tables: dict[str, tuple[list[str], list[tuple[str, ...]]]] = {
            "n": ([], []), "e": ([], [])}
        seen = {"n": 0, "e": 0}
        while True:
            try:
                part = pickle.load(self.f)
                tag = part[0]
            except Exception as exc:
                raise ValueError(f"{self.name}: snapshot cut short ({exc}); replay "
                                 "instead") from exc
            if tag == "end":
                break
            if tag not in tables or (tag == "n" and seen["e"]):
                raise ValueError(f"{self.name}: snapshot chunk {tag!r} out of place")
            _, new_types, new_sources, rows, coded = part
            types, sources = tables[tag]
            types.extend(new_types)
            sources.extend(new_sources)
            records = (_nodes(rows, types, sources, coded) if tag == "n"
                       else _edges(rows, types, sources, coded))
            seen[tag] += len(records)
            yield tag, records
        if (seen["n"], seen["e"]) != self.counts:
            raise ValueError(f"{self.name}: snapshot holds {seen['n']} nodes and {seen['e']} "
                             f"edges, its header says {self.counts[0]} and {self.counts[1]}")


def _nodes(rows: list[tuple[Any, ...]], types: list[str], sources: list[tuple[str, ...]],
           coded: bool) -> list[Node]:
    if not coded:
        return [Node(*r) for r in rows]
    return [Node(h, name, types[t], b, p, m, list(sources[s]), c, u, i, a, d, me)
            for h, name, t, b, p, m, s, c, u, i, a, d, me in rows]


def _edges(rows: list[tuple[Any, ...]], types: list[str], sources: list[tuple[str, ...]],
           coded: bool) -> list[Edge]:
    if not coded:
        return [Edge(*r) for r in rows]
    return [Edge(src, types[t], dst, b, p, list(sources[s]), c, u, a, d)
            for src, t, dst, b, p, s, c, u, a, d in rows]
