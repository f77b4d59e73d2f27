"""The KB's own contract, in process and fast (the mutation run of engine/kb.py uses it):
content addresses, idempotent and atomic submission, the queue's order, applied order and
replay, listing and counts, provenance lookups past one SQL chunk, trust, meta, the
operations log and its rewrite, and persistence across a reopen."""

from __future__ import annotations

import gc
import os
import socket
import sqlite3
import threading
import time
from collections.abc import Iterator
from contextlib import closing
from datetime import date
from pathlib import Path
from typing import Any

import pytest

from engine.builder import GraphBuilder
from engine.input_policy import InputRejected
from engine.kb import KB, Document, canonical_json, document_id
from engine.lease import BuilderBusy, Lease, LeaseLost, is_free
from engine.memory import MemoryStore


def feed(i: int, source: str = "s") -> dict[str, Any]:
    return {"source": source, "nodes": [{"handle": f"n{i}"}]}


@pytest.fixture
def kb(tmp_path: Path) -> Iterator[KB]:
    k = KB(tmp_path / "kb.sqlite")
    yield k
    k.close()


def apply(kb: KB, doc: Document) -> int:
    """Apply one queued document for real and record it; returns its op count."""
    ops = GraphBuilder(kb, MemoryStore()).apply(doc)
    kb.mark_applied(doc.id, ops)
    return len(ops)


# -- content addresses ---------------------------------------------------------------------
def test_canonical_json_is_sorted_and_compact():
    assert canonical_json({"b": 1, "a": [1, {"d": 2, "c": None}]}) == \
        '{"a":[1,{"c":null,"d":2}],"b":1}'
    assert canonical_json({"é": "ü"}) == '{"é":"ü"}'  # UTF-8, not escaped


def test_document_id_depends_on_kind_and_content_only():
    a = document_id("feed", {"x": 1, "y": 2})
    assert a == document_id("feed", {"y": 2, "x": 1}) and len(a) == 32
    assert a != document_id("edit", {"x": 1, "y": 2})
    assert a != document_id("feed", {"x": 1, "y": 3})
    int(a, 16)  # hex


# -- submitting ----------------------------------------------------------------------------
def test_submit_is_idempotent_and_queues_once(kb):
    first = kb.submit("feed", feed(1), source="s", meta={"via": "a"})
    again = kb.submit("feed", feed(1), source="other", meta={"via": "b"})
    assert first.created and not again.created and first.id == again.id
    assert first.id == document_id("feed", feed(1))
    assert kb.queue_length() == 1 and kb.counts() == {"queued": 1}
    doc = kb.get(first.id)
    assert (doc.kind, doc.source, doc.meta, doc.body) == ("feed", "s", {"via": "a"}, feed(1))
    assert (doc.status, doc.reason, doc.applied_order) == ("queued", None, None)
    assert kb.get("0" * 32) is None


def test_submit_keeps_the_time_and_the_original(kb):
    sub = kb.submit("feed", feed(1), source="s", original="<legacy text>", received_at=123.5)
    doc = kb.get(sub.id)
    assert doc.received_at == 123.5 and doc.meta == {}


def test_submit_many_is_one_transaction(kb):
    kb.submit("feed", feed(0), source="s")
    with pytest.raises((TypeError, ValueError)):
        kb.submit_many([("feed", feed(1), "s", None, None),
                        ("feed", {"bad": {1, 2}}, "s", None, None)])  # a set: not JSON
    assert [d.body for d in kb.list_documents()] == [feed(0)]  # nothing of the batch stayed
    assert kb.queue_length() == 1
    subs = kb.submit_many([("feed", feed(1), "s", None, None),
                           ("feed", feed(0), "s", None, None),
                           ("feed", feed(2), "t", {"m": 1}, None)])
    assert [s.created for s in subs] == [True, False, True]
    assert kb.queue_length() == 3


# -- the queue and the applied order -------------------------------------------------------
def test_queue_is_first_in_first_out_and_limited(kb):
    ids = [kb.submit("feed", feed(i), source="s").id for i in range(5)]
    assert [d.id for d in kb.queued(3)] == ids[:3]
    assert [d.id for d in kb.queued(10)] == ids


def test_applied_documents_get_consecutive_orders_and_leave_the_queue(kb):
    ids = [kb.submit("feed", feed(i), source="s").id for i in range(3)]
    assert kb.last_applied_order() == 0
    for doc in kb.queued(10):
        assert apply(kb, doc) == 1  # one new node each
    assert [kb.get(i).applied_order for i in ids] == [1, 2, 3]
    assert kb.last_applied_order() == 3 and kb.queue_length() == 0
    assert kb.counts() == {"applied": 3}
    with pytest.raises(ValueError, match=f"document {ids[0]} is not queued: it cannot be "
                                         "applied again"):
        kb.mark_applied(ids[0], [])
    assert kb.get(ids[0]).applied_order == 1
    assert [len(ops) for _, _, ops in kb.ops()] == [1, 1, 1]


def test_rejected_documents_keep_their_reason_and_are_never_replayed(kb):
    bad, good = (kb.submit("feed", feed(i), source="s").id for i in range(2))
    kb.mark_rejected(bad, "no such thing")
    [doc] = kb.queued(10)
    apply(kb, doc)
    got = kb.get(bad)
    assert (got.status, got.reason, got.applied_order) == ("rejected", "no such thing", None)
    assert [d.id for d in kb.applied()] == [good]
    assert kb.counts() == {"applied": 1, "rejected": 1}
    assert list(kb.ops(doc_id=bad)) == []


def test_applied_replays_in_order_across_batches_and_after_a_position(kb):
    ids = [kb.submit("feed", feed(i), source="s").id for i in range(5)]
    for doc in reversed(kb.queued(10)):  # applied in another order than submitted
        apply(kb, doc)
    order = list(reversed(ids))
    assert [d.id for d in kb.applied(batch=2)] == order
    assert [d.id for d in kb.applied(after_order=3, batch=1)] == order[3:]
    assert [d.applied_order for d in kb.applied()] == [1, 2, 3, 4, 5]
    assert list(kb.applied(after_order=5)) == []


# -- reading -------------------------------------------------------------------------------
def test_list_documents_filters_and_pages(kb):
    ids = [kb.submit("feed", feed(i), source="s").id for i in range(4)]
    fb = kb.submit("feedback", {"target": {"handle": "n0"}, "verdict": "approve"},
                   source="u").id
    kb.mark_rejected(ids[1], "x")
    assert [d.id for d in kb.list_documents()] == [*ids, fb]
    assert [d.id for d in kb.list_documents(kind="feedback")] == [fb]
    assert [d.id for d in kb.list_documents(status="rejected")] == [ids[1]]
    assert [d.id for d in kb.list_documents(status="queued", kind="feed")] == [ids[0], *ids[2:]]
    assert [d.id for d in kb.list_documents(limit=2, offset=1)] == ids[1:3]
    assert kb.list_documents(offset=5) == []


def test_sources_of_many_documents_past_one_sql_chunk(kb):
    subs = kb.submit_many([("feed", feed(i, source=f"src{i % 7}"), f"src{i % 7}", None, None)
                           for i in range(1203)])
    ids = [s.id for s in subs]
    got = kb.sources_of(ids + ["f" * 32])
    assert len(got) == 1203 and "f" * 32 not in got
    assert all(got[d] == f"src{i % 7}" for i, d in enumerate(ids))
    assert kb.sources_of([]) == {}


# -- trust and meta ------------------------------------------------------------------------
def test_trust_table_upserts_and_refuses_out_of_range(kb):
    assert kb.trust() == {}
    kb.set_trust("wordnet", 0.9)
    kb.set_trust("wordnet", 0.8)
    kb.set_trust("crawler", 0.0)
    kb.set_trust("lab", 1.0)
    for bad in (-0.01, 1.01):
        with pytest.raises(ValueError, match=r"must be in \[0, 1\]"):
            kb.set_trust("wordnet", bad)
    assert kb.trust() == {"wordnet": 0.8, "crawler": 0.0, "lab": 1.0}


def test_meta_upserts(kb):
    assert kb.get_meta("starter") is None
    kb.set_meta("starter", "wordnet")
    kb.set_meta("starter", "none")
    kb.set_meta("other", "x")
    assert (kb.get_meta("starter"), kb.get_meta("other")) == ("none", "x")


# -- the operations log --------------------------------------------------------------------
def test_ops_by_document_and_after_a_sequence_number(kb):
    ids = [kb.submit("feed", feed(i), source="s").id for i in range(3)]
    for doc in kb.queued(10):
        apply(kb, doc)
    rows = list(kb.ops())
    assert [did for _, did, _ in rows] == ids
    seqs = [seq for seq, _, _ in rows]
    assert seqs == sorted(seqs) and len(set(seqs)) == 3
    assert [did for _, did, _ in kb.ops(after_seq=seqs[0])] == ids[1:]
    assert [did for _, did, _ in kb.ops(doc_id=ids[2])] == [ids[2]]
    assert list(kb.ops(doc_id=ids[0], after_seq=seqs[0])) == []


def test_rewrite_ops_replaces_the_whole_log(kb):
    ids = [kb.submit("feed", feed(i), source="s").id for i in range(3)]
    logged = {}
    for doc in kb.queued(10):
        apply(kb, doc)
        logged[doc.id] = next(ops for _, did, ops in kb.ops(doc_id=doc.id))
    n = kb.rewrite_ops(iter([(ids[2], logged[ids[2]]), (ids[0], []), (ids[1], logged[ids[1]])]))
    assert n == 2
    assert [did for _, did, _ in kb.ops()] == [ids[2], ids[1]]  # empty op lists leave no row


# -- durability ----------------------------------------------------------------------------
def test_everything_survives_a_reopen(tmp_path):
    path = tmp_path / "kb.sqlite"
    kb = KB(path)
    a, b = (kb.submit("feed", feed(i), source="s").id for i in range(2))
    apply(kb, kb.queued(1)[0])
    kb.set_trust("s", 0.3)
    kb.set_meta("k", "v")
    kb.close()
    again = KB(path)
    try:
        assert again.get(a).status == "applied" and again.get(b).status == "queued"
        assert [d.id for d in again.queued(10)] == [b]
        assert again.trust() == {"s": 0.3} and again.get_meta("k") == "v"
        assert len(list(again.ops(doc_id=a))) == 1
    finally:
        again.close()


def test_a_kb_in_a_new_folder_shared_between_threads(tmp_path):
    kb = KB(tmp_path / "a" / "b" / "kb.sqlite")  # the folders are created
    try:
        got: list[Any] = []
        worker = threading.Thread(target=lambda: got.append(
            kb.submit("feed", feed(1), source="s").id))
        worker.start()
        worker.join()
        assert kb.get(got[0]).status == "queued"  # written in one thread, read in another
    finally:
        kb.close()


def test_documents_are_numbered_and_listed_a_page_at_a_time(kb):
    subs = kb.submit_many([("feed", feed(i), "s", None, None) for i in range(101)])
    listed = kb.list_documents()
    assert len(listed) == 100  # the default page
    assert [d.seq for d in listed] == sorted(d.seq for d in listed)
    assert len({d.seq for d in listed}) == 100
    assert kb.get(subs[-1].id).seq > listed[-1].seq


# -- the builder lease, in process: two KB objects on one file are two holders -------------
def lease_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name == "robobrain-lease" and t.is_alive()]


def lease_row(path: Path) -> tuple | None:
    """The lease row as another connection sees it (holder, acquired_at, expires_at)."""
    with closing(sqlite3.connect(path)) as db:
        return db.execute("SELECT holder, acquired_at, expires_at FROM builder_lease").fetchone()


@pytest.fixture
def pair(tmp_path: Path) -> Iterator[tuple[KB, KB]]:
    a, b = KB(tmp_path / "kb.sqlite"), KB(tmp_path / "kb.sqlite")
    yield a, b
    b.close()
    a.close()


def test_one_of_two_kb_objects_holds_the_builder_lease(pair):
    a, b = pair
    threads = len(lease_threads())
    assert a.builder_lease() is None and b.builder_lease() is None
    assert a.holds_builder is False and b.holds_builder is False
    got = a.acquire_builder()
    assert got.mine and got.holder == a.holder != b.holder and a.holds_builder is True
    assert (got.host, got.pid) == (socket.gethostname(), os.getpid())
    assert got.expires_at - got.heartbeat_at == pytest.approx(a.lease_s)
    assert len(lease_threads()) == threads + 1  # the holder's heartbeat
    other = b.acquire_builder()
    assert not other.mine and other.holder == a.holder and b.holds_builder is False
    seen = b.builder_lease()
    assert seen is not None and seen.holder == a.holder and not seen.mine
    mine = a.builder_lease()
    assert mine is not None and mine.mine
    assert len(lease_threads()) == threads + 1  # the follower runs none
    renewed = a.acquire_builder()
    assert renewed.acquired_at == got.acquired_at and renewed.expires_at >= got.expires_at


def test_a_follower_cannot_mark_documents(pair):
    a, b = pair
    doc_id = a.submit("feed", feed(1), source="s").id
    a.acquire_builder()
    for write in (lambda: b.mark_applied(doc_id, []), lambda: b.mark_rejected(doc_id, "x"),
                  lambda: b.rewrite_ops(iter([]))):
        with pytest.raises(BuilderBusy, match="another process is the builder"):
            write()
    assert b.holds_builder is False
    assert a.get(doc_id).status == "queued" and a.queue_length() == 1
    a.mark_applied(doc_id, [])
    assert b.get(doc_id).status == "applied"


def test_the_first_write_takes_a_free_lease(tmp_path, kb):
    threads = len(lease_threads())
    doc_id = kb.submit("feed", feed(1), source="s").id
    assert kb.holds_builder is False and lease_row(tmp_path / "kb.sqlite") is None
    kb.mark_rejected(doc_id, "x")
    assert kb.holds_builder is True and lease_row(tmp_path / "kb.sqlite")[0] == kb.holder
    assert len(lease_threads()) == threads + 1


def test_release_hands_the_lease_over(tmp_path, pair):
    a, b = pair
    threads = len(lease_threads())
    doc_id = a.submit("feed", feed(1), source="s").id
    a.acquire_builder()
    a.release_builder()
    assert a.holds_builder is False and a.builder_lease() is None
    assert lease_row(tmp_path / "kb.sqlite") is None
    assert len(lease_threads()) == threads  # the heartbeat stopped
    a.acquire_builder()  # taken again: a new heartbeat
    assert len(lease_threads()) == threads + 1
    a.release_builder()
    assert b.acquire_builder().mine
    with pytest.raises(BuilderBusy):
        a.mark_applied(doc_id, [])
    assert a.get(doc_id).status == "queued"


def test_a_lost_lease_is_seen_by_the_fence(tmp_path, pair):
    a, b = pair
    doc_id = a.submit("feed", feed(1), source="s").id
    a.acquire_builder()
    with closing(sqlite3.connect(tmp_path / "kb.sqlite", isolation_level=None)) as db:
        db.execute("UPDATE builder_lease SET expires_at = 0")  # a froze past its lease
    assert b.acquire_builder().mine
    with pytest.raises(LeaseLost, match="lost the builder lease") as err:
        a.mark_applied(doc_id, [])
    assert err.value.now_held_by is not None and err.value.now_held_by.holder == b.holder
    assert a.holds_builder is False and a.get(doc_id).status == "queued"
    assert lease_row(tmp_path / "kb.sqlite")[0] == b.holder


def test_the_heartbeat_renews_and_notices_a_lost_lease(tmp_path):
    a = KB(tmp_path / "kb.sqlite", lease_s=0.3)  # renewed every 0.1 s
    try:
        first = a.acquire_builder().expires_at
        time.sleep(0.5)
        assert a.holds_builder is True and lease_row(tmp_path / "kb.sqlite")[2] > first
        with closing(sqlite3.connect(tmp_path / "kb.sqlite", isolation_level=None)) as db:
            db.execute("UPDATE builder_lease SET holder = 'someone else'")
        deadline = time.monotonic() + 5
        while a.holds_builder and time.monotonic() < deadline:
            time.sleep(0.05)
        assert a.holds_builder is False
    finally:
        a.close()


def test_close_gives_the_lease_back(tmp_path):
    a, b = KB(tmp_path / "kb.sqlite"), KB(tmp_path / "kb.sqlite")
    try:
        threads = len(lease_threads())
        a.acquire_builder()
        held_by_a = Lease(a.holder, socket.gethostname(), os.getpid(), 0.0, 0.0, time.time() + 60)
        assert not is_free(held_by_a, time.time())  # a live holder of this process
        a.close()
        assert is_free(held_by_a, time.time())  # closed: gone from this process's holders
        assert lease_row(tmp_path / "kb.sqlite") is None
        assert len(lease_threads()) == threads
        assert b.builder_lease() is None and b.acquire_builder().mine
    finally:
        b.close()


def test_a_kb_object_never_closed_frees_the_lease_when_collected(tmp_path):
    b = KB(tmp_path / "kb.sqlite")
    try:
        before = set(lease_threads())
        a = KB(tmp_path / "kb.sqlite")
        holder = a.acquire_builder().holder
        [beat] = set(lease_threads()) - before
        del a
        gc.collect()
        beat.join(timeout=5)
        assert not beat.is_alive()  # its heartbeat stopped with it
        assert lease_row(tmp_path / "kb.sqlite")[0] == holder  # the row is still there ...
        assert b.builder_lease() is None  # ... but free: its holder is gone from this process
        assert b.acquire_builder().mine
    finally:
        b.close()


# -- what canonical_json refuses -----------------------------------------------------------
def test_canonical_json_names_the_field_it_cannot_write(kb):
    with pytest.raises(InputRejected) as err:
        canonical_json({"nodes": [{"handle": "ok"}, {"handle": "\ud800"}]})
    assert [i.path for i in err.value.issues] == ["nodes.1.handle"]
    with pytest.raises(InputRejected, match="props.n: integer out of range"):
        canonical_json({"props": {"n": 2**64}})
    with pytest.raises(InputRejected, match="not JSON serializable: Day") as err:
        canonical_json({"at": Day(2026, 1, 1)})  # orjson refuses what the policy lets by
    assert [i.path for i in err.value.issues] == [""]  # the whole body: no field to name
    with pytest.raises(InputRejected, match="props.n"):
        kb.submit("feed", {"source": "s", "props": {"n": -(2**63) - 1}}, source="s")
    assert kb.list_documents() == [] and kb.queue_length() == 0


class Day(date):
    """A date subclass: the policy passes dates, orjson writes only the base class."""


# -- the seal: "validated at submission", unforgeable without the KB's secret ---------------
def test_a_seal_verifies_only_its_own_kind_body_and_kb(tmp_path, kb):
    sealed = kb.get(kb.submit("feed", feed(1), source="s", meta={"via": "p"}, seal=True).id)
    plain = kb.get(kb.submit("feed", feed(2), source="s").id)
    [many] = kb.submit_many([("feed", feed(4), "s", None, None)])
    assert not kb.sealed(kb.get(many.id))  # unsealed unless asked
    assert kb.sealed(sealed) and not kb.sealed(plain)
    assert sealed.meta["via"] == "p" and len(sealed.meta["seal"]) == 64
    copied = kb.get(kb.submit("feed", feed(3), source="s", meta=sealed.meta).id)
    assert not kb.sealed(copied)  # the seal of another body
    other_kind = kb.get(kb.submit("edit", feed(1), source="s", meta=sealed.meta).id)
    assert not kb.sealed(other_kind)  # same body, another kind
    with closing(sqlite3.connect(tmp_path / "kb.sqlite", isolation_level=None)) as db:
        db.execute("UPDATE documents SET body = ? WHERE id = ?",
                   (canonical_json(feed(9)), sealed.id))
    assert not kb.sealed(kb.get(sealed.id))  # a body changed in place
    assert not kb.sealed(Document(**{**{f: getattr(plain, f) for f in Document.__slots__},
                                     "meta": {"seal": 7}}))
    other = KB(tmp_path / "other.sqlite")
    try:
        genuine = kb.get(kb.submit("feed", feed(5), source="t", seal=True).id)
        assert kb.sealed(genuine)
        moved = other.get(other.submit("feed", feed(5), source="t", meta=genuine.meta).id)
        assert not other.sealed(moved)  # another KB's secret
    finally:
        other.close()


def test_the_seal_key_is_made_once_and_kept(tmp_path):
    a = KB(tmp_path / "kb.sqlite")
    with closing(sqlite3.connect(tmp_path / "kb.sqlite")) as db:
        assert db.execute("SELECT length(key) FROM seal_key").fetchall() == [(32,)]  # 256 bits
    doc_id = a.submit_many([("feed", feed(1), "s", None, None)], seal=True)[0].id
    b = KB(tmp_path / "kb.sqlite")  # a second opener shares the first one's secret
    try:
        assert b.sealed(b.get(doc_id))
    finally:
        b.close()
        a.close()
    again = KB(tmp_path / "kb.sqlite")
    try:
        assert again.sealed(again.get(doc_id))
    finally:
        again.close()


# -- held documents (the golden guard) and positions in time (as-of) -------------------------
def test_a_held_document_leaves_the_queue_and_comes_back_at_its_end(kb):
    a, b = (kb.submit("feed", feed(i), source="s").id for i in range(2))
    kb.mark_held(a, "breaks golden 'eggs'")
    got = kb.get(a)
    assert (got.status, got.reason, got.applied_order) == ("held", "breaks golden 'eggs'", None)
    assert [d.id for d in kb.queued(10)] == [b] and kb.counts() == {"held": 1, "queued": 1}
    with pytest.raises(ValueError, match="is not queued: it cannot be held"):
        kb.mark_held(a, "again")
    assert kb.requeue_held(a) is True
    assert (kb.get(a).status, kb.get(a).reason) == ("queued", None)
    assert [d.id for d in kb.queued(10)] == [b, a]  # behind what was queued meanwhile
    assert kb.requeue_held(a) is False and kb.requeue_held("0" * 32) is False
    assert kb.queue_length() == 2


def test_positions_by_time(kb):
    assert kb.position_at(1e12) == 0 and kb.applied_at(1) is None
    ids = [kb.submit("feed", feed(i), source="s").id for i in range(3)]
    times = []
    for doc in kb.queued(10):
        apply(kb, doc)
        times.append(kb.applied_at(kb.get(doc.id).applied_order))
        time.sleep(0.002)
    assert [kb.applied_at(i) for i in (1, 2, 3)] == times and times == sorted(times)
    kb.mark_held(kb.submit("feed", feed(9), source="s").id, "x")  # not applied: no position
    assert kb.position_at(times[0] - 1) == 0
    assert [kb.position_at(t) for t in times] == [1, 2, 3]
    assert kb.position_at((times[1] + times[2]) / 2) == 2
    assert kb.applied_at(4) is None and len(ids) == 3


def test_opening_a_kb_does_not_wait_for_a_writer(tmp_path):
    """The seal key of an existing KB is only read: a query process opens the KB while a
    worker holds a long write transaction."""
    KB(tmp_path / "kb.sqlite").close()
    with closing(sqlite3.connect(tmp_path / "kb.sqlite", isolation_level=None)) as writer:
        writer.execute("BEGIN IMMEDIATE")
        writer.execute("INSERT INTO meta (key, value) VALUES ('busy', 'yes')")
        t0 = time.monotonic()
        reader = KB(tmp_path / "kb.sqlite")
        try:
            assert time.monotonic() - t0 < 5 and reader.get_meta("busy") is None
        finally:
            reader.close()
            writer.execute("ROLLBACK")


def test_review_books_open_in_the_kb_file_or_a_named_file_beside_it(kb: KB, tmp_path: Path
                                                                    ) -> None:
    """The definitions library and the hold book live in the KB's own file; the gap book
    keeps the ``gaps.sqlite`` it always had, beside it."""
    own, gaps = kb.open_books(), kb.open_books("gaps.sqlite")
    try:
        assert own.path == tmp_path / "kb.sqlite"
        assert gaps.path == tmp_path / "gaps.sqlite" and gaps.path.exists()
    finally:
        own.close()
        gaps.close()


def test_a_batch_is_written_to_json_before_the_write_lock(tmp_path: Path) -> None:
    """The JSON, hashes and seals of a batch are made before SQLite's write lock is taken:
    a body that cannot be written is refused at once, while another writer holds the lock,
    not after the 30 s busy timeout; and nothing is stored."""
    kb = KB(tmp_path / "kb.sqlite")
    other = sqlite3.connect(tmp_path / "kb.sqlite", isolation_level=None)
    other.execute("BEGIN IMMEDIATE")  # another process's write transaction
    try:
        t0 = time.monotonic()
        with pytest.raises(InputRejected):
            kb.submit_many([("feed", {"source": "s", "nodes": [{"handle": "a"}]}, "s", None,
                             None), ("feed", {"source": "s", "x": 2**64}, "s", None, None)],
                           seal=True)
        assert time.monotonic() - t0 < 5
    finally:
        other.execute("ROLLBACK")
        other.close()
    assert kb.counts() == {} and kb.queue_length() == 0
    kb.close()
