"""The embedded graph store: plain dicts with handle, name and type indexes.

Edges are keyed by their type between two nodes, so ``(src, type, dst)`` is unique by
construction. Durability comes from the KB (snapshot + ops replay), not from this class.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Collection, Iterable, Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from engine.model import Edge, EdgeKey, Node
from engine.snapshot import SNAPSHOT_VERSION, SnapshotReader, write_snapshot
from engine.store import Direction

if TYPE_CHECKING:  # networkx is imported by the export only: a builder worker never needs it
    import networkx as nx

__all__ = ["SNAPSHOT_VERSION", "Adjacency", "MemoryStore"]

Adjacency = Mapping[str, Mapping[str, Mapping[str, Edge]]]


class MemoryStore:
    """GraphStore on plain dicts; every lookup by handle, name or type is an index hit.

    The store owns its data structures (no other library's internals): ``handle -> Node``
    and two adjacency dicts, ``src -> dst -> type -> Edge`` and ``dst -> src -> type -> Edge``,
    which share their innermost dicts (one write updates both). networkx is an export
    (:meth:`to_networkx`, :attr:`graph`) for graph algorithms, not the storage.

    A list holds the same innermost dicts in the order their node pairs were made, for the
    snapshot. Walked in that order the edges lie in memory about as they were allocated (a
    builder's edges come feed by feed; by source node they are spread over every feed that
    named the node), and a load that puts the pairs back in that order makes both
    adjacencies in their order. ``bench/ingest_wordnet.py`` shows both: the snapshot's CPU
    (all of WordNet: 1.01 s by source node, 0.75 s by pair) and the nodes whose edges come
    back in another order after a reload (by source node, 22,023 nodes' incoming edges). A
    dropped pair's dict is empty (a deleted node's pairs are emptied as they go) and stays
    listed until the list is compacted.
    """

    kind = "memory"

    def __init__(self) -> None:
        self._nodes: dict[str, Node] = {}
        self._out: dict[str, dict[str, dict[str, Edge]]] = {}
        self._in: dict[str, dict[str, dict[str, Edge]]] = {}
        self._pairs: list[dict[str, Edge]] = []  # inner dicts, in the order made
        self._dropped = 0  # empty ones in _pairs
        # name -> handles and type -> handles, made by the first read that needs them
        # (find_nodes, counts_by_type), then kept up to date by every write. Why not at once:
        # a build or a load writes every node and most never ask (all of WordNet's build and
        # its snapshot's load: 0.25 s each for sets nobody read).
        self._by_name: dict[str, set[str]] = defaultdict(set)
        self._by_type: dict[str, set[str]] = defaultdict(set)
        self._indexed = False
        self._edge_counts: dict[str, int] = defaultdict(int)
        self._writes = 0  # bumped by every write: the networkx export is rebuilt when stale
        self._export: tuple[int, nx.MultiDiGraph] | None = None

    # -- native read access (for the RQL matcher's hot loops) -----------------------------
    @property
    def nodes_by_handle(self) -> Mapping[str, Node]:
        """Every node by handle, live (insertion order). Read it; write through put_nodes."""
        return self._nodes

    @property
    def out_adjacency(self) -> Adjacency:
        """``src -> dst -> edge type -> Edge``, live. Read it; write through put_edges."""
        return self._out

    @property
    def in_adjacency(self) -> Adjacency:
        """``dst -> src -> edge type -> Edge``, live; the inner dicts are the out side's."""
        return self._in

    # -- writes ---------------------------------------------------------------------------
    def put_nodes(self, nodes: Iterable[Node]) -> None:
        attrs, succ, pred = self._nodes, self._out, self._in
        by_name, by_type = self._by_name, self._by_type
        self._writes += 1
        if not self._indexed:  # no index to keep (see __init__)
            for node in nodes:
                handle = node.handle
                old = attrs.get(handle)
                attrs[handle] = node
                if old is None:
                    succ[handle] = {}
                    pred[handle] = {}
            return
        for node in nodes:
            handle = node.handle
            old = attrs.get(handle)
            attrs[handle] = node
            if old is None:
                succ[handle] = {}
                pred[handle] = {}
            elif old.name == node.name and old.type == node.type:
                continue  # indexed as it is (the common update: provenance, props)
            else:
                self._unindex(old)
            by_name[node.name].add(handle)
            by_type[node.type].add(handle)

    def put_edges(self, edges: Iterable[Edge]) -> None:
        """Write the edges; a batch with an edge whose end does not exist writes nothing
        (KeyError naming the first such edge and end). The ends are checked by the lookups
        that the writes make anyway (a separate pass asked the node table twice more per
        edge: 0.15 s of all of WordNet's build); the edges of the batch written before a bad
        one are taken back."""
        succ, pred, counts = self._out, self._in, self._edge_counts
        add_pair = self._pairs.append
        batch = list(edges)
        replaced: dict[int, Edge] = {}  # position in the batch -> the edge it replaced
        before = dict(counts)
        for i, edge in enumerate(batch):
            src, type_, dst = edge.src, edge.type, edge.dst
            out = succ.get(src)
            keydict = None if out is None else out.get(dst)
            if keydict is None:
                inn = pred.get(dst)
                if out is None or inn is None:
                    self._take_back(batch, i, replaced, before)
                    missing = src if out is None else dst
                    raise KeyError(f"edge {edge.key}: node '{missing}' does not exist")
                # an existing pair has both ends: delete_nodes drops a node's pairs with it
                keydict = out[dst] = inn[src] = {}
                add_pair(keydict)
                counts[type_] += 1
            else:
                old = keydict.get(type_)
                if old is None:
                    counts[type_] += 1
                else:
                    replaced[i] = old
            keydict[type_] = edge
        self._writes += 1

    def _take_back(self, batch: list[Edge], n: int, replaced: dict[int, Edge],
                   counts: dict[str, int]) -> None:
        """Undo the first ``n`` writes of ``batch``, last first (``put_edges`` refused it)."""
        succ, pred = self._out, self._in
        for i in range(n - 1, -1, -1):
            edge = batch[i]
            keydict = succ[edge.src][edge.dst]
            if i in replaced:
                keydict[edge.type] = replaced[i]
                continue
            del keydict[edge.type]
            if not keydict:  # a pair this batch made
                del succ[edge.src][edge.dst]
                del pred[edge.dst][edge.src]
                self._dropped += 1
        self._edge_counts.clear()
        self._edge_counts.update(counts)
        self._compact_pairs()

    def delete_nodes(self, handles: Iterable[str]) -> None:
        succ, pred, counts = self._out, self._in, self._edge_counts
        self._writes += 1
        for handle in handles:
            node = self._nodes.pop(handle, None)
            if node is None:
                continue
            for dst, keydict in succ.pop(handle).items():
                for type_ in keydict:
                    counts[type_] -= 1
                if dst != handle:
                    del pred[dst][handle]
                keydict.clear()  # dropped: the snapshot's pair list skips empty ones
                self._dropped += 1
            for src, keydict in pred.pop(handle).items():
                if src != handle:  # a self-loop was counted (and dropped) on the out side
                    for type_ in keydict:
                        counts[type_] -= 1
                    del succ[src][handle]
                    keydict.clear()
                    self._dropped += 1
            if self._indexed:
                self._unindex(node)
        self._compact_pairs()

    def delete_edges(self, keys: Iterable[EdgeKey]) -> None:
        succ, pred = self._out, self._in
        self._writes += 1
        for src, type_, dst in keys:
            keydict = succ.get(src, {}).get(dst)
            if keydict is None or type_ not in keydict:
                continue
            del keydict[type_]
            self._edge_counts[type_] -= 1
            if not keydict:  # no edge left between the two: drop the pair, as networkx does
                del succ[src][dst]
                del pred[dst][src]
                self._dropped += 1
        self._compact_pairs()

    _COMPACT_AT = 1024  # empty dicts in the pair list before it is compacted (and half)

    def _compact_pairs(self) -> None:
        """Drop the empty dicts from the pair list once they are half of it."""
        if self._dropped > self._COMPACT_AT and 2 * self._dropped > len(self._pairs):
            self._pairs = [keydict for keydict in self._pairs if keydict]
            self._dropped = 0

    def _index(self) -> None:
        """Make the name and type indexes from the nodes (once: writes keep them after)."""
        if self._indexed:
            return
        by_name: dict[str, set[str]] = defaultdict(set)
        by_type: dict[str, set[str]] = defaultdict(set)
        for handle, node in self._nodes.items():
            by_name[node.name].add(handle)
            by_type[node.type].add(handle)
        # complete before it is used: a reader that sees _indexed sees the whole index
        self._by_name, self._by_type = by_name, by_type
        self._indexed = True

    def _unindex(self, node: Node) -> None:
        self._by_name[node.name].discard(node.handle)
        if not self._by_name[node.name]:
            del self._by_name[node.name]
        self._by_type[node.type].discard(node.handle)
        if not self._by_type[node.type]:
            del self._by_type[node.type]

    def clear(self) -> None:
        self.__init__()

    def close(self) -> None:
        pass

    # -- reads ----------------------------------------------------------------------------
    def get_nodes(self, handles: Iterable[str]) -> dict[str, Node]:
        nodes = self._nodes
        return {h: nodes[h] for h in handles if h in nodes}

    def get_edges(self, keys: Iterable[EdgeKey]) -> dict[EdgeKey, Edge]:
        adj = self._out
        out: dict[EdgeKey, Edge] = {}
        for key in keys:
            src, type_, dst = key
            edge = adj.get(src, {}).get(dst, {}).get(type_)
            if edge is not None:
                out[key] = edge
        return out

    def find_nodes(
        self,
        *,
        name: str | None = None,
        type: str | None = None,
        props: dict[str, object] | None = None,
        limit: int | None = None,
    ) -> list[Node]:
        candidates: set[str] | None = None
        if name is not None or type is not None:
            self._index()
        if name is not None:
            candidates = set(self._by_name.get(name, ()))
        if type is not None:
            typed = self._by_type.get(type, set())
            candidates = set(typed) if candidates is None else candidates & typed
        nodes = self._nodes
        handles: Iterable[str] = sorted(candidates) if candidates is not None else nodes
        out: list[Node] = []
        for h in handles:
            node = nodes[h]
            if props and any(node.props.get(k) != v for k, v in props.items()):
                continue
            out.append(node)
            if limit is not None and len(out) >= limit:
                break
        return out

    def neighbors(
        self,
        handle: str,
        *,
        types: Collection[str] | None = None,
        direction: Direction = "out",
        limit: int | None = None,
        offset: int = 0,
    ) -> list[Edge]:
        if handle not in self._nodes:
            return []
        adjs: list[Mapping[str, Mapping[str, Edge]]] = []
        if direction in ("out", "both"):
            adjs.append(self._out[handle])
        if direction in ("in", "both"):
            adjs.append(self._in[handle])
        edges: list[Edge] = []
        for adj in adjs:
            for keydict in adj.values():
                for type_, edge in keydict.items():
                    if types is None or type_ in types:
                        edges.append(edge)
        if direction == "both":  # a self-loop is seen from both sides; keep it once
            seen: set[EdgeKey] = set()
            edges = [e for e in edges if not (e.key in seen or seen.add(e.key))]
        edges.sort(key=lambda e: (e.type, e.src, e.dst))
        end = None if limit is None else offset + limit
        return edges[offset:end]

    def degree(
        self, handle: str, *, types: Collection[str] | None = None, direction: Direction = "both"
    ) -> int:
        if types is None and direction != "both" and handle in self._nodes:
            adj = self._out[handle] if direction == "out" else self._in[handle]
            return sum(map(len, adj.values()))
        return len(self.neighbors(handle, types=types, direction=direction))

    def degrees(self) -> dict[str, int]:
        """Every node's number of edges (both directions, a self-loop once) in one pass:
        what ``degree(h)`` gives for each node, without a neighbor list per node."""
        succ, pred = self._out, self._in
        out: dict[str, int] = {}
        for h in self._nodes:
            d = sum(map(len, succ[h].values())) + sum(map(len, pred[h].values()))
            loops = succ[h].get(h)
            out[h] = d - len(loops) if loops else d
        return out

    def iter_nodes(self) -> Iterator[Node]:
        return iter(self._nodes.values())

    def iter_edges(self) -> Iterator[Edge]:
        return (edge for nbrs in self._out.values() for keydict in nbrs.values()
                for edge in keydict.values())

    def count_nodes(self) -> int:
        return len(self._nodes)

    def count_edges(self) -> int:
        return sum(self._edge_counts.values())  # O(edge types)

    def counts_by_type(self) -> tuple[dict[str, int], dict[str, int]]:
        self._index()
        nodes = {t: len(hs) for t, hs in sorted(self._by_type.items())}
        edges = {t: c for t, c in sorted(self._edge_counts.items()) if c}
        return nodes, edges

    # -- networkx export ------------------------------------------------------------------
    def to_networkx(self) -> nx.MultiDiGraph:
        """A new networkx MultiDiGraph of the store, for graph algorithms: node attribute
        ``n`` is the Node, each edge is keyed by its type with attribute ``e``, the Edge.
        Same node and edge order as :meth:`iter_nodes` / :meth:`iter_edges`. O(V + E).
        networkx is imported here, not with the store: 0.1 s of every process's start-up."""
        import networkx as nx

        g = nx.MultiDiGraph()
        g.add_nodes_from((h, {"n": n}) for h, n in self._nodes.items())
        g.add_edges_from((e.src, e.dst, e.type, {"e": e}) for e in self.iter_edges())
        return g

    @property
    def graph(self) -> nx.MultiDiGraph:
        """:meth:`to_networkx`, built once per state of the store (rebuilt after a write);
        treat it as read-only: writing to it does not change the store."""
        if self._export is None or self._export[0] != self._writes:
            self._export = (self._writes, self.to_networkx())
        return self._export[1]

    # -- snapshot -------------------------------------------------------------------------
    def save_snapshot(self, path: Path, meta: dict[str, Any]) -> None:
        """Write every record atomically (temp file + rename), with ``meta`` (e.g. the KB
        position it reflects), in ``engine.snapshot``'s format: row chunks, each document id and
        type name once (all of WordNet: 80 MB instead of 108, about 3/4 of the CPU)."""
        tmp = path.with_suffix(".tmp")
        with open(tmp, "wb") as f:
            write_snapshot(f, meta, self._nodes, filter(None, self._pairs), self.count_edges())
        tmp.replace(path)

    def load_snapshot(self, path: Path) -> dict[str, Any]:
        """Replace the graph with the snapshot's records; returns its ``meta``. ValueError
        (the graph as it was) for a file of another version; a file cut short leaves the
        store empty, and the callers replay the KB."""
        with open(path, "rb") as f:
            reader = SnapshotReader(f, path)
            self.clear()
            pair: list[Any] = [None, None, {}]  # the pair being filled, across chunks
            try:
                for tag, records in reader.chunks():
                    if tag == "n":
                        self.put_nodes(records)  # type: ignore[arg-type]
                    else:
                        self._load_edges(records, pair)  # type: ignore[arg-type]
            except BaseException:
                self.clear()
                raise
        return reader.meta

    def _load_edges(self, edges: list[Edge], pair: list[Any]) -> None:
        """``put_edges`` for a snapshot's edges into the store it is filling: they come pair
        by pair (a node pair's edges one after another, each pair once; ``pair``: the last
        one, which may go on in the next chunk), and none is stored yet, so each pair gets
        its inner dict at once and nothing is merged or taken back (a failed load clears
        the store), where a general ``put_edges`` looks up both ends of every edge.
        ValueError for a file that breaks that order or names a node it does not hold."""
        succ, pred, counts = self._out, self._in, self._edge_counts
        add_pair = self._pairs.append
        src0, dst0, keydict = pair
        for edge in edges:
            src, dst, type_ = edge.src, edge.dst, edge.type
            if src != src0 or dst != dst0:
                try:
                    out, inn = succ[src], pred[dst]
                except KeyError as exc:
                    raise ValueError(f"snapshot: edge {edge.key} names node {exc.args[0]!r}, "
                                     "which the file does not hold; replay instead") from None
                if dst in out:
                    raise ValueError(f"snapshot: the edges from {src!r} to {dst!r} are not "
                                     "one after another; replay instead")
                keydict = out[dst] = inn[src] = {}
                add_pair(keydict)
                src0, dst0 = src, dst
            n = len(keydict)
            keydict[type_] = edge
            if len(keydict) == n:
                raise ValueError(f"snapshot: edge {edge.key} is written twice; replay instead")
            counts[type_] += 1
        pair[:] = (src0, dst0, keydict)
        self._writes += 1
