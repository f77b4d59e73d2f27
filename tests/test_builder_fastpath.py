"""The embedded write path's fast paths (bench/ingest_wordnet.py): each one gives what the
per-record path gives: the bulk validation of feeds at submission, the bulk union of exact
feeds at the builder. (The snapshot's format, memo-less pickles included: tests/test_snapshot.py.)"""

from __future__ import annotations

import orjson
import pytest
from fixtures_core import chain_feed
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from engine import input_policy as policy
from engine.asof import PastGraphs
from engine.builder import GraphBuilder
from engine.kb import KB, canonical_json
from engine.memory import MemoryStore
from engine.normalize import name_key
from engine.oplog import (
    EdgeOp,
    FeedbackOp,
    NodeOp,
    TypeOp,
    added_edges,
    added_nodes,
    parse_op,
    to_json,
)
from engine.resolve import resolve_by_name
from engine.runtime import Engine
from engine.settings import Settings
from engine.store import graph_signature
from ingest.bulk import fast_body
from ingest.errors import FeedError
from ingest.parser import _document, feed_body, submit_feeds, validate
from ingest.wordnet import wordnet_feeds


# -- bulk validation at submission (ingest/bulk.py) ---------------------------------------
def _schema_body(obj: dict) -> dict | None:
    """The reference: the schema's body, field by field, or None where it refuses."""
    try:
        return feed_body(validate(obj))
    except FeedError:
        return None


@pytest.mark.parametrize("names_only", [False, True])
def test_bulk_body_of_wordnet_feeds_is_the_schemas(names_only):
    feeds = list(wordnet_feeds(names_only=names_only, chunk_size=150, limit=300))
    feeds += list(wordnet_feeds(names_only=names_only, seeds=["mug.n.04"], limit=200))
    for feed in feeds:
        fast = fast_body(feed)
        assert fast is not None  # the common shape takes the fast path
        assert canonical_json(fast) == canonical_json(_schema_body(feed))


_GOOD = st.text(st.sampled_from(["a", "B", ".", "é", "_"]), min_size=1, max_size=3)
_ODD = st.text(st.sampled_from(["a", "_", " ", "\t", "\n", "\x00", "\x85", "\xa0", "\u2028",
                                "\u202e", "İ", "\ud800"]), max_size=4)
_NEAR = st.text(st.sampled_from(["a", "_", " "]), min_size=1, max_size=4)  # normalized?
_TEXT = st.one_of(_GOOD, _GOOD, _GOOD, _GOOD, _GOOD, _ODD)  # mostly what the schema keeps
_VALUE = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**65), 2**65) | _TEXT
    | st.floats(allow_nan=True, allow_infinity=True),
    lambda inner: st.lists(inner, max_size=2) | st.dictionaries(_TEXT, inner, max_size=2)
    | st.tuples(inner), max_leaves=6)
_PROPS = st.dictionaries(_GOOD, st.integers(0, 9) | _GOOD | st.lists(_GOOD, max_size=2),
                         max_size=3) | st.dictionaries(_TEXT, _VALUE, max_size=3)
_MAYBE = st.one_of(st.just(None), st.just(""), st.just([]), st.just({}), st.integers(0, 2))


_RATE = [0]  # 1 in how many values is odd in the feed being drawn (0: none)


def _odd(draw, good, i: int = 0):
    """Mostly a good value, sometimes (at the feed's rate) anything."""
    if _RATE[0] and not draw(st.integers(0, _RATE[0] - 1)):
        return draw(_MAYBE | _ODD | _NEAR | _NEAR.map(lambda t: f"{t}.{i}"))
    return draw(good)


def _node(draw, i: int) -> dict:
    spec: dict = {}
    if draw(st.integers(0, 3)):
        spec["handle"] = _odd(draw, _GOOD.map(lambda h: f"{h}{i}"), i)
    if "handle" not in spec or draw(st.booleans()):
        spec["name"] = _odd(draw, _GOOD.map(lambda n: f"{n} {i}"), i)
    if not draw(st.integers(0, 4)):
        spec["ref"] = _odd(draw, _GOOD.map(lambda r: f"r{r}{i}"), i)
    for key, good in (("type", st.sampled_from(["Concept", "Word", "Concept", "Word", "bad type"])),
                      ("context", st.lists(_TEXT, max_size=2)), ("props", _PROPS),
                      ("media", st.just([]) | st.just([{"uri": "x.png"}])),
                      ("extra", st.just(1))):
        if key == "extra" and _RATE[0] != 8:
            continue
        if not draw(st.integers(0, 2)):
            spec[key] = _odd(draw, good)
    return spec


def _ref(spec: dict) -> object:
    if isinstance(spec.get("ref"), str):
        return spec["ref"]
    if isinstance(spec.get("handle"), str):
        return spec["handle"]
    return name_key(spec["name"]) if isinstance(spec.get("name"), str) else "x"


@st.composite
def _feeds(draw):
    """A feed of good values with at most one odd one (or, 1 in 6, several)."""
    _RATE[0] = draw(st.sampled_from([0, 0, 0, 0, 0, 8]))
    nodes = [_node(draw, i) for i in range(draw(st.integers(0, 4)))]
    ends = st.sampled_from([_ref(n) for n in nodes] or ["x"])
    edges = []
    for _ in range(draw(st.integers(0, 4))):
        edge = {"src": _odd(draw, ends), "dst": _odd(draw, ends),
                "type": _odd(draw, st.sampled_from(["IsTypeOf", "HasPart", "IsTypeOf", "HasPart", "isTypeOf"]))}
        if draw(st.booleans()):
            edge["props"] = _odd(draw, _PROPS)
        edges.append(edge)
    feed = {"source": _odd(draw, st.sampled_from(["s", "wordnet", " s"])), "nodes": nodes}
    if edges or draw(st.booleans()):
        feed["edges"] = edges
    for key, good in (("source_version", _GOOD | st.just("")), ("source_url", _GOOD),
                      ("feed_type", st.just("generic") | _GOOD), ("props", _PROPS),
                      ("created_at", st.just("2024-01-01T00:00:00Z")), ("extra", st.just(1))):
        if key == "extra" and _RATE[0] != 8:
            continue
        if not draw(st.integers(0, 3)):
            feed[key] = _odd(draw, good)
    if draw(st.integers(0, 3)):  # one odd value somewhere
        where = draw(st.sampled_from(["feed"] + ["node"] * 3 * bool(nodes)
                                     + ["edge"] * 2 * bool(edges)))
        target = (feed if where == "feed" else draw(st.sampled_from(nodes)) if where == "node"
                  else draw(st.sampled_from(edges)))
        keys = {"feed": ["source", "source_version", "props", "nodes", "edges", "created_at"],
                "node": ["handle", "name", "ref", "type", "context", "props", "media"],
                "edge": ["src", "type", "dst", "props"]}[where]
        target[draw(st.sampled_from(keys))] = draw(
            _MAYBE | _ODD | _NEAR | _NEAR.map(lambda t: f"{t}.x")
            | st.dictionaries(_TEXT, _VALUE, max_size=2))
    return feed


@settings(max_examples=600, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_feeds())
def test_bulk_body_is_the_schemas_or_none(feed):
    fast = fast_body(feed)
    if fast is not None:  # accepted in bulk: the schema accepts it and makes the same body
        slow = _schema_body(feed)
        assert slow is not None
        assert canonical_json(fast) == canonical_json(slow)


def test_bulk_path_takes_what_the_schema_would_normalize_to_the_schema():
    feed = chain_feed("alpha", 0)
    assert fast_body(feed) is not None
    for change in ({"handle": "c 0", "ref": "c0"}, {"name": " c0"}, {"props": {"x": (1,)}},
                   {"props": {"x": float("nan")}}, {"media": [{"uri": "a.png"}]}):
        odd = {**feed, "nodes": [{**feed["nodes"][0], **change}, *feed["nodes"][1:]]}
        assert fast_body(odd) is None  # the schema judges (and words any error)
    policy.configure(max_depth=6)
    try:
        deep = {**feed, "props": {"a": {"b": {"c": {"d": {"e": {"f": 1}}}}}}}
        assert fast_body(deep) is None and _schema_body(deep) is None
    finally:
        policy.configure(max_depth=policy.DEFAULT_MAX_DEPTH)


def test_submit_in_bulk_stores_the_documents_the_schema_path_stores(tmp_path):
    feeds = list(wordnet_feeds(chunk_size=100, limit=200))
    fast_kb, slow_kb = KB(tmp_path / "fast.sqlite"), KB(tmp_path / "slow.sqlite")
    try:
        fast = submit_feeds(fast_kb, feeds)
        slow = submit_feeds(slow_kb, feeds, bulk=False)
        assert [s.id for s in fast] == [s.id for s in slow]  # content addresses: same bodies
        for a, b in zip(fast_kb.queued(10), slow_kb.queued(10), strict=True):
            assert (a.body, a.source) == (b.body, b.source)
            assert {k: v for k, v in a.meta.items() if k != "seal"} == \
                {k: v for k, v in b.meta.items() if k != "seal"}
    finally:
        fast_kb.close()
        slow_kb.close()


_NEAR_MISSES = ["", " ", "_", "a_", "_a", "a__b", "a b", " a", "a ", "a  b", "a\tb", "a\nb",
                "a\x00b", "a\x1fb", "a\x85b", "a\xa0b", "a\u2028b", "a\u202eb", "a\u3000b", "İ",
                "a.B_c", "\ud800"]


@pytest.mark.parametrize("where,key", [
    ("feed", "source"), ("node", "handle"), ("node", "ref"), ("node", "name"),
    ("node", "type"), ("edge", "src"), ("edge", "dst"), ("edge", "type"),
    ("named", "name"), ("named", "ref")])
def test_bulk_body_of_every_near_miss_string_is_the_schemas_or_none(where, key):
    """Each string rule (normalized handles and names, control characters, empty values) at
    each place: the fast path takes the value only where the schema keeps it as it is."""
    taken = 0
    for value in _NEAR_MISSES:
        feed = chain_feed("alpha", 0)
        feed["nodes"].append({"name": "a b", "type": "Concept"})  # a name-only spec, ref a_b
        feed["edges"].append({"src": "c2", "type": "HasPart", "dst": "a_b"})
        target = {"feed": feed, "node": feed["nodes"][0], "edge": feed["edges"][0],
                  "named": feed["nodes"][-1]}[where]
        target[key] = value
        if where == "node" and key == "handle":  # the edges' refs still point at it
            target["ref"] = "c0"
        if where == "node" and key == "ref":
            feed["edges"][0]["src"] = value
        if where == "edge" and key in ("src", "dst"):  # a node it points at
            feed["nodes"].append({"handle": value, "name": "extra"})
        if where == "named" and key == "ref":
            feed["edges"][-1]["dst"] = value
        fast = fast_body(feed)
        if fast is not None:
            taken += 1
            slow = _schema_body(feed)
            assert slow is not None, value
            assert canonical_json(fast) == canonical_json(slow), value
    assert taken or key == "type"  # some are kept as they are (none is a type)


# -- the builder's bulk union, end to end -------------------------------------------------
def _ingest(tmp_path, name: str, feeds: list[dict], *, fast: bool) -> tuple:
    """(graph signature, ops log) of ``feeds`` submitted and built through one path."""
    engine = Engine(Settings(data_dir=tmp_path / name, starter_knowledge="none"))
    try:
        engine.builder.bulk = fast
        # submit_feeds' documents, received at one time in both runs (timestamps are data)
        engine.kb.submit_many([_document(f, bulk=fast) for f in feeds], seal=True,
                              received_at=1.7e9)
        report = engine.drain()
        assert report.rejected == 0
        ops = [(doc_id, [op.to_json() for op in doc_ops]) for _, doc_id, doc_ops in engine.kb.ops()]
        return graph_signature(engine.store), ops
    finally:
        engine.close()


def test_wordnet_slice_gives_the_same_graph_through_the_fast_and_the_per_record_path(tmp_path):
    """Exact feeds (new nodes, then a second source over the same synsets: merges, beliefs)
    and names-only feeds (the inference's resolution, merges and splits) through the bulk
    validation and the builder's shortcuts, and through the schema and the general merge
    path one record at a time: the same nodes, edges, beliefs, handles and ops."""
    exact = list(wordnet_feeds(chunk_size=120, limit=360))
    again = [{**f, "source": "wordnet-mirror"} for f in wordnet_feeds(chunk_size=90, limit=180)]
    named = list(wordnet_feeds(names_only=True, chunk_size=60, seeds=["mug.n.04"], limit=120))
    named += wordnet_feeds(names_only=True, chunk_size=40, seeds=["plant.n.02", "bank.n.01"],
                           limit=120)
    feeds = exact + again + named
    fast = _ingest(tmp_path, "fast", feeds, fast=True)
    slow = _ingest(tmp_path, "slow", feeds, fast=False)
    assert fast[0] == slow[0]
    assert fast[1] == slow[1]
    nodes, edges = fast[0]
    assert len(nodes) > 1000 and len(edges) > 1000
    assert any(len(n["sources"]) > 1 for n in nodes)  # the second source merged into nodes
    kinds = {op["op"] for _, ops in fast[1] for op in ops}
    assert {"~n", "~e", "=n", "merge", "split"} <= kinds  # evidence merged, names resolved


def test_the_fast_paths_log_reads_back_the_same_through_rebuild_and_restart(tmp_path):
    """The ops log's node and edge rows are stored as field tuples: what its readers get
    (``KB.ops``: explain, undo, search, replicas) is the per-record path's; a rebuild from
    the KB writes the same log and graph again; the graph as of a past position, and a
    restart from the snapshot or from a replay of the KB, give the per-record graph."""
    feeds = list(wordnet_feeds(chunk_size=120, limit=240))
    feeds += [{**f, "source": "wordnet-mirror"} for f in wordnet_feeds(chunk_size=90, limit=90)]
    slow = _ingest(tmp_path, "slow", feeds, fast=False)
    settings = Settings(data_dir=tmp_path / "fast", starter_knowledge="none")
    engine = Engine(settings)
    try:
        engine.kb.submit_many([_document(f, bulk=True) for f in feeds], seal=True,
                              received_at=1.7e9)
        engine.drain()
        log = [(d, [op.to_json() for op in ops]) for _, d, ops in engine.kb.ops()]
        assert (graph_signature(engine.store), log) == slow
        engine.rebuild()
        assert [(d, [op.to_json() for op in ops]) for _, d, ops in engine.kb.ops()] == log
        assert graph_signature(engine.store) == slow[0]
        # as of a past position (a replay through the fast paths): the per-record graph of
        # the documents applied by then
        past = PastGraphs(engine.kb, tmp_path / "asof", every=2, cache_size=0)
        middle = len(feeds) // 2
        assert graph_signature(past.graph(middle)) == _ingest(
            tmp_path, "slow-middle", feeds[:middle], fast=False)[0]
    finally:
        engine.close()
    warm = Engine(settings)
    try:
        assert warm.loaded["from"] == "snapshot" and graph_signature(warm.store) == slow[0]
    finally:
        warm.close()
    warm.snapshot_path.unlink()
    cold = Engine(settings)
    try:
        assert cold.loaded["from"] == "replay" and graph_signature(cold.store) == slow[0]
    finally:
        cold.close()


def test_node_and_edge_records_are_stored_as_field_tuples_and_read_back_as_records():
    records = [NodeOp("+n", "cup"), EdgeOp("+e", "cup", "HasPart", "handle"),
               FeedbackOp("approve", handle="cup"), NodeOp("~n", "cup"),
               EdgeOp("~e", "cup", "HasPart", "handle"), TypeOp("HasWeights")]
    stored = orjson.loads(orjson.dumps(to_json(records)))
    assert stored[0] == ["+n", "cup"] and stored[1] == ["+e", "cup", "HasPart", "handle"]
    assert stored[2] == records[2].to_json()  # other kinds: their objects
    assert [parse_op(row) for row in stored] == records
    assert added_nodes(["a", "b"]) == [NodeOp("+n", "a"), NodeOp("+n", "b")]
    assert added_edges([("a", "HasPart", "b")]) == [EdgeOp("+e", "a", "HasPart", "b")]
    assert added_edges([("a", "HasPart", "b")])[0].key == ("a", "HasPart", "b")


def test_an_exact_feed_asks_the_resolver_nothing_on_the_bulk_path(tmp_path):
    """A spec with a handle denotes that handle (every resolver's rule): the bulk path asks
    no resolver for an exact feed and builds the graph the per-record path builds."""
    feeds = [chain_feed("alpha", 0, width=6), chain_feed("beta", 3, width=6)]
    asked: list[str] = []

    def counting(store, spec, pending):
        asked.append(spec.get("handle") or spec["name"])
        return resolve_by_name(store, spec, pending)

    signatures = []
    for bulk in (True, False):
        kb = KB(tmp_path / f"kb{bulk}.sqlite")
        try:
            kb.submit_many([_document(f, bulk=True) for f in feeds], received_at=1.7e9)
            builder = GraphBuilder(kb, MemoryStore(), resolver=counting)
            builder.bulk = bulk
            assert builder.run().applied == 2
            signatures.append(graph_signature(builder.store))
            if bulk:
                assert asked == []
        finally:
            kb.close()
    assert len(asked) == 12 and signatures[0] == signatures[1]
