"""Golden queries guard every ingest (issue 18, item 2): a feed that changes a golden answer is
held, the graph is as if it never came, later feeds go on, and an approval (or the golden
query's update) applies it at its approval position. Real engine, KB and RQL."""

from __future__ import annotations

import random
from pathlib import Path

import pytest

import rql
from api.runtime import open_engine
from engine.golden import KIND, GoldenError, check_expect, golden_body, judge, retire_body
from engine.golden_guard import Journal, NotHeld
from engine.memory import MemoryStore
from engine.model import Edge, Node
from engine.runtime import Engine
from engine.settings import Settings
from engine.store import GraphStore, graph_signature
from ingest.parser import submit_feeds

COLOR = "map(\\v -> v.color) (fetch ({handle: 'mug'}))"
USES = "fetch ({handle: $h}) -['CanUse']-> (v)"
SEED = {"source": "lab", "nodes": [{"handle": "mug", "props": {"color": "white"}},
                                   {"handle": "human"}, {"handle": "cup"}],
        "edges": [{"src": "human", "type": "CanUse", "dst": "mug"},
                  {"src": "human", "type": "CanUse", "dst": "cup"}]}
REPAINT = {"source": "painter", "nodes": [{"handle": "mug", "props": {"color": "black"}},
                                          {"handle": "knife"}],
           "edges": [{"src": "mug", "type": "SimilarTo", "dst": "knife"}]}
SPOON = {"source": "lab2", "nodes": [{"handle": "human"}, {"handle": "spoon"}],
         "edges": [{"src": "human", "type": "CanUse", "dst": "spoon"}]}


def mark(engine: Engine, name: str, program: str, expect: dict, params: dict | None = None,
         nonce: str = "1") -> str:
    body = golden_body(name, program, expect, params=params, user="op", nonce=nonce)
    doc_id = engine.kb.submit(KIND, body, source="op").id
    engine.drain()
    assert engine.kb.get(doc_id).status == "applied"
    return doc_id


@pytest.fixture
def engine(tmp_path: Path) -> Engine:
    eng = open_engine(Settings(data_dir=tmp_path / "data", starter_knowledge="none"))
    submit_feeds(eng.kb, [SEED])
    eng.drain()
    mark(eng, "color", COLOR, {"equals": ["white"]})
    mark(eng, "uses", USES, {"contains": "cup", "at_least": 2}, params={"h": "human"})
    yield eng
    eng.close()


def test_a_feed_that_changes_a_golden_answer_is_held_and_changes_nothing(engine: Engine) -> None:
    before = graph_signature(engine.store)
    bad, ok = submit_feeds(engine.kb, [REPAINT, SPOON])
    report = engine.drain(max_docs=1)
    assert (report.applied, report.held) == (0, 1)
    held = engine.kb.get(bad.id)
    assert held.status == "held" and held.applied_order is None
    assert held.reason == "golden 'color' broke: equals: lost ['white'], gained ['black']"
    assert graph_signature(engine.store) == before  # no trace of it in the graph
    # the later, independent feed goes on
    assert engine.drain().applied == 1
    assert engine.kb.get(ok.id).status == "applied"
    assert engine.store.get_nodes(["knife"]) == {}
    assert rql.execute(engine.store, COLOR)["result"] == ["white"]
    hold = engine.guard.holds.get(bad.id)
    assert hold is not None and hold.goldens == ["color"] and hold.released is None


def test_approval_applies_it_at_its_approval_position_and_rebuild_agrees(engine: Engine,
                                                                          tmp_path: Path) -> None:
    bad, ok = submit_feeds(engine.kb, [REPAINT, SPOON])
    engine.drain()
    engine.guard.holds.approve(bad.id, user="admin")
    assert engine.kb.get(bad.id).status == "queued"
    engine.drain()
    doc = engine.kb.get(bad.id)
    assert doc.status == "applied" and doc.applied_order > engine.kb.get(ok.id).applied_order
    assert rql.execute(engine.store, COLOR)["result"] == ["black"]
    assert engine.guard.holds.get(bad.id).released == "approved"
    live = graph_signature(engine.store)
    engine.rebuild()
    assert graph_signature(engine.store) == live
    engine.close()
    again = open_engine(Settings(data_dir=tmp_path / "data", starter_knowledge="none"))
    try:
        assert graph_signature(again.store) == live
    finally:
        again.close()


def test_approving_what_is_not_held_is_refused(engine: Engine) -> None:
    (ok,) = submit_feeds(engine.kb, [SPOON])
    engine.drain()
    with pytest.raises(NotHeld, match="is applied, not held"):
        engine.guard.holds.approve(ok.id, user="admin")
    with pytest.raises(KeyError):
        engine.guard.holds.approve("nope", user="admin")


def test_updating_the_golden_answer_releases_the_feeds_it_held(engine: Engine) -> None:
    (bad,) = submit_feeds(engine.kb, [REPAINT])
    engine.drain()
    assert engine.kb.get(bad.id).status == "held"
    mark(engine, "color", COLOR, {"equals": ["black"]}, nonce="2")
    engine.drain()
    assert engine.kb.get(bad.id).status == "applied"
    assert engine.guard.holds.get(bad.id).released == "golden changed"


def test_a_retired_golden_guards_nothing(engine: Engine) -> None:
    engine.kb.submit(KIND, retire_body("color", user="op", nonce="3"), source="op")
    engine.drain()
    (bad,) = submit_feeds(engine.kb, [REPAINT])
    engine.drain()
    assert engine.kb.get(bad.id).status == "applied"
    assert set(engine.guard.goldens()) == {"uses"}


def test_a_golden_that_already_fails_holds_nothing(engine: Engine) -> None:
    mark(engine, "never", USES, {"contains": "teapot"}, params={"h": "human"})
    (ok,) = submit_feeds(engine.kb, [SPOON])
    engine.drain()
    assert engine.kb.get(ok.id).status == "applied"


def test_held_status_survives_a_restart(engine: Engine, tmp_path: Path) -> None:
    (bad,) = submit_feeds(engine.kb, [REPAINT])
    engine.drain()
    engine.close()
    again = open_engine(Settings(data_dir=tmp_path / "data", starter_knowledge="none"))
    try:
        assert again.kb.get(bad.id).status == "held"
        assert again.store.get_nodes(["knife"]) == {}
        assert again.kb.counts().get("held") == 1
    finally:
        again.close()


def test_a_name_only_feed_through_the_inference_is_undone_exactly(engine: Engine) -> None:
    live = graph_signature(engine.store)
    feed = {"source": "crawler", "nodes": [{"ref": "m", "name": "mug", "props": {"color": "red"}},
                                           {"ref": "t", "name": "table"}],
            "edges": [{"src": "m", "type": "HasLocation", "dst": "t"}]}
    (doc,) = submit_feeds(engine.kb, [feed])
    engine.drain()
    assert engine.kb.get(doc.id).status == "held"  # resolved to 'mug': it repaints it
    assert graph_signature(engine.store) == live
    (ok,) = submit_feeds(engine.kb, [SPOON])
    engine.drain()
    assert engine.kb.get(ok.id).status == "applied"
    after = graph_signature(engine.store)
    engine.rebuild()
    assert graph_signature(engine.store) == after


def test_a_bad_golden_document_is_rejected_with_the_reason(engine: Engine) -> None:
    doc_id = engine.kb.submit(KIND, {"name": "x", "program": "1", "expect": {"most": 3}},
                              source="op").id
    engine.drain()
    doc = engine.kb.get(doc_id)
    assert doc.status == "rejected" and "unknown predicate 'most'" in doc.reason


@pytest.mark.parametrize("expect, message", [
    ({}, "one or more of"), ({"equals": "cup"}, "list of the answer's values"),
    ({"contains": 3}, "node handle or name"), ({"at_least": -1}, "count >= 0"),
    ({"belief_above": 1.5}, r"belief in \[0, 1\)"), ({"at_least": True}, "count >= 0"),
])
def test_bad_predicates_say_what_to_fix(expect: dict, message: str) -> None:
    with pytest.raises(GoldenError, match=message):
        check_expect(expect)


def node(handle: str, belief: float = 0.6, name: str | None = None) -> dict:
    return {"kind": "node", "handle": handle, "name": name or handle, "belief": belief}


def test_predicates_judge_answers() -> None:
    ans = {"result": [node("cup", 0.7), node("mug", 0.4, name="coffee mug")]}
    assert judge({"equals": ["mug", "cup"]}, ans) == []
    assert judge({"equals": ["cup"]}, ans) == ["equals: lost nothing, gained ['mug']"]
    assert judge({"contains": "coffee mug"}, ans) == []
    assert judge({"contains": "bowl"}, ans) == ["contains 'bowl': not in the answer (2 values)"]
    assert judge({"at_least": 3}, ans) == ["at_least 3: the answer has 2"]
    assert judge({"belief_above": 0.5}, ans) == ["belief_above 0.5: mug 0.400"]
    assert judge({"contains": "cup", "belief_above": 0.5}, ans) == []
    assert judge({"belief_above": 0.1}, {"result": []}) == [
        "belief_above 0.1: the answer has no believed values"]
    edge = {"kind": "edge", "src": "a", "type": "CanUse", "dst": "b", "belief": 0.9}
    assert judge({"contains": ["a", "CanUse", "b"], "equals": [["a", "CanUse", "b"]]},
                 {"result": [edge]}) == []
    assert judge({"equals": [3]}, {"result": 3}) == []


def test_the_journal_undoes_any_sequence_of_writes(store: GraphStore) -> None:
    """On every backend (the memory store and a real Bolt server)."""
    rng = random.Random(7)
    for _ in range(20 if isinstance(store, MemoryStore) else 4):
        store.clear()
        handles = [f"n{i}" for i in range(8)]
        store.put_nodes(Node(h, h) for h in handles[:5])
        store.put_edges(Edge(a, "SimilarTo", b) for a, b in zip(handles[:4], handles[1:5], strict=True))
        before = graph_signature(store)
        journal = Journal(store)
        for _ in range(12):
            op = rng.choice(["pn", "pe", "dn", "de"])
            have = [n.handle for n in store.iter_nodes()]
            if op == "pn":
                journal.put_nodes([Node(rng.choice(handles), "x", belief=rng.random())])
            elif op == "pe" and len(have) >= 2:
                a, b = rng.sample(have, 2)
                journal.put_edges([Edge(a, rng.choice(["CanUse", "HasPart"]), b)])
            elif op == "dn" and have:
                journal.delete_nodes([rng.choice(have)])
            elif op == "de":
                journal.delete_edges([e.key for e in list(store.iter_edges())[:1]])
        journal.undo()
        assert graph_signature(store) == before


def test_the_kb_holds_only_queued_documents_and_requeues_only_held_ones(engine: Engine) -> None:
    (doc,) = submit_feeds(engine.kb, [SPOON])
    assert engine.kb.requeue_held(doc.id) is False  # queued, not held
    engine.kb.mark_held(doc.id, "why")
    assert (engine.kb.get(doc.id).status, engine.kb.queue_length()) == ("held", 0)
    with pytest.raises(ValueError, match="is not queued: it cannot be held"):
        engine.kb.mark_held(doc.id, "again")
    assert engine.kb.requeue_held(doc.id) is True
    assert engine.kb.get(doc.id).status == "queued" and engine.kb.get(doc.id).reason is None
    assert [d.id for d in engine.kb.queued(10)] == [doc.id]
    assert engine.kb.requeue_held(doc.id) is False


def test_a_builder_that_cannot_run_golden_queries_holds_feeds_unchecked(engine: Engine,
                                                                        tmp_path: Path) -> None:
    engine.close()
    bare = Engine(Settings(data_dir=tmp_path / "data", starter_knowledge="none"))
    try:
        (doc,) = submit_feeds(bare.kb, [SPOON])
        assert bare.drain().held == 1
        reason = bare.kb.get(doc.id).reason
        assert "golden queries are in force (color, uses) but this builder cannot run them" \
            in reason
        assert bare.store.get_nodes(["spoon"]) == {}
    finally:
        bare.close()
    again = open_engine(Settings(data_dir=tmp_path / "data", starter_knowledge="none"))
    try:
        again.guard.holds.approve(doc.id, user="admin")
        again.drain()
        assert again.kb.get(doc.id).status == "applied"
    finally:
        again.close()


def fine_feed(i: int) -> dict:
    return {"source": f"lab{i}", "nodes": [{"handle": "cup"}, {"handle": f"part{i}"}],
            "edges": [{"src": "cup", "type": "HasPart", "dst": f"part{i}"}]}


def test_a_batch_runs_the_golden_queries_once_and_holds_only_the_feed_that_breaks(
        engine: Engine) -> None:
    engine.guard.checked = 0
    submit_feeds(engine.kb, [fine_feed(i) for i in range(3)])
    assert engine.drain().applied == 3
    assert engine.guard.checked == 4  # 2 golden queries, before and after the 3 feeds
    docs = submit_feeds(engine.kb, [fine_feed(3), REPAINT, fine_feed(4), SPOON])
    report = engine.drain()
    assert (report.applied, report.held) == (3, 1)
    statuses = [engine.kb.get(d.id).status for d in docs]
    assert statuses == ["applied", "held", "applied", "applied"]
    orders = [engine.kb.get(d.id).applied_order for d in docs if d.id != docs[1].id]
    assert orders == sorted(orders)  # in submission order
    assert engine.store.get_nodes(["knife"]) == {}
    live = graph_signature(engine.store)
    engine.rebuild()
    assert graph_signature(engine.store) == live


def test_a_run_counts_every_held_feed_and_records_the_feeds_after_each(engine: Engine) -> None:
    """Two feeds of one batch held, each followed by a fine one: the report counts both held
    feeds, and each feed after a held one is recorded with its own ops (once)."""
    red = {"source": "painter2", "nodes": [{"handle": "mug", "props": {"color": "red"}}]}
    docs = submit_feeds(engine.kb, [REPAINT, fine_feed(5), red, fine_feed(6)])
    report = engine.drain()
    assert (report.applied, report.held, report.rejected) == (2, 2, 0)
    assert [engine.kb.get(d.id).status for d in docs] == ["held", "applied", "held", "applied"]
    assert (report.nodes, report.edges) == (2, 2)  # part5 and part6, each with its HasPart
    for d in (docs[1], docs[3]):
        kinds = sorted(op.kind for _, _, ops in engine.kb.ops(d.id) for op in ops)
        assert kinds == ["+e", "+n", "~n"], kinds  # cup gains a source; a part; its edge
    assert engine.store.get_nodes(["mug"])["mug"].props["color"] == "white"


def test_a_rejected_feed_in_a_guarded_batch_changes_nothing(engine: Engine) -> None:
    dangling = {"source": "x", "nodes": [{"handle": "cup"}],
                "edges": [{"src": "cup", "type": "NoSuchType", "dst": "cup"}]}
    ids = [engine.kb.submit("feed", fine_feed(7), source="lab7").id,
           engine.kb.submit("feed", dangling, source="x").id,
           engine.kb.submit("feed", fine_feed(8), source="lab8").id]
    report = engine.drain()
    assert (report.applied, report.rejected, report.held) == (2, 1, 0)
    assert [engine.kb.get(i).status for i in ids] == ["applied", "rejected", "applied"]
    live = graph_signature(engine.store)
    engine.rebuild()
    assert graph_signature(engine.store) == live


def random_feeds(seed: int, n: int = 24) -> list[dict]:
    """Feeds over a small pool: some add a CanUse from 'human' (breaking 'uses' equals)."""
    rng = random.Random(seed)
    pool = ["cup", "mug", "bowl", "pan", "knife", "human"]
    out = []
    for i in range(n):
        a, b = rng.sample(pool, 2)
        kind = rng.choice(["HasPart", "SimilarTo", "CanUse"])
        nodes = [{"handle": a}, {"handle": b}]
        if rng.random() < 0.3:
            nodes[0]["props"] = {"color": rng.choice(["white", "red"])}
        out.append({"source": f"s{i % 4}", "nodes": nodes,
                    "edges": [{"src": a, "type": kind, "dst": b}]})
    return out


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_batched_checks_hold_the_same_feeds_as_one_by_one(tmp_path: Path, seed: int) -> None:
    results = []
    for batch in (64, 1):
        eng = open_engine(Settings(data_dir=tmp_path / f"b{batch}", starter_knowledge="none",
                                   builder_batch=batch))
        try:
            submit_feeds(eng.kb, [SEED])
            eng.drain()
            mark(eng, "uses", USES, {"equals": ["cup", "mug"]}, params={"h": "human"})
            mark(eng, "color", COLOR, {"contains": "white"})
            docs = submit_feeds(eng.kb, random_feeds(seed))
            eng.drain()
            statuses = [eng.kb.get(d.id).status for d in docs]
            live = graph_signature(eng.store)
            eng.rebuild()
            assert graph_signature(eng.store) == live
            results.append((statuses, [(n["handle"], n["props"], n["sources"])
                                       for n in live[0]], [e["sources"] for e in live[1]]))
        finally:
            eng.close()
    assert "held" in results[0][0] and "applied" in results[0][0]
    assert results[0] == results[1]


def test_a_cut_golden_answer_fails_and_a_feed_that_cuts_it_is_held(tmp_path: Path) -> None:
    eng = open_engine(Settings(data_dir=tmp_path / "data", starter_knowledge="none",
                               rql_default_limit=2))
    try:
        submit_feeds(eng.kb, [SEED])
        eng.drain()
        mark(eng, "uses", USES, {"at_least": 2}, params={"h": "human"})
        (doc,) = submit_feeds(eng.kb, [SPOON])  # a third value: the answer is cut at 2
        eng.drain()
        assert eng.kb.get(doc.id).status == "held"
        assert "golden 'uses' broke: the answer was cut (" in eng.kb.get(doc.id).reason
    finally:
        eng.close()


def test_marking_refuses_a_cut_or_slow_golden_query(engine: Engine, tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    import api.golden as api_golden
    from api.definitions import DefinitionLibrary
    from api.golden import GoldenInputError, prepare_golden

    hub = {"source": "hub", "nodes": [{"handle": "hub"}] + [{"handle": f"s{i}"}
                                                           for i in range(1001)],
           "edges": [{"src": "hub", "type": "HasPart", "dst": f"s{i}"} for i in range(1001)]}
    submit_feeds(engine.kb, [hub])
    engine.drain()
    lib = DefinitionLibrary(engine.kb.path)
    lib.save("parts", "parts n := fetch ({handle: n}) -['HasPart']-> (v)", user="t")
    try:
        with pytest.raises(GoldenInputError, match="the answer is cut"):
            prepare_golden(engine.store, lib, "p", definition="parts", args=["hub"],
                           expect=None, user="t")
        monkeypatch.setattr(api_golden, "MAX_RUN_MS", 0)
        with pytest.raises(GoldenInputError, match="may take at most 0 ms"):
            prepare_golden(engine.store, lib, "p", definition="parts", args=["mug"],
                           expect=None, user="t")
    finally:
        lib.close()


def test_a_reload_forgets_the_guards_cached_answers(engine: Engine) -> None:
    submit_feeds(engine.kb, [fine_feed(1)])
    engine.drain()
    engine.guard.checked = 0
    engine.reload()
    submit_feeds(engine.kb, [fine_feed(2)])
    engine.drain()
    assert engine.guard.checked == 4  # before and after again: nothing cached past a reload


def test_a_snapshot_never_holds_feeds_the_kb_has_not_recorded(tmp_path: Path) -> None:
    """A batch checked as one is applied before its feeds are recorded: a snapshot written
    in between (snapshot_every_ops) must wait, or it would claim less than it holds."""
    data = tmp_path / "data"
    eng = open_engine(Settings(data_dir=data, starter_knowledge="none", snapshot_every_ops=1))
    try:
        submit_feeds(eng.kb, [SEED])
        eng.drain()
        mark(eng, "uses", USES, {"contains": "cup"}, params={"h": "human"})
        late: list[str] = []

        def check_snapshot(doc: object, n_ops: int) -> None:  # after each recorded feed
            probe = MemoryStore()
            order = int(probe.load_snapshot(data / "graph.snapshot")["applied_order"])
            sources = {s for n in probe.iter_nodes() for s in n.sources}
            sources |= {s for e in probe.iter_edges() for s in e.sources}
            late.extend(s for s in sources if (eng.kb.get(s).applied_order or 0) > order
                        or eng.kb.get(s).applied_order is None)

        submit_feeds(eng.kb, [fine_feed(i) for i in range(4)])
        assert eng.drain(progress=check_snapshot, snapshot_when_idle=False).applied == 4
        assert late == []
    finally:
        eng.close()


def test_on_the_bolt_store_a_held_feed_leaves_no_trace_and_approval_applies_it(
        bolt_server, tmp_path: Path) -> None:
    """The same guard on a real Bolt server (ArcadeDB): golden programs compiled to Cypher,
    the journal's undo through the protocol; the graph equals the memory store's."""
    graphs = []
    for name, graph in (("memory", "memory"), ("bolt", bolt_server.fresh_database("golden"))):
        eng = open_engine(Settings(data_dir=tmp_path / name, starter_knowledge="none",
                                   graph=graph))
        try:
            submit_feeds(eng.kb, [SEED])
            eng.drain()
            mark(eng, "color", COLOR, {"equals": ["white"]})
            before = graph_signature(eng.store)
            bad, ok = submit_feeds(eng.kb, [REPAINT, SPOON])
            assert eng.drain(max_docs=1).held == 1
            assert graph_signature(eng.store) == before
            eng.drain()
            eng.guard.holds.approve(bad.id, user="admin")
            eng.drain()
            assert [eng.kb.get(d.id).status for d in (bad, ok)] == ["applied", "applied"]
            assert rql.execute(eng.store, COLOR)["result"] == ["black"]
            nodes, edges = graph_signature(eng.store)
            graphs.append(([{k: v for k, v in n.items() if k not in ("created_at", "updated_at")}
                            for n in nodes],
                           [{k: v for k, v in e.items() if k not in ("created_at", "updated_at")}
                            for e in edges]))
        finally:
            eng.close()
    assert graphs[0][0] and graphs[0] == graphs[1]
