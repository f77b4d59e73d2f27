"""The scale-out graph store: the GraphStore protocol on a Bolt server (Neo4j 5, ArcadeDB).

Storage layout (what a Cypher user of the database sees):

- Every node carries the common label ``:Node`` (unique constraint on ``handle``, index on
  ``name``) plus its node type as a second label (``:Node:Concept``), which is how nodes
  are found by type (``type_match``). Fields
  are properties: ``handle id name type belief media sources created_at updated_at
  approvals disapprovals``, and ``props`` as a JSON string (Neo4j cannot store maps, and
  JSON keeps nested values exactly). Top-level props whose key is an identifier and whose
  value is a string, number, boolean or a list of one of those are also copied into
  ``prop_<key>`` properties, so that Cypher (and the RQL compiler) can filter on them.
- Every edge is a relationship whose type is the edge type (``-[:CanUse]->``), with
  ``belief props(JSON) sources created_at updated_at approvals disapprovals``.

Values always travel as parameters. Labels and relationship types cannot be parameters in
Cypher, so they are placed into the query text only after validation: edge types against
the registry (engine.model.EDGE_TYPES), node types against the identifier pattern (a type
that is not an identifier gets no label of its own and is found by its property), and
backtick-quoted in any case.

Portability: only standard Cypher (UNWIND, MATCH, MERGE, CREATE, SET, REMOVE, DETACH DELETE,
count, type, properties, startNode, endNode) and Neo4j 5's schema syntax, which ArcadeDB also
accepts; no APOC, no ``CALL {} IN TRANSACTIONS``, no engine-specific functions. Workarounds:

- ArcadeDB gives a vertex its labels as one record type and changes labels by re-creating
  the record; inside an explicit transaction the unique handle index still holds the old
  record's key, so ``MERGE (n:Node {handle}) SET n:Concept`` and ``REMOVE n:A SET n:B`` fail
  there. New nodes are therefore found first (one read) and CREATEd with all their labels,
  and the rare type change runs as an auto-commit statement of its own.
- Large deletes go in bounded chunks (``WITH n LIMIT k DETACH DELETE n``) instead of
  ``CALL {} IN TRANSACTIONS`` (Neo4j only).

Concurrency: the graph builder is the single writer. Two processes creating the same new
handle at once would make one of them fail on the unique constraint (nothing is lost: the
KB keeps the feed queued).
"""

from __future__ import annotations

import json
import math
import re
from collections import defaultdict
from collections.abc import Callable, Collection, Iterable, Iterator
from typing import Any
from urllib.parse import unquote, urlsplit

from engine.model import EDGE_TYPES, Edge, EdgeKey, Node, check_edge_type
from engine.store import Direction

NODE_LABEL = "Node"
PROP_PREFIX = "prop_"
SCHEMA = (
    # Neo4j 5 syntax; ArcadeDB accepts the same statements.
    f"CREATE CONSTRAINT node_handle IF NOT EXISTS FOR (n:{NODE_LABEL}) REQUIRE n.handle IS UNIQUE",
    f"CREATE INDEX node_name IF NOT EXISTS FOR (n:{NODE_LABEL}) ON (n.name)",
)
# No index on ``type``: the type is also a label, and a label scan finds a type's nodes
# (a low-cardinality property index would only slow every write down).
_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,127}\Z")
_INT64 = (-(2**63), 2**63 - 1)
NODE_FIELDS = ("handle", "id", "name", "type", "belief", "media", "sources", "created_at",
               "updated_at", "approvals", "disapprovals")
EDGE_FIELDS = ("belief", "sources", "created_at", "updated_at", "approvals", "disapprovals")


class BoltStoreError(RuntimeError):
    """A Bolt store that cannot be opened or used (bad URL, server unreachable)."""


# -- names that go into query text ------------------------------------------------------------
def type_label(node_type: str | None) -> str:
    """``:`Type``` for a node type that is a plain identifier other than ``Node``, else ''
    (such a node keeps only ``:Node`` and is found by its ``type`` property)."""
    if node_type is not None and node_type != NODE_LABEL and _IDENT.match(node_type):
        return f":`{node_type}`"
    return ""


def type_match(var: str, node_type: str | None) -> str:
    """The node pattern ``(var:Node)``, with the type's label when it has one
    (``type_label``); callers still compare ``var.type``, so a node whose type label was
    never cleaned up cannot match."""
    return f"({var}:{NODE_LABEL}{type_label(node_type)})"


def rel_type(edge_type: str) -> str:
    """A registered edge type as a quoted relationship type (UnknownEdgeType otherwise)."""
    check_edge_type(edge_type)
    if not _IDENT.match(edge_type):  # the registry only admits CamelCase; belt and braces
        raise ValueError(f"edge type '{edge_type}' cannot be a relationship type")
    return f"`{edge_type}`"


def rel_pattern(types: Collection[str] | None) -> str | None:
    """``:`A`|`B``` for the registered ones among ``types`` ('' for any type), or None when
    none of them is registered: no edge of an unregistered type can be in the store."""
    if types is None:
        return ""
    known = sorted({t for t in types if t in EDGE_TYPES})
    if not known:
        return None
    return ":" + "|".join(rel_type(t) for t in known)


def flat_prop_key(key: str) -> str | None:
    """The property a top-level prop is copied into, or None when it is not copied."""
    return PROP_PREFIX + key if _IDENT.match(key) else None


def flat_value(value: Any) -> Any:
    """``value`` if Neo4j can store it as a property, else None (then only the JSON has it)."""
    if isinstance(value, bool | str):
        return value
    if isinstance(value, int):
        return value if _INT64[0] <= value <= _INT64[1] else None
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, list) and value:
        # Neo4j stores homogeneous arrays only (no mixing, not even int with float).
        kinds = {type(v) if isinstance(v, bool | str | int | float) else None for v in value}
        if len(kinds) == 1 and None not in kinds and all(flat_value(v) is not None for v in value):
            return value
    return None


# -- records <-> properties -------------------------------------------------------------------
def _dumps(props: dict[str, Any]) -> str:
    return json.dumps(props, sort_keys=True, ensure_ascii=False, separators=(",", ":"))


def node_row(node: Node) -> dict[str, Any]:
    """The property map a node is stored as."""
    row: dict[str, Any] = {f: getattr(node, f) for f in NODE_FIELDS}
    row["media"] = list(node.media)
    row["sources"] = list(node.sources)
    row["props"] = _dumps(node.props)
    row["mentions"] = json.dumps(node.mentions, separators=(",", ":"))  # the inference's
    for key, value in node.props.items():
        flat_key, flat = flat_prop_key(key), flat_value(value)
        if flat_key is not None and flat is not None:
            row[flat_key] = flat
    return row


def node_from_props(p: dict[str, Any]) -> Node:
    """A Node from the property map it was stored as."""
    return Node(
        handle=p["handle"], name=p.get("name", p["handle"]), type=p.get("type", "Concept"),
        belief=float(p.get("belief", 0.5)), props=json.loads(p.get("props") or "{}"),
        media=list(p.get("media") or []), sources=list(p.get("sources") or []),
        created_at=float(p.get("created_at", 0.0)), updated_at=float(p.get("updated_at", 0.0)),
        id=p.get("id", ""), approvals=int(p.get("approvals", 0)),
        disapprovals=int(p.get("disapprovals", 0)), mentions=json.loads(p.get("mentions") or "[]"),
    )


def edge_row(edge: Edge) -> dict[str, Any]:
    """The property map an edge is stored as (its endpoints and type are the relationship)."""
    row: dict[str, Any] = {f: getattr(edge, f) for f in EDGE_FIELDS}
    row["sources"] = list(edge.sources)
    row["props"] = _dumps(edge.props)
    for key, value in edge.props.items():  # as node_row: RQL's edge conditions compare these
        flat_key, flat = flat_prop_key(key), flat_value(value)
        if flat_key is not None and flat is not None:
            row[flat_key] = flat
    return row


def edge_from_props(src: str, type_: str, dst: str, p: dict[str, Any]) -> Edge:
    """An Edge from its endpoints, type and the property map it was stored as."""
    return Edge(
        src=src, type=type_, dst=dst, belief=float(p.get("belief", 0.5)),
        props=json.loads(p.get("props") or "{}"), sources=list(p.get("sources") or []),
        created_at=float(p.get("created_at", 0.0)), updated_at=float(p.get("updated_at", 0.0)),
        approvals=int(p.get("approvals", 0)), disapprovals=int(p.get("disapprovals", 0)),
    )


def _chunks(items: list[Any], size: int) -> Iterator[list[Any]]:
    for i in range(0, len(items), size):
        yield items[i:i + size]


def parse_bolt_url(url: str) -> tuple[str, tuple[str, str] | None, str | None]:
    """``bolt://user:pass@host:port/db`` -> (driver URI without credentials, auth, database).

    User and password are percent-decoded, so a password with ``@`` or ``/`` is written
    ``%40`` / ``%2F``. A missing path means the server's default database.
    """
    parts = urlsplit(url)
    if parts.scheme not in ("bolt", "neo4j", "bolt+s", "neo4j+s", "bolt+ssc", "neo4j+ssc"):
        raise BoltStoreError(f"'{url}' is not a Bolt URL: use bolt://user:pass@host:port/db")
    if not parts.hostname:
        raise BoltStoreError(f"'{url}' names no host: use bolt://user:pass@host:port/db")
    host = f"[{parts.hostname}]" if ":" in parts.hostname else parts.hostname
    uri = f"{parts.scheme}://{host}" + (f":{parts.port}" if parts.port else "")
    auth = None
    if parts.username is not None:
        auth = (unquote(parts.username), unquote(parts.password or ""))
    database = unquote(parts.path.strip("/")) or None
    return uri, auth, database


class BoltStore:
    """GraphStore on the official ``neo4j`` driver; writes are batched ``UNWIND`` statements,
    one transaction per batch."""

    kind = "bolt"

    def __init__(self, driver: Any, *, database: str | None = None, batch_size: int = 1000,
                 owns_driver: bool = True, ensure_schema: bool = True) -> None:
        self.driver = driver
        self.database = database
        self.batch_size = batch_size
        self._owns_driver = owns_driver
        if ensure_schema:
            self.ensure_schema()

    @classmethod
    def from_url(cls, url: str, *, user: str | None = None, password: str | None = None,
                 database: str | None = None, **kwargs: Any) -> BoltStore:
        """Open ``bolt://user:pass@host:port/db``; the keyword arguments fill in what the URL
        leaves out (credentials and database from the settings, for instance)."""
        import neo4j  # the driver is only needed by this backend

        uri, auth, db = parse_bolt_url(url)
        if auth is None and user is not None:
            auth = (user, password or "")
        driver = neo4j.GraphDatabase.driver(uri, auth=auth)
        try:
            driver.verify_connectivity()
        except Exception as exc:
            driver.close()
            raise BoltStoreError(f"cannot reach the Bolt server at {uri}: {exc}") from exc
        return cls(driver, database=db or database, **kwargs)

    def ensure_schema(self) -> None:
        """The handle constraint and the name / type indexes (idempotent)."""
        for statement in SCHEMA:
            self._run(statement)

    def close(self) -> None:
        if self._owns_driver:
            self.driver.close()

    # -- plumbing -------------------------------------------------------------------------
    def _session(self) -> Any:
        return self.driver.session(database=self.database)

    def _run(self, query: str, **params: Any) -> list[Any]:
        """One auto-commit statement; its records."""
        with self._session() as s:
            return list(s.run(query, params))

    def _read(self, query: str, **params: Any) -> list[Any]:
        # Auto-commit: one network round trip (RUN + PULL pipelined); a managed read
        # transaction adds BEGIN and COMMIT, and a single statement gains nothing from it.
        with self._session() as s:
            return list(s.run(query, params))

    def _write(self, work: Callable[[Any], Any]) -> Any:
        with self._session() as s:
            return s.execute_write(work)

    def run_cypher(self, query: str, params: dict[str, Any] | None = None, *,
                   timeout_s: float | None = None) -> list[dict]:
        """Run one read query (from the RQL compiler); records as dicts. ``timeout_s`` is
        the transaction timeout the server enforces (Neo4j does; ArcadeDB ignores it)."""
        import neo4j

        q = neo4j.Query(query, timeout=timeout_s) if timeout_s is not None else query
        with self._session() as s:  # auto-commit: one round trip (see _read)
            return [r.data() for r in s.run(q, params or {})]

    # -- writes ---------------------------------------------------------------------------
    def put_nodes(self, nodes: Iterable[Node]) -> None:
        by_handle = {n.handle: n for n in nodes}  # last one wins, as in a sequence of puts
        for batch in _chunks(list(by_handle.values()), self.batch_size):
            self._put_node_batch(batch)

    def _put_node_batch(self, batch: list[Node]) -> None:
        rows = {n.handle: node_row(n) for n in batch}
        found = self._read(
            f"UNWIND $hs AS h MATCH (n:{NODE_LABEL} {{handle: h}}) RETURN n.handle AS h, "
            "n.type AS t", hs=list(rows))
        old_type = {r["h"]: r["t"] for r in found}
        relabel: dict[tuple[str, str], list[str]] = defaultdict(list)
        for h, t in old_type.items():
            if t != rows[h]["type"]:
                relabel[(t, rows[h]["type"])].append(h)
        for (old, new), handles in relabel.items():
            # Auto-commit on purpose: see the module docstring (ArcadeDB label changes).
            drop, add = type_label(old), type_label(new)
            self._run(f"UNWIND $hs AS h MATCH (n:{NODE_LABEL} {{handle: h}})"
                      + (f" REMOVE n{drop}" if drop else "")
                      + (f" SET n{add}, n.type = $t" if add else " SET n.type = $t"),
                      hs=handles, t=new)
        new_by_type: dict[str, list[dict]] = defaultdict(list)
        existing: list[dict] = []
        for h, row in rows.items():
            (existing if h in old_type else new_by_type[row["type"]]).append(row)

        def work(tx: Any) -> None:
            if existing:
                tx.run(f"UNWIND $rows AS r MATCH (n:{NODE_LABEL} {{handle: r.handle}}) SET n = r",
                       rows=existing).consume()
            for type_, new_rows in new_by_type.items():
                tx.run(f"UNWIND $rows AS r CREATE (n:{NODE_LABEL}{type_label(type_)}) SET n = r",
                       rows=new_rows).consume()

        self._write(work)

    def put_edges(self, edges: Iterable[Edge]) -> None:
        by_key = {e.key: e for e in edges}
        for batch in _chunks(list(by_key.values()), self.batch_size):
            by_type: dict[str, list[dict]] = defaultdict(list)
            for e in batch:
                by_type[rel_type(e.type)].append({"src": e.src, "dst": e.dst, "p": edge_row(e)})
            self._write(lambda tx, by_type=by_type: self._put_edge_batch(tx, by_type))

    @staticmethod
    def _put_edge_batch(tx: Any, by_type: dict[str, list[dict]]) -> None:
        for rel, rows in by_type.items():
            written = tx.run(
                f"UNWIND $rows AS r MATCH (a:{NODE_LABEL} {{handle: r.src}}) "
                f"MATCH (b:{NODE_LABEL} {{handle: r.dst}}) MERGE (a)-[e:{rel}]->(b) SET e = r.p "
                "RETURN count(*) AS c", rows=rows).single()["c"]
            if written != len(rows):  # an endpoint is missing: raising rolls the batch back
                ends = sorted({r["src"] for r in rows} | {r["dst"] for r in rows})
                have = {r["h"] for r in tx.run(
                    f"UNWIND $hs AS h MATCH (n:{NODE_LABEL} {{handle: h}}) RETURN n.handle AS h",
                    hs=ends)}
                bad = next(r for r in rows if r["src"] not in have or r["dst"] not in have)
                missing = bad["src"] if bad["src"] not in have else bad["dst"]
                key = (bad["src"], rel.strip("`"), bad["dst"])
                raise KeyError(f"edge {key}: node '{missing}' does not exist")

    def delete_nodes(self, handles: Iterable[str]) -> None:
        for batch in _chunks(list(dict.fromkeys(handles)), self.batch_size):
            self._write(lambda tx, b=batch: tx.run(
                f"UNWIND $hs AS h MATCH (n:{NODE_LABEL} {{handle: h}}) DETACH DELETE n",
                hs=b).consume())

    def delete_edges(self, keys: Iterable[EdgeKey]) -> None:
        by_type: dict[str, list[list[str]]] = defaultdict(list)
        for src, type_, dst in dict.fromkeys(keys):
            if type_ in EDGE_TYPES:  # an unregistered type cannot be stored: nothing to delete
                by_type[type_].append([src, dst])
        for type_, pairs in by_type.items():
            for batch in _chunks(pairs, self.batch_size):
                self._write(lambda tx, b=batch, t=type_: tx.run(
                    f"UNWIND $ks AS k MATCH (a:{NODE_LABEL} {{handle: k[0]}})-[e:{rel_type(t)}]->"
                    f"(b:{NODE_LABEL} {{handle: k[1]}}) DELETE e", ks=b).consume())

    def clear(self, chunk: int = 10_000) -> None:
        """Delete every :Node and its edges, in chunks (bounded transactions on any server)."""
        while True:
            n = self._run(f"MATCH (n:{NODE_LABEL}) WITH n LIMIT $k DETACH DELETE n "
                          "RETURN count(*) AS c", k=chunk)[0]["c"]
            if n < chunk:
                break

    # -- reads ----------------------------------------------------------------------------
    def get_nodes(self, handles: Iterable[str]) -> dict[str, Node]:
        out: dict[str, Node] = {}
        for batch in _chunks(list(dict.fromkeys(handles)), self.batch_size):
            for r in self._read(f"UNWIND $hs AS h MATCH (n:{NODE_LABEL} {{handle: h}}) "
                                "RETURN properties(n) AS p", hs=batch):
                node = node_from_props(r["p"])
                out[node.handle] = node
        return out

    def get_edges(self, keys: Iterable[EdgeKey]) -> dict[EdgeKey, Edge]:
        by_type: dict[str, list[list[str]]] = defaultdict(list)
        for src, type_, dst in dict.fromkeys(keys):
            if type_ in EDGE_TYPES:
                by_type[type_].append([src, dst])
        out: dict[EdgeKey, Edge] = {}
        for type_, pairs in by_type.items():
            for batch in _chunks(pairs, self.batch_size):
                for r in self._read(
                        f"UNWIND $ks AS k MATCH (a:{NODE_LABEL} {{handle: k[0]}})-[e:{rel_type(type_)}]->"
                        f"(b:{NODE_LABEL} {{handle: k[1]}}) RETURN k[0] AS s, k[1] AS d, "
                        "properties(e) AS p", ks=batch):
                    edge = edge_from_props(r["s"], type_, r["d"], r["p"])
                    out[edge.key] = edge
        return out

    def find_nodes(
        self,
        *,
        name: str | None = None,
        type: str | None = None,
        props: dict[str, object] | None = None,
        limit: int | None = None,
    ) -> list[Node]:
        where, params = [], {}
        if name is not None:
            where.append("n.name = $name")
            params["name"] = name
        if type is not None:
            where.append("n.type = $type")
            params["type"] = type
        for i, (key, value) in enumerate((props or {}).items()):
            # A pre-filter on the flattened copy, only where Cypher's equality is Python's:
            # strings, and numbers other than 0 / 1 (Python has True == 1, Cypher has not).
            flat_key = flat_prop_key(key)
            exact = isinstance(value, str) or (
                isinstance(value, int | float) and not isinstance(value, bool)
                and value not in (0, 1) and flat_value(value) is not None)
            if flat_key is not None and exact:
                where.append(f"n.`{flat_key}` = $p{i}")
                params[f"p{i}"] = value
        query = f"MATCH {type_match('n', type)}"
        if where:
            query += " WHERE " + " AND ".join(where)
        query += " RETURN properties(n) AS p ORDER BY n.handle"
        if limit is not None and not props:
            query += " LIMIT $limit"
            params["limit"] = limit
        out: list[Node] = []
        for r in self._read(query, **params):
            node = node_from_props(r["p"])
            if props and any(node.props.get(k) != v for k, v in props.items()):
                continue
            out.append(node)
            if limit is not None and len(out) >= limit:
                break
        return out

    def _edge_query(self, handle: str, types: Collection[str] | None, direction: Direction,
                    tail: str) -> str | None:
        rel = rel_pattern(types)
        if rel is None:
            return None
        start = f"MATCH (a:{NODE_LABEL} {{handle: $h}})"
        if direction == "out":
            return f"{start}-[e{rel}]->(b) WITH e, a.handle AS s, b.handle AS d {tail}"
        if direction == "in":
            return f"{start}<-[e{rel}]-(b) WITH e, b.handle AS s, a.handle AS d {tail}"
        if direction == "both":
            # DISTINCT: a self-loop matches the undirected pattern from both of its ends.
            return (f"{start}-[e{rel}]-() WITH DISTINCT e WITH e, startNode(e).handle AS s, "
                    f"endNode(e).handle AS d {tail}")
        raise ValueError(f"direction must be 'out', 'in' or 'both', not '{direction}'")

    def neighbors(
        self,
        handle: str,
        *,
        types: Collection[str] | None = None,
        direction: Direction = "out",
        limit: int | None = None,
        offset: int = 0,
    ) -> list[Edge]:
        # Same order as the memory store: (type, src, dst); strings compare by code point.
        tail = "RETURN type(e) AS t, s, d, properties(e) AS p ORDER BY t, s, d SKIP $offset"
        params: dict[str, Any] = {"h": handle, "offset": offset}
        if limit is not None:
            tail += " LIMIT $limit"
            params["limit"] = limit
        query = self._edge_query(handle, types, direction, tail)
        if query is None:
            return []
        return [edge_from_props(r["s"], r["t"], r["d"], r["p"])
                for r in self._read(query, **params)]

    def degree(
        self, handle: str, *, types: Collection[str] | None = None, direction: Direction = "both"
    ) -> int:
        query = self._edge_query(handle, types, direction, "RETURN count(*) AS c")
        if query is None:
            return 0
        return self._read(query, h=handle)[0]["c"]

    def degrees(self) -> dict[str, int]:
        """Every node's degree (both directions), in one query: what ``degree`` per node
        would give, without a round trip per node (the CLI's stats use it)."""
        return {r["h"]: r["c"] for r in self._read(
            f"MATCH (n:{NODE_LABEL}) OPTIONAL MATCH (n)-[e]-() "
            "RETURN n.handle AS h, count(DISTINCT e) AS c")}

    def iter_nodes(self) -> Iterator[Node]:
        """Streams (one session held open while the caller iterates)."""
        with self._session() as s:
            for r in s.run(f"MATCH (n:{NODE_LABEL}) RETURN properties(n) AS p"):
                yield node_from_props(r["p"])

    def iter_edges(self) -> Iterator[Edge]:
        with self._session() as s:
            for r in s.run(f"MATCH (a:{NODE_LABEL})-[e]->(b:{NODE_LABEL}) RETURN a.handle AS s, "
                           "type(e) AS t, b.handle AS d, properties(e) AS p"):
                yield edge_from_props(r["s"], r["t"], r["d"], r["p"])

    def count_nodes(self) -> int:
        return self._read(f"MATCH (n:{NODE_LABEL}) RETURN count(*) AS c")[0]["c"]

    def count_edges(self) -> int:
        return self._read(f"MATCH (:{NODE_LABEL})-[e]->(:{NODE_LABEL}) RETURN count(*) AS c"
                          )[0]["c"]

    def counts_by_type(self) -> tuple[dict[str, int], dict[str, int]]:
        nodes = {r["t"]: r["c"] for r in self._read(
            f"MATCH (n:{NODE_LABEL}) RETURN n.type AS t, count(*) AS c")}
        edges = {r["t"]: r["c"] for r in self._read(
            f"MATCH (:{NODE_LABEL})-[e]->(:{NODE_LABEL}) RETURN type(e) AS t, count(*) AS c")}
        return ({t: nodes[t] for t in sorted(nodes) if nodes[t]},
                {t: edges[t] for t in sorted(edges) if edges[t]})
