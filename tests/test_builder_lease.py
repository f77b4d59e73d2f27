"""Exactly one builder per KB: the builder lease held in the KB (``engine.lease``), tried with
real processes (two workers at once, a worker beside ``serve``, a frozen and a killed holder)
on a scaled-down version of issue 16's scenario."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import httpx
import pytest
from fixtures_api import start_server, stop_server
from fixtures_core import chain_feed

from engine.kb import KB
from engine.lease import BuilderBusy, LeaseLost, catch_up
from engine.runtime import Engine
from engine.settings import Settings
from engine.store import graph_signature

N_FEEDS, WIDTH, N_APPROVALS, N_EDIT_PAIRS = 300, 12, 60, 20
ROOT = Path(__file__).parent.parent


def robobrain(data_dir: Path, *args: str, **env: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-c", "from api.cli import app; app(prog_name='robobrain')",
         "--data-dir", str(data_dir), *args],
        env={**os.environ, "ROBOBRAIN_STARTER_KNOWLEDGE": "none", **env}, cwd=ROOT,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )


def queue_scenario(kb: KB) -> int:
    """Feeds, then approvals of their nodes, then add / delete edit pairs, all queued."""
    docs: list = [("feed", chain_feed(f"src{i % 7}", i * 10, WIDTH), f"src{i % 7}", None, None)
                  for i in range(N_FEEDS)]
    docs += [("feedback", {"target": {"handle": f"c{i * 10}"}, "verdict": "approve",
                           "user": "u", "nonce": str(i)}, "user:u", None, None)
             for i in range(N_APPROVALS)]
    for i in range(N_EDIT_PAIRS):
        node = {"handle": f"w_tmp{i}", "name": f"temp {i}", "type": "Concept"}
        docs.append(("edit", {"op": "add_node", "node": node, "user": "u", "nonce": str(i)},
                     "user:u", None, None))
        docs.append(("edit", {"op": "delete_node", "node": {"handle": f"w_tmp{i}"},
                              "user": "u", "nonce": str(i)}, "user:u", None, None))
    kb.submit_many(docs)
    return len(docs)


def assert_built_once(data: Path, total: int) -> None:
    """Every document applied exactly once, in one contiguous order; the graph a server
    loads has every approval and equals the one ``robobrain rebuild`` makes."""
    kb = KB(data / "kb.sqlite")
    assert kb.counts() == {"applied": total}, kb.counts()
    applied = kb.list_documents(limit=total + 1)
    assert sorted(d.applied_order for d in applied) == list(range(1, total + 1))
    per_doc = Counter(doc_id for _, doc_id, _ in kb.ops())
    assert per_doc and max(per_doc.values()) == 1, "a document's operations logged twice"
    kb.close()
    engine = Engine(Settings(data_dir=data, starter_knowledge="none"))
    assert sum(n.approvals for n in engine.store.iter_nodes()) == N_APPROVALS
    assert not engine.store.get_nodes([f"w_tmp{i}" for i in range(N_EDIT_PAIRS)])
    live = graph_signature(engine.store)
    engine.close()
    rebuilt = robobrain(data, "rebuild")
    _, stderr = rebuilt.communicate(timeout=300)
    assert rebuilt.returncode == 0, stderr
    engine = Engine(Settings(data_dir=data, starter_knowledge="none"))
    assert graph_signature(engine.store) == live
    engine.close()


def wait_for_holder(kb: KB, pid: int, proc: subprocess.Popen, timeout: float = 120) -> None:
    deadline = time.time() + timeout
    while time.time() < deadline:
        lease = kb.builder_lease()
        if lease is not None and lease.pid == pid:
            return
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.02)
    raise AssertionError(f"pid {pid} never became the builder")


def test_two_workers_at_once_build_once(tmp_path: Path) -> None:
    data = tmp_path / "data"
    kb = KB(data / "kb.sqlite")
    total = queue_scenario(kb)
    # Two workers started together: one builds, the other waits for it (--wait).
    first = robobrain(data, "worker", "--forever", "--wait", "--poll", "0.1",
                      ROBOBRAIN_SNAPSHOT_EVERY_OPS="300")
    second = robobrain(data, "worker", "--wait", ROBOBRAIN_SNAPSHOT_EVERY_OPS="300")
    wait_for_holder(kb, first.pid, first)  # after `second` finished, if it won the race
    # A third worker without --wait refuses at once and names the builder.
    third = robobrain(data, "worker")
    _, stderr = third.communicate(timeout=120)
    assert third.returncode == 1
    assert f"pid {first.pid}" in stderr and "--wait" in stderr, stderr
    # The builder dies without a word (SIGKILL): its lease is free at once on this host,
    # so a waiting or a new worker finishes the queue.
    first.send_signal(signal.SIGKILL)
    first.wait(30)
    out2, err2 = second.communicate(timeout=300)
    assert second.returncode == 0, err2
    last = robobrain(data, "worker")
    _, err3 = last.communicate(timeout=300)
    assert last.returncode == 0, err3
    assert kb.queue_length() == 0
    kb.close()
    assert_built_once(data, total)


def test_serve_and_a_worker_do_not_both_build(tmp_path: Path) -> None:
    """``serve`` in auto builder mode and a worker started together: whichever takes the
    lease builds; the other follows (the server) or waits, saying for whom (the worker)."""
    data = tmp_path / "data"
    kb = KB(data / "kb.sqlite")
    total = queue_scenario(kb)
    log = tmp_path / "worker.err"
    with open(log, "w") as err:
        worker = subprocess.Popen(
            [sys.executable, "-c", "from api.cli import app; app(prog_name='robobrain')",
             "--data-dir", str(data), "worker", "--wait"],
            env={**os.environ, "ROBOBRAIN_STARTER_KNOWLEDGE": "none"}, cwd=ROOT,
            stdout=subprocess.DEVNULL, stderr=err)
    proc, url = start_server(data, env={"ROBOBRAIN_BUILDER_MODE": "auto"})
    try:
        deadline = time.time() + 120
        while kb.queue_length() and time.time() < deadline:
            time.sleep(0.05)
        assert kb.queue_length() == 0
        nodes = N_FEEDS * 10 + WIDTH - 10
        while time.time() < deadline:  # the server's graph has what the builder applied
            stats = httpx.get(f"{url}/stats", timeout=10).json()
            if stats["nodes"] == nodes:
                break
            time.sleep(0.1)
        assert stats["nodes"] == nodes, stats
        server_pid = proc.pid
        worker_built = worker.poll() is not None
    finally:
        out = stop_server(proc)
    assert "Traceback" not in out, out[-3000:]
    assert worker.wait(120) == 0, log.read_text()
    if not worker_built:  # the server built: the worker said whom it waited for
        assert f"waiting: pid {server_pid}" in log.read_text(), log.read_text()
    kb.close()
    assert_built_once(data, total)


def test_a_second_kb_object_is_fenced_out(tmp_path: Path) -> None:
    """The lease is checked in the transaction that marks a document: a process that does
    not hold it cannot record an application, and the KB is unchanged."""
    path = tmp_path / "kb.sqlite"
    a, b = KB(path), KB(path)
    doc = a.submit("feed", chain_feed("s", 0), source="s").id
    assert a.acquire_builder().mine and a.holds_builder
    lease = b.acquire_builder()
    assert not lease.mine and lease.pid == os.getpid() and lease.holder == a.holder
    with pytest.raises(BuilderBusy, match="another process is the builder"):
        b.mark_applied(doc, [])
    with pytest.raises(BuilderBusy):
        b.mark_rejected(doc, "no")
    assert a.get(doc).status == "queued" and a.queue_length() == 1
    a.release_builder()
    assert b.acquire_builder().mine and b.builder_lease().holder == b.holder
    b.mark_applied(doc, [])
    with pytest.raises(ValueError, match="not queued"):  # never applied twice
        b.mark_applied(doc, [])
    a.close()
    b.close()
    assert KB(path).builder_lease() is None, "close gives the lease back"


HOLD = """
import sys, time
from engine.kb import KB
kb = KB(sys.argv[1], lease_s=float(sys.argv[2]))
doc = kb.submit("feed", {"source": "s", "nodes": [{"handle": "x"}]}, source="s").id
assert kb.acquire_builder().mine
print("held", flush=True)
sys.stdin.readline()
try:
    kb.mark_applied(doc, [])
    print("applied", flush=True)
except Exception as exc:
    print(type(exc).__name__, exc, flush=True)
"""


def holder(path: Path, ttl: float) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(path), str(ttl)], cwd=ROOT,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "held"
    return proc


def test_a_frozen_holder_loses_the_lease_and_cannot_write(tmp_path: Path) -> None:
    path = tmp_path / "kb.sqlite"
    proc = holder(path, ttl=1.0)
    kb = KB(path)
    try:
        assert kb.acquire_builder().pid == proc.pid
        proc.send_signal(signal.SIGSTOP)  # frozen: its heartbeat stops too
        time.sleep(1.5)
        assert kb.acquire_builder().mine, "an expired lease is free"
        proc.send_signal(signal.SIGCONT)
        out, _ = proc.communicate("go\n", timeout=30)
        assert out.startswith("LeaseLost") and "lost the builder lease" in out, out
        assert kb.queue_length() == 1
    finally:
        proc.kill()
        kb.close()


def test_a_killed_holder_frees_the_lease_at_once(tmp_path: Path) -> None:
    path = tmp_path / "kb.sqlite"
    proc = holder(path, ttl=600.0)
    kb = KB(path)
    try:
        assert not kb.acquire_builder().mine
        proc.kill()  # not reaped yet: a zombie holds nothing either
        deadline = time.time() + 10
        while kb.builder_lease() is not None and time.time() < deadline:
            time.sleep(0.01)
        assert kb.builder_lease() is None
        assert kb.acquire_builder().mine, "a dead pid on this host holds nothing"
        proc.wait(30)
    finally:
        kb.close()


def test_a_live_holder_keeps_its_lease_by_heartbeat(tmp_path: Path) -> None:
    path = tmp_path / "kb.sqlite"
    a, b = KB(path, lease_s=1.0), KB(path)
    a.acquire_builder()
    time.sleep(1.6)  # longer than the lease: the heartbeat renewed it
    assert not b.acquire_builder().mine and a.holds_builder
    a.close()
    b.close()


def test_lease_lost_is_raised_to_the_old_holder(tmp_path: Path) -> None:
    path = tmp_path / "kb.sqlite"
    a, b = KB(path), KB(path)
    doc = a.submit("feed", chain_feed("s", 0), source="s").id
    a.acquire_builder()
    with sqlite3.connect(path) as db:  # as if a's lease had expired and b had taken it
        db.execute("UPDATE builder_lease SET expires_at = 0")
    assert b.acquire_builder().mine
    with pytest.raises(LeaseLost):
        a.mark_applied(doc, [])
    assert a.get(doc).status == "queued"
    a.close()
    b.close()


def test_snapshot_writers_never_collide(tmp_path: Path) -> None:
    """Two processes' snapshot writes once shared 'graph.tmp': one rename found it gone."""
    settings = Settings(data_dir=tmp_path / "data", starter_knowledge="none")
    engines = [Engine(settings) for _ in range(2)]
    engines[0].kb.submit("feed", chain_feed("s", 0, 200), source="s")
    engines[0].drain()
    assert catch_up(engines[1]) == 1  # both graphs hold the feed: both snapshots are valid
    errors: list[BaseException] = []

    def write(engine: Engine) -> None:
        try:
            for _ in range(15):
                engine.save_snapshot()
        except BaseException as exc:
            errors.append(exc)

    threads = [threading.Thread(target=write, args=(e,)) for e in engines]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    assert not list(settings.data_dir.glob("*.tmp")) and not list(
        settings.data_dir.glob("*.part"))
    for e in engines:
        e.close()
    reopened = Engine(settings)
    assert reopened.loaded["from"] == "snapshot" and reopened.store.count_nodes() == 200
    reopened.close()


def test_a_server_handed_a_follower_engine_replays_what_the_builder_applied(
        tmp_path: Path) -> None:
    """serve opens its engine, a worker (the builder) applies more, then the server starts on
    that engine: it must replay those documents, not take the KB's position as its own."""
    from api.service import Service

    settings = Settings(data_dir=tmp_path / "data", starter_knowledge="none")
    follower = Engine(settings)  # loaded: nothing applied yet
    builder = Engine(settings)
    builder.kb.submit("feed", chain_feed("s", 0, 30), source="s")
    builder.drain()
    assert follower.store.count_nodes() == 0 and not follower.kb.holds_builder
    service = Service(settings, follower, owns_engine=False)
    service.start(background=False)
    try:
        assert follower.store.count_nodes() == 30, "the builder's feed was replayed here"
        assert service.position == builder.kb.last_applied_order()
    finally:
        service.stop()
        follower.close()
        builder.close()


def test_rebuild_beside_a_builder_changes_nothing(tmp_path: Path) -> None:
    settings = Settings(data_dir=tmp_path / "data", starter_knowledge="none")
    builder, other = Engine(settings), Engine(settings)
    builder.kb.submit("feed", chain_feed("s", 0, 10), source="s")
    builder.drain()
    catch_up(other)
    before = graph_signature(other.store)
    ops_before = list(other.kb.ops())
    with pytest.raises(BuilderBusy):
        other.rebuild()
    assert graph_signature(other.store) == before and list(other.kb.ops()) == ops_before
    builder.close()
    assert other.rebuild() > 0  # the lease is free now
    other.close()


def test_cli_commands_beside_a_builder_say_who_builds(tmp_path: Path) -> None:
    """With another holder of the lease: ingest and trust queue and name it, rebuild and worker
    exit 1 and name it; nothing is applied by them."""
    from typer.testing import CliRunner

    from api.cli import app

    data = tmp_path / "data"
    holder_kb = KB(data / "kb.sqlite")  # this process, another KB object: another holder
    assert holder_kb.acquire_builder().mine
    feed = tmp_path / "f.json"
    feed.write_text(json.dumps(chain_feed("s", 0)))
    runner = CliRunner()

    def run(*args: str):
        return runner.invoke(app, ["--data-dir", str(data), *args], catch_exceptions=False)

    ingested = run("ingest", str(feed))
    assert ingested.exit_code == 0 and "is the builder and applies them" in ingested.stderr
    assert holder_kb.queue_length() == 1
    for args in (("rebuild",), ("worker",)):
        result = run(*args)
        assert result.exit_code == 1, args
        assert f"pid {os.getpid()}" in result.stderr and "builder" in result.stderr, args
    assert holder_kb.queue_length() == 1 and holder_kb.counts() == {"queued": 1}
    trusted = runner.invoke(app, ["--data-dir", str(data), "trust", "s", "0.9"],
                            env={"ROBOBRAIN_APPLY_WAIT_S": "0.2"}, catch_exceptions=False)
    assert trusted.exit_code == 0 and "is the builder and applies it" in trusted.stderr
    assert holder_kb.counts() == {"queued": 2}
    holder_kb.close()
    assert run("worker").exit_code == 0
    kb = KB(data / "kb.sqlite")
    assert kb.counts() == {"applied": 2} and kb.trust() == {"s": 0.9}
    kb.close()


def test_a_holder_never_closed_frees_the_lease_when_collected(tmp_path: Path) -> None:
    """A KB object dropped without close() (a script, a test) leaves no lease behind in its
    process: its heartbeat stops and the lease is free at once."""
    import gc

    path = tmp_path / "kb.sqlite"
    first = KB(path)
    assert first.acquire_builder().mine
    other = KB(path)
    assert not other.acquire_builder().mine
    del first
    gc.collect()
    assert other.acquire_builder().mine
    other.close()


def test_two_lifespans_of_one_app_share_one_service(tmp_path: Path) -> None:
    """Test transports start a lifespan per client; two Services on one engine would both
    build (a document marked twice) and replay into one graph."""
    from fastapi.testclient import TestClient

    from api.app import create_app

    settings = Settings(data_dir=tmp_path / "data", starter_knowledge="none")
    engine = Engine(settings)
    app = create_app(settings, engine)
    with TestClient(app) as outer:
        service = app.state.service
        with TestClient(app) as inner:
            assert app.state.service is service
            assert inner.post("/feeds", json=chain_feed("s", 0)).status_code == 202
        assert app.state.service is service, "the inner client's exit keeps it running"
        assert outer.get("/healthz").status_code == 200
        deadline = time.time() + 30
        while engine.kb.queue_length() and time.time() < deadline:
            time.sleep(0.05)
        assert engine.kb.counts() == {"applied": 1}
    assert app.state.service is None
    engine.close()


def test_a_server_that_lost_the_lease_reloads_its_graph(tmp_path: Path) -> None:
    """A builder frozen past its lease applied a document in memory that the KB refused to
    record: it reloads its graph from the KB and applies the document once it builds again."""
    from api.service import Service

    settings = Settings(data_dir=tmp_path / "data", starter_knowledge="none")
    engine = Engine(settings)
    engine.kb.submit("feed", chain_feed("s", 0), source="s")
    engine.drain()
    service = Service(settings, engine, owns_engine=False)
    service.start(background=False)
    thief = KB(engine.kb.path)
    try:
        with sqlite3.connect(engine.kb.path) as db:  # as if frozen past the lease
            db.execute("UPDATE builder_lease SET expires_at = 0")
        assert thief.acquire_builder().mine
        doc = engine.kb.submit("feedback", {"target": {"handle": "c0"}, "verdict": "approve",
                                            "user": "u", "nonce": "1"}, source="user:u").id
        service.sync_once()  # applies it in memory, the KB refuses the mark: reload
        assert engine.store.get_nodes(["c0"])["c0"].approvals == 0
        assert engine.kb.get(doc).status == "queued" and not engine.kb.holds_builder
        thief.release_builder()
        service.sync_once()  # the builder again
        assert engine.kb.get(doc).status == "applied"
        assert engine.store.get_nodes(["c0"])["c0"].approvals == 1
    finally:
        thief.close()
        service.stop()
        engine.close()
