"""The ops log's typed records (engine/oplog.py): every kind round-trips through the stored
JSON form, rows of the positional format written before it are still read (explain and undo
work on them), and an entry that matches no kind is an error that names it."""

from __future__ import annotations

import sqlite3

import orjson
import pytest

from engine.inference.explain import explain
from engine.oplog import (
    EdgeOp,
    FeedbackOp,
    InferenceOp,
    NodeOp,
    OpFormatError,
    ResolveOp,
    TrustOp,
    TypeOp,
    parse_op,
    touches,
)

RECORDS = [
    NodeOp("+n", "cup"), NodeOp("~n", "cup"), NodeOp("-n", "cup"),
    EdgeOp("+e", "cup", "HasPart", "handle"), EdgeOp("-e", "cup", "HasPart", "handle"),
    FeedbackOp("approve", handle="cup"), FeedbackOp("failure", edge=("egg", "HasTrajectory", "t")),
    ResolveOp("cup", "cups", "context", 0.75, [["cup", 0.75]]),
    InferenceOp("merge", {"id": "m1", "src": "cup.concept", "into": "cup",
                          "before": {"nodes": [["cup", None]], "edges": []}, "after": "x"}),
    InferenceOp("undo", {"op": "m1", "kind": "merge", "src": "cup.concept", "into": "cup"}),
    TrustOp("wordnet", 0.9, 10, 20), TypeOp("HasWeights"),
]
POSITIONAL = [
    (["+n", "cup"], NodeOp("+n", "cup")),
    (["~e", "cup", "HasPart", "handle"], EdgeOp("~e", "cup", "HasPart", "handle")),
    (["fb", "approve", "cup"], FeedbackOp("approve", handle="cup")),
    (["fb", "failure", "egg", "HasTrajectory", "t"],
     FeedbackOp("failure", edge=("egg", "HasTrajectory", "t"))),
    (["=n", "cup", "cups", {"reason": "context", "score": 0.75, "candidates": []}],
     ResolveOp("cup", "cups", "context", 0.75, [])),
    (["split", {"id": "s1", "node": "cup", "part": "cup.concept"}],
     InferenceOp("split", {"id": "s1", "node": "cup", "part": "cup.concept"})),
    (["trust", "wordnet", 0.9, {"nodes": 1, "edges": 2}], TrustOp("wordnet", 0.9, 1, 2)),
    (["type", "HasWeights"], TypeOp("HasWeights")),
]


@pytest.mark.parametrize("op", RECORDS, ids=lambda op: op.kind)
def test_every_kind_round_trips(op):
    stored = orjson.loads(orjson.dumps(op.to_json()))
    assert stored["op"] == op.kind and parse_op(stored) == op


@pytest.mark.parametrize("row, op", POSITIONAL, ids=lambda x: str(x)[:12])
def test_positional_rows_of_old_data_dirs_are_read(row, op):
    assert parse_op(row) == op


@pytest.mark.parametrize("raw, message", [
    ({"op": "+e", "src": "a"}, "lacks 'type'"),
    ({"op": "zz"}, "unknown ops-log kind 'zz'"),
    ({"handle": "a"}, "must be an object with 'op'"),
    (["+e", "a"], "unknown ops-log entry"),
])
def test_bad_entries_name_the_problem(raw, message):
    with pytest.raises(OpFormatError, match=message):
        parse_op(raw)


def test_touches_names_the_nodes_an_op_is_about():
    assert touches(EdgeOp("+e", "cup", "HasPart", "handle"), "handle")
    assert touches(RECORDS[8], "cup.concept") and touches(RECORDS[8], "cup")
    assert not touches(TrustOp("wordnet", 0.9), "cup")


def test_old_positional_rows_in_a_kb_still_explain_and_undo(engine):
    """A data dir written before the schema: its rows are positional lists. explain reads
    them; an undo finds an old merge by id (and is refused on the merits, not on format)."""
    doc = engine.kb.submit("feed", {"source": "old", "nodes": [{"handle": "cup"}]},
                           source="old").id
    engine.drain()
    old = [["+n", "cup"], ["merge", {"id": "old1", "src": "cup.x", "into": "cup",
                                     "before": {"nodes": [], "edges": []}, "after": "0"}]]
    engine.kb.rewrite_ops(iter([]))  # replace the log with the old format's row
    with sqlite3.connect(engine.kb.path) as db:  # written as an old version wrote it
        db.execute("INSERT INTO ops (doc_id, at, ops) VALUES (?, 0, ?)",
                   (doc, orjson.dumps(old).decode()))
    [(_, _, ops)] = list(engine.kb.ops())
    assert ops == [NodeOp("+n", "cup"), InferenceOp("merge", old[1][1])]
    got = explain(engine.builder, "cup")
    assert [h["op"] for h in got["history"]] == ["+n", "merge"]
    undo = engine.kb.submit("undo", {"op": "old1", "user": "t", "nonce": "1", "force": True},
                            source="admin").id
    engine.drain()
    assert engine.kb.get(undo).status == "applied", engine.kb.get(undo).reason
