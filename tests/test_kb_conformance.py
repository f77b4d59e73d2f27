"""One KB suite, run against both implementations (the SQLite file and a real PostgreSQL
server started by tests/fixtures_postgres.py): submit, idempotent resubmit, the outbox, status,
the ops log, trust, meta, the builder lease and its fence, and the crash cases."""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from engine.input_policy import InputRejected
from engine.kb import canonical_json, stored_text
from engine.kb_protocol import KBProtocol, open_kb
from engine.lease import BuilderBusy, LeaseLost
from engine.oplog import EdgeOp, NodeOp
from engine.settings import Settings

ROOT = Path(__file__).resolve().parent.parent
Opener = Callable[..., KBProtocol]


@pytest.fixture(params=["sqlite", "postgresql"])
def kb_url(request: pytest.FixtureRequest) -> str:
    """The ROBOBRAIN_KB value of one backend (an empty database of its own)."""
    if request.param == "sqlite":
        return "sqlite"
    return request.getfixturevalue("postgres_url")


@pytest.fixture
def open_one(kb_url: str, tmp_path: Path) -> Iterator[Opener]:
    """Opens KB objects on one store (two objects: two would-be builders); closes them.
    ``host``: with PostgreSQL, a data dir of that host's own (as a replica on another machine
    has); the SQLite KB is its file, so every host there is the one data dir."""
    opened: list[KBProtocol] = []

    def opener(*, host: str = "a", **kw: float) -> KBProtocol:
        data = tmp_path / ("data" if kb_url == "sqlite" or host == "a" else f"data-{host}")
        kb = open_kb(kb_url, data, **kw)
        opened.append(kb)
        return kb

    yield opener
    for kb in opened:
        kb.close()


@pytest.fixture
def kb(open_one: Opener) -> KBProtocol:
    return open_one()


def feed(i: int) -> dict:
    return {"source": "t", "nodes": [{"handle": f"n{i}"}], "edges": []}


def test_the_setting_selects_the_implementation(kb: KBProtocol, kb_url: str) -> None:
    assert isinstance(kb, KBProtocol)
    assert type(kb).__name__ == ("KB" if kb_url == "sqlite" else "PostgresKB")
    assert Settings(kb=kb_url).kb == kb_url


def test_an_unknown_kb_is_refused_with_what_to_write(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="postgresql://user:password@host:port/database"):
        open_kb("mysql://x", tmp_path)
    with pytest.raises(ValueError, match="ROBOBRAIN_KB 'mysql://x' is not known"):
        Settings(kb="mysql://x")


def test_an_unreachable_server_is_named_without_its_password(tmp_path: Path) -> None:
    with pytest.raises(ConnectionError, match=r"postgresql://u:\*\*\*@127.0.0.1:1/db") as exc:
        open_kb("postgresql://u:secret@127.0.0.1:1/db", tmp_path)
    assert "secret" not in str(exc.value)


def test_submit_is_idempotent_and_queues_once(kb: KBProtocol) -> None:
    a = kb.submit("feed", feed(1), source="t", meta={"format": "native"}, original="{raw}")
    b = kb.submit("feed", feed(1), source="other")
    assert a.created and not b.created and a.id == b.id
    assert kb.queue_length() == 1 and kb.counts() == {"queued": 1}
    doc = kb.get(a.id)
    assert (doc.kind, doc.source, doc.meta, doc.body, doc.status) == (
        "feed", "t", {"format": "native"}, feed(1), "queued")
    assert kb.get("nope") is None


def test_submit_many_is_one_transaction(kb: KBProtocol) -> None:
    bad = {"x": "\udcff"}  # a lone surrogate cannot be written
    with pytest.raises(InputRejected):
        kb.submit_many([("feed", feed(1), "t", None, None), ("feed", bad, "t", None, None)])
    assert kb.counts() == {} and kb.queue_length() == 0  # nothing of the batch is kept
    out = kb.submit_many([("feed", feed(i), "t", None, None) for i in range(3)])
    assert [s.created for s in out] == [True] * 3 and kb.queue_length() == 3


def test_the_queue_is_fifo_and_applied_orders_are_consecutive(kb: KBProtocol) -> None:
    ids = [kb.submit("feed", feed(i), source="t").id for i in range(5)]
    assert [d.id for d in kb.queued(3)] == ids[:3]
    kb.mark_applied(ids[1], [NodeOp("+n", "n1")])
    kb.mark_applied(ids[0], [])
    kb.mark_rejected(ids[2], "bad edge type")
    assert [d.id for d in kb.queued(10)] == ids[3:]
    assert [(d.id, d.applied_order) for d in kb.applied()] == [(ids[1], 1), (ids[0], 2)]
    assert [d.id for d in kb.applied(1)] == [ids[0]]
    assert kb.last_applied_order() == 2
    assert kb.get(ids[2]).reason == "bad edge type"
    assert kb.counts() == {"applied": 2, "rejected": 1, "queued": 2}
    with pytest.raises(ValueError, match="not queued"):
        kb.mark_applied(ids[1], [])
    assert kb.last_applied_order() == 2  # the refused write changed nothing


def test_applied_pages_through_batches(kb: KBProtocol) -> None:
    ids = [kb.submit("feed", feed(i), source="t").id for i in range(7)]
    for i in ids:
        kb.mark_applied(i, [])
    assert [d.id for d in kb.applied(0, batch=2)] == ids
    assert [d.applied_order for d in kb.applied(4, batch=3)] == [5, 6, 7]


def test_held_documents_leave_the_queue_and_come_back_at_its_end(kb: KBProtocol) -> None:
    a, b = (kb.submit("feed", feed(i), source="t").id for i in range(2))
    kb.mark_held(a, "golden query q1 would change")
    assert [d.id for d in kb.queued(5)] == [b] and kb.get(a).status == "held"
    assert kb.requeue_held(a) and not kb.requeue_held(a) and not kb.requeue_held(b)
    assert [d.id for d in kb.queued(5)] == [b, a]
    with pytest.raises(ValueError, match="cannot be held"):
        kb.mark_held("nope", "x")


def test_listing_sources_trust_and_meta(kb: KBProtocol) -> None:
    ids = [kb.submit("feed" if i % 2 else "feedback", feed(i), source=f"s{i}").id
           for i in range(6)]
    kb.mark_applied(ids[0], [])
    assert [d.id for d in kb.list_documents(kind="feed")] == ids[1::2]
    assert [d.id for d in kb.list_documents(limit=2, offset=1)] == ids[1:3]
    assert [d.id for d in kb.list_documents(status="applied")] == [ids[0]]
    assert kb.sources_of(ids[:3] + ["nope"]) == {ids[i]: f"s{i}" for i in range(3)}
    kb.set_trust("s1", 0.9)
    kb.set_trust("s1", 0.2)
    with pytest.raises(ValueError, match=r"must be in \[0, 1\]"):
        kb.set_trust("s2", 1.5)
    assert kb.trust() == {"s1": 0.2}
    assert kb.get_meta("k") is None
    kb.set_meta("k", "1")
    kb.set_meta("k", "2")
    assert kb.get_meta("k") == "2"


def test_the_ops_log_by_document_after_a_seq_and_rewritten(kb: KBProtocol) -> None:
    a, b = (kb.submit("feed", feed(i), source="t").id for i in range(2))
    kb.mark_applied(a, [NodeOp("+n", "x"), EdgeOp("+e", "x", "IsTypeOf", "y")])
    kb.mark_applied(b, [NodeOp("~n", "y")])
    rows = list(kb.ops())
    assert [(did, ops) for _, did, ops in rows] == [
        (a, [NodeOp("+n", "x"), EdgeOp("+e", "x", "IsTypeOf", "y")]), (b, [NodeOp("~n", "y")])]
    assert [did for _, did, _ in kb.ops(after_seq=rows[0][0])] == [b]
    assert [did for _, did, _ in kb.ops(doc_id=a)] == [a]
    assert kb.rewrite_ops(iter([(b, [NodeOp("-n", "y")]), (a, [])])) == 1
    assert [(did, ops) for _, did, ops in kb.ops()] == [(b, [NodeOp("-n", "y")])]


def test_positions_by_time(kb: KBProtocol) -> None:
    ids = [kb.submit("feed", feed(i), source="t").id for i in range(2)]
    kb.mark_applied(ids[0], [])
    t = time.time()
    time.sleep(0.02)
    kb.mark_applied(ids[1], [])
    assert kb.position_at(0) == 0 and kb.position_at(t) == 1 and kb.position_at(t + 60) == 2
    assert kb.applied_at(1) <= t < kb.applied_at(2) and kb.applied_at(3) is None


def test_seals_verify_only_their_own_body_and_kb(open_one: Opener) -> None:
    kb = open_one()
    doc = kb.get(kb.submit("feed", feed(1), source="t", seal=True).id)
    assert kb.sealed(doc)
    assert not kb.sealed(kb.get(kb.submit("feed", feed(2), source="t").id))
    forged = type(doc)(**{**{f: getattr(doc, f) for f in doc.__slots__}, "body": feed(3)})
    assert not kb.sealed(forged)
    assert open_one().sealed(doc)  # one KB, one key: a second object verifies it too


def test_a_read_document_is_sealed_on_the_text_it_was_read_from(kb: KBProtocol) -> None:
    """The builder checks every queued body's seal: on the stored text it was just parsed
    from, not on a new serialization of the body (the same answer, by the same text)."""
    doc_id = kb.submit("feed", feed(1), source="t", seal=True).id
    [queued] = kb.queued(1)
    got = kb.get(doc_id)
    for doc in (queued, got):
        assert doc.read is not None and doc.read[0] is doc.body
        assert doc.read[1] == canonical_json(doc.body)  # the stored canonical text
        assert stored_text(doc) is doc.read[1]  # not written anew
        assert kb.sealed(doc)
    other = dataclasses.replace(got, body=feed(2))  # another body: checked on its own JSON
    assert stored_text(other) == canonical_json(feed(2)) and not kb.sealed(other)
    assert dataclasses.replace(other, body=feed(1)) == got and kb.sealed(
        dataclasses.replace(other, body=feed(1)))  # equal to the stored body: sealed again


def test_everything_survives_a_reopen(open_one: Opener) -> None:
    kb = open_one()
    a = kb.submit("feed", feed(1), source="t").id
    kb.mark_applied(a, [NodeOp("+n", "n1")])
    kb.set_trust("t", 0.7)
    kb.set_meta("k", "v")
    kb.close()
    again = open_one()
    assert again.get(a).applied_order == 1 and again.trust() == {"t": 0.7}
    assert again.get_meta("k") == "v" and [d for _, d, _ in again.ops()] == [a]


def test_concurrent_submitters_lose_nothing_and_store_each_once(open_one: Opener) -> None:
    kbs = [open_one() for _ in range(4)]

    def client(k: int) -> None:
        for i in range(25):
            kbs[k].submit("feed", feed(i % 40 + 10 * k), source=f"c{k}")

    threads = [threading.Thread(target=client, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    distinct = {i % 40 + 10 * k for k in range(4) for i in range(25)}
    assert kbs[0].queue_length() == len(distinct) == kbs[0].counts()["queued"]


def test_one_of_two_kb_objects_holds_the_builder_lease(open_one: Opener) -> None:
    a, b = open_one(), open_one()
    doc = a.submit("feed", feed(1), source="t").id
    assert a.acquire_builder().mine and a.holds_builder
    lease = b.acquire_builder()
    assert not lease.mine and lease.holder == a.holder and not b.holds_builder
    assert b.builder_lease().holder == a.holder
    with pytest.raises(BuilderBusy, match="only one process may apply the queue"):
        b.mark_applied(doc, [])
    assert b.queue_length() == 1  # the fenced-out write changed nothing
    a.release_builder()
    assert b.builder_lease() is None and b.acquire_builder().mine
    b.mark_applied(doc, [])
    assert a.last_applied_order() == 1


def test_the_first_write_takes_a_free_lease_and_close_gives_it_back(open_one: Opener) -> None:
    a, b = open_one(), open_one()
    a.mark_applied(a.submit("feed", feed(1), source="t").id, [])
    assert a.holds_builder and b.builder_lease().holder == a.holder
    a.close()
    assert b.builder_lease() is None and b.acquire_builder().mine


def test_a_lost_lease_is_seen_by_the_fence(open_one: Opener) -> None:
    a, b = open_one(lease_s=1.0), open_one(lease_s=1.0)
    doc = a.submit("feed", feed(1), source="t").id
    assert a.acquire_builder().mine
    a._heartbeat.stop()  # a frozen holder: no more renewals  # noqa: SLF001
    time.sleep(1.1)
    assert b.acquire_builder().mine  # expired: taken over
    with pytest.raises(LeaseLost, match="lost the builder lease"):
        a.mark_applied(doc, [])
    assert not a.holds_builder and b.queue_length() == 1
    b.mark_applied(doc, [])


def test_the_heartbeat_keeps_a_live_lease_past_its_ttl(open_one: Opener) -> None:
    a, b = open_one(lease_s=1.0), open_one(lease_s=1.0)
    assert a.acquire_builder().mine
    time.sleep(1.5)
    assert not b.acquire_builder().mine and a.holds_builder


HOLDER = """
import sys, time
from pathlib import Path
from engine.kb_protocol import open_kb
kb = open_kb(sys.argv[1], Path(sys.argv[2]), lease_s=600)
assert kb.acquire_builder().mine
print("holding", flush=True)
time.sleep(600)
"""


def test_a_killed_holder_frees_the_lease_at_once(kb_url: str, tmp_path: Path,
                                                 open_one: Opener) -> None:
    proc = subprocess.Popen([sys.executable, "-c", HOLDER, kb_url, str(tmp_path / "data")],
                            cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "holding"
        kb = open_one()
        assert not kb.acquire_builder().mine  # a live holder on this host keeps it
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        assert kb.acquire_builder().mine  # its pid is gone: free now, not after 600 s
    finally:
        proc.kill()
        proc.wait()


def test_missing_postgresql_binaries_say_how_to_install_them() -> None:
    from engine.pg_local import PostgresError, pg_bin

    with pytest.raises(PostgresError, match="install the Debian package 'postgresql'"):
        pg_bin("initdb-of-no-such-version")


SUBMITTER = """
import sys
from pathlib import Path
from engine.kb_protocol import open_kb
kb = open_kb(sys.argv[1], Path(sys.argv[2]))
print("open", flush=True)
for b in range(10_000):
    kb.submit_many([("feed", {"source": "t", "batch": b, "i": i}, "t", None, None)
                    for i in range(50)])
"""


def test_a_submitter_killed_mid_batch_leaves_whole_batches_only(kb_url: str, tmp_path: Path,
                                                                open_one: Opener) -> None:
    proc = subprocess.Popen([sys.executable, "-c", SUBMITTER, kb_url, str(tmp_path / "data")],
                            cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "open"
        kb = open_one()
        deadline = time.time() + 60
        while kb.queue_length() < 200 and time.time() < deadline:
            time.sleep(0.01)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    finally:
        proc.kill()
        proc.wait()
    docs = kb.list_documents(limit=1_000_000)
    batches = Counter(d.body["batch"] for d in docs)
    assert batches and set(batches.values()) == {50}, "a batch was kept in part"
    assert kb.queue_length() == len(docs) == kb.counts()["queued"]  # each with its outbox row
    assert [d.id for d in kb.queued(len(docs))] == [d.id for d in docs]


def test_a_replica_survives_the_database_dropping_its_connections(postgres_url: str,
                                                                  tmp_path: Path) -> None:
    """A PostgreSQL restart or fail-over drops every session: the KB reconnects, repeats
    what is safe to repeat (reads, content-addressed submits) and goes on."""
    import psycopg

    kb = open_kb(postgres_url, tmp_path)
    try:
        first = kb.submit("feed", feed(1), source="t").id

        def drop_sessions() -> None:
            with psycopg.connect(postgres_url, autocommit=True) as admin:
                admin.execute("SELECT pg_terminate_backend(pid) FROM pg_stat_activity "
                              "WHERE datname = current_database() AND pid <> pg_backend_pid()")

        drop_sessions()
        assert kb.get(first).status == "queued"  # a read, on a new connection
        drop_sessions()
        second = kb.submit("feed", feed(2), source="t")
        assert second.id != first and kb.queue_length() == 2
        drop_sessions()
        assert not kb.submit("feed", feed(2), source="t").created
    finally:
        kb.close()


def test_the_heartbeat_reconnects_after_the_database_drops_it(postgres_url: str,
                                                              tmp_path: Path) -> None:
    import psycopg

    a, b = (open_kb(postgres_url, tmp_path, lease_s=1.0) for _ in range(2))
    try:
        assert a.acquire_builder().mine
        for _ in range(3):  # every third of a second the heartbeat's session is dropped
            time.sleep(0.4)
            with psycopg.connect(postgres_url, autocommit=True) as admin:
                admin.execute("SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE "
                              "datname = current_database() AND pid <> pg_backend_pid()")
        time.sleep(0.8)
        assert not b.acquire_builder().mine and a.holds_builder  # renewed all along
    finally:
        a.close()
        b.close()


def test_the_cli_works_on_the_kb_the_setting_names(kb_url: str, tmp_path: Path) -> None:
    """``robobrain ingest / feeds / feeds show / query --as-of`` open the KB through the factory: with
    ROBOBRAIN_KB=postgresql://... they read and write the server's KB, not a local file."""
    import json

    from fixtures_core import chain_feed
    from typer.testing import CliRunner

    from api.cli import app

    path = tmp_path / "feed.json"
    path.write_text(json.dumps(chain_feed("cli", 0)))
    env = {"ROBOBRAIN_KB": kb_url, "ROBOBRAIN_STARTER_KNOWLEDGE": "none"}
    data = tmp_path / "data"

    def run(*args: str) -> str:
        result = CliRunner().invoke(app, ["--data-dir", str(data), *args], env=env,
                                    catch_exceptions=False)
        assert result.exit_code == 0, result.output
        return result.stdout

    run("ingest", str(path))
    (row,) = json.loads(run("feeds", "--json"))
    assert row["status"] == "applied" and row["source"] == "cli"
    shown = json.loads(run("feeds", "show", row["id"], "--json"))
    assert shown["id"] == row["id"] and shown["body"]["source"] == "cli"
    program = "count (fetch ({handle: 'c0'}) -> (x))"
    assert json.loads(run("query", "--json", "--as-of", "1", program))["as_of"]["position"] == 1
    assert json.loads(run("query", "--json", "--as-of", "0", program))["result"] == 0
    kb = open_kb(kb_url, data)
    try:
        assert kb.counts() == {"applied": 1}
    finally:
        kb.close()
    assert (data / "kb.sqlite").exists() == (kb_url == "sqlite")


def test_lease_times_are_the_database_servers_on_postgresql(
        postgres_url: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Hosts' clocks differ: a standby whose clock runs an hour ahead must not see a live
    builder's lease expired (on PostgreSQL the lease is timed by the server's clock)."""
    a, b = (open_kb(postgres_url, tmp_path, lease_s=30) for _ in range(2))
    try:
        assert a.acquire_builder().mine
        real = time.time
        monkeypatch.setattr(time, "time", lambda: real() + 3600)  # b's host: an hour ahead
        assert b.builder_lease().holder == a.holder
        assert not b.acquire_builder().mine
    finally:
        monkeypatch.undo()
        a.close()
        b.close()


OTHER_HOST_HOLDER = """
import sys, time
from pathlib import Path
import engine.lease
engine.lease.HOST = "another-host"  # as a worker on another machine would write it
from engine.kb_protocol import open_kb
kb = open_kb(sys.argv[1], Path(sys.argv[2]), lease_s=600)
assert kb.acquire_builder().mine
print("holding", flush=True)
time.sleep(600)
"""


def test_a_builder_killed_on_another_host_frees_the_lease_at_once_on_postgresql(
        postgres_url: str, tmp_path: Path) -> None:
    """Its pid cannot be checked from here, but its database session can: when the session
    is gone the lease is free now, not after its ttl (600 s here)."""
    proc = subprocess.Popen([sys.executable, "-c", OTHER_HOST_HOLDER, postgres_url,
                             str(tmp_path / "other")], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    kb = open_kb(postgres_url, tmp_path / "here")
    try:
        assert proc.stdout.readline().strip() == "holding"
        lease = kb.builder_lease()
        assert lease.host == "another-host" and not kb.acquire_builder().mine
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        deadline = time.time() + 10  # the server notices the closed session
        while not kb.acquire_builder().mine:
            assert time.time() < deadline, "the dead holder's lease was not freed"
            time.sleep(0.05)
    finally:
        proc.kill()
        proc.wait()
        kb.close()


# -- the review books (engine.books): one per deployment, whichever host writes -----------------
AFFORDANCES = "affordances n := fetch ({name: n}) -['HasAffordance']-> (v)"


def test_a_definition_saved_through_one_kb_is_seen_through_another(open_one: Opener) -> None:
    from api.definitions import DefinitionLibrary

    here, there = DefinitionLibrary(open_one()), DefinitionLibrary(open_one(host="b"))
    try:
        here.refresh()
        there.refresh()
        saved = here.save("affordances", AFFORDANCES, user="ann")
        assert there.get("affordances") is None  # not before its refresh
        assert there.refresh() and not there.refresh()  # changed once, then unchanged
        seen = there.get("affordances")
        assert seen == saved and (seen.params, seen.user) == (["n"], "ann")
        assert there.prelude() == here.prelude() and there.version == here.version
        here.save("uses", "uses n := fetch ({name: n}) -['CanUse']-> (v)", user="ann")
        assert there.delete("affordances", user="bob")
        assert here.refresh() and [d.name for d in here.list()] == ["uses"]
        assert [(h["user"], h["deleted"]) for h in here.history("affordances")] == [
            ("ann", False), ("bob", True)]
    finally:
        here.close()
        there.close()


def test_a_hold_approved_through_one_kb_is_approved_through_another(open_one: Opener) -> None:
    from engine.golden_guard import HoldBook, NotHeld

    a, b = open_one(), open_one(host="b")
    doc = a.submit("feed", feed(1), source="t").id
    builder, admin = HoldBook(a), HoldBook(b)
    try:
        builder.hold(doc, ["q1"], "golden 'q1' broke: cup missing")
        assert [h.doc_id for h in admin.list()] == [doc] and not admin.approved(doc)
        assert admin.get(doc).reason == "golden 'q1' broke: cup missing"
        released = admin.approve(doc, user="root")
        assert (released.released, released.released_by) == ("approved", "root")
        assert builder.approved(doc) and builder.get(doc) == released
        assert builder.list() == [] and builder.list(open_only=False) == [released]
        assert [d.id for d in a.queued(5)] == [doc]  # queued again, for the builder
        with pytest.raises(NotHeld, match="is queued, not held"):
            builder.approve(doc, user="root")
        builder.hold(doc, ["q2"], "golden 'q2' broke")  # held again: a new record
        assert not admin.approved(doc) and admin.get(doc).goldens == ["q2"]
        assert admin.release_for("q2", user="root") == [doc] and not builder.approved(doc)
        assert builder.get(doc).released == "golden changed"
    finally:
        builder.close()
        admin.close()


def test_gaps_counted_through_one_kb_are_one_work_list_and_close_anywhere(
        open_one: Opener) -> None:
    from engine import gaps as gaps_module
    from engine.gaps import GAPS_FILE, GapBook

    a, b = open_one(), open_one(host="b")
    here, there = GapBook(a.open_books(GAPS_FILE)), GapBook(b.open_books(GAPS_FILE))
    try:
        for book in (here, there, here):
            book.observe("p1", {"h": "egg"}, "empty")
        there.observe("p2", {}, "low belief")
        assert [(g.program, g.asked) for g in here.top()] == [("p1", 3), ("p2", 1)]
        assert here.top() == there.top() and here.count_open() == there.count_open() == 2
        assert there.refresh() == 2  # p1 through `here` and its growth: read once
        assert there.refresh() == 0  # nothing new: one indexed query, no rows
        assert there.observe("p1", {"h": "egg"}, None) is not None  # answered over there
        assert [g.program for g in here.top()] == ["p2"]
        # an answer within REFRESH_S of the last read does not look; after it, it does
        here.observe("p3", {}, "empty")
        there.refresh()
        here.observe("p4", {}, "empty")
        assert there.observe("p4", {}, None) is None  # not read yet: nothing written
        there._read_at -= gaps_module.REFRESH_S  # noqa: SLF001 (as if a second went by)
        assert there.observe("p4", {}, None) is not None
        assert {g.program for g in here.top()} == {"p2", "p3"}
    finally:
        here.close()
        there.close()


def test_the_gap_book_reopens_with_a_fresh_count_and_stays_bounded(
        open_one: Opener, monkeypatch: pytest.MonkeyPatch) -> None:
    from engine import gaps as gaps_module
    from engine.gaps import GAPS_FILE, GapBook

    kb = open_one()
    book = GapBook(kb.open_books(GAPS_FILE))
    try:
        book.observe("p", {}, "empty", at=10.0)
        book.observe("p", {}, "empty", at=11.0)
        book.observe("p", {}, None, at=12.0)
        book.observe("p", {}, "low belief", at=13.0)  # asked again: open, counted afresh
        assert [(g.asked, g.why, g.first_at, g.last_at) for g in book.top()] == [
            (1, "low belief", 13.0, 13.0)]
        monkeypatch.setattr(gaps_module, "MAX_GAPS", 3)
        monkeypatch.setattr(gaps_module, "PRUNE_EVERY", 1)
        for _ in range(2):
            book.observe("asked thrice", {}, "empty")
        for i in range(4):
            book.observe(f"flood {i}", {}, "empty")
        # the most asked, then the most recently asked (p, asked once at t=13, goes)
        assert [g.program for g in book.top(10)] == ["asked thrice", "flood 3", "flood 2"]
        book.close_gap(book.top(1)[0].key)
        assert book.count_open() == 2 and "asked thrice" not in [g.program for g in book.top()]
    finally:
        book.close()
