"""Ordered, highly available building on one PostgreSQL KB, with real processes: two workers
(each with its own data dir and host name, as on two machines; a lease of 600 s, so only the
leader's closed KB session can free it in time), the leader killed with SIGKILL in the middle
of a batch while a client keeps submitting; the standby takes over. Every accepted document is
applied exactly once, in one contiguous order, and the survivor's graph equals a rebuild."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import pytest
from fixtures_core import chain_feed

from engine.kb_protocol import KBProtocol, open_kb
from engine.runtime import Engine
from engine.settings import Settings
from engine.store import graph_signature

ROOT = Path(__file__).parent.parent
N_FEEDS, WIDTH, N_APPROVALS, N_LATE = 240, 10, 40, 60


def robobrain(host: str, data_dir: Path, kb_url: str, *args: str) -> subprocess.Popen:
    """``robobrain ...`` as a process that names itself ``host`` in the builder lease (as on
    another machine: its pid cannot be checked from the others, only its KB session)."""
    env = {**os.environ, "ROBOBRAIN_STARTER_KNOWLEDGE": "none", "ROBOBRAIN_KB": kb_url,
           "ROBOBRAIN_BUILDER_BATCH": "16", "ROBOBRAIN_BUILDER_LEASE_S": "600"}
    code = (f"import engine.lease; engine.lease.HOST = {host!r}; "
            "from api.cli import app; app(prog_name='robobrain')")
    return subprocess.Popen(
        [sys.executable, "-c", code, "--data-dir", str(data_dir), *args],
        env=env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def queue(kb: KBProtocol) -> int:
    """Feeds whose chains overlap (the builder's order matters), then approvals."""
    docs: list = [("feed", chain_feed(f"src{i % 5}", i * 5, WIDTH), f"src{i % 5}", None, None)
                  for i in range(N_FEEDS)]
    docs += [("feedback", {"target": {"handle": f"c{i * 5}"}, "verdict": "approve",
                           "user": "u", "nonce": str(i)}, "user:u", None, None)
             for i in range(N_APPROVALS)]
    kb.submit_many(docs)
    return len(docs)


def wait_until(check, what: str, timeout: float = 120) -> None:  # noqa: ANN001
    deadline = time.time() + timeout
    while time.time() < deadline:
        if check():
            return
        time.sleep(0.01)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.mark.parametrize("run", [1, 2, 3])
def test_sigkill_the_leader_mid_batch_the_standby_takes_over(
        run: int, postgres_url: str, tmp_path: Path) -> None:
    kb = open_kb(postgres_url, tmp_path / "client")
    leader = robobrain("host-a", tmp_path / "host-a", postgres_url, "worker", "--forever",
                       "--poll", "0.05")
    wait_until(lambda: (kb.builder_lease() or None) is not None, "the leader's lease")
    assert kb.builder_lease().pid == leader.pid
    standby = robobrain("host-b", tmp_path / "host-b", postgres_url, "worker", "--forever",
                        "--wait", "--poll", "0.05")
    assert standby.stderr.readline().startswith(f"waiting: pid {leader.pid} on host-a")
    total = queue(kb)  # both stand ready: now the work arrives
    late_ids: list[str] = []

    def late_client() -> None:  # an API replica accepting feeds through the fail-over
        other = open_kb(postgres_url, tmp_path / "client2")
        for i in range(N_LATE):
            late_ids.append(other.submit("feed", chain_feed("late", 5000 + i * 3, 4),
                                         source="late").id)
            time.sleep(0.005)
        other.close()

    client = threading.Thread(target=late_client)
    client.start()
    # Kill it part-way: after some documents, well before the end (mid-batch: 16 per batch).
    wait_until(lambda: kb.last_applied_order() >= 40 + 13 * run, "the leader to apply some")
    os.kill(leader.pid, signal.SIGKILL)
    leader.wait()
    killed_at = kb.last_applied_order()
    assert killed_at < total, "the leader finished before it was killed: make it bigger"
    wait_until(lambda: (lease := kb.builder_lease()) is not None and lease.pid == standby.pid,
               "the standby to take the lease", timeout=60)
    client.join()
    total += N_LATE
    wait_until(lambda: kb.counts().get("applied", 0) == total, "every document applied")
    standby.send_signal(signal.SIGTERM)
    standby.communicate(timeout=60)

    assert kb.counts() == {"applied": total}, kb.counts()
    orders = sorted(d.applied_order for d in kb.list_documents(limit=total + 1))
    assert orders == list(range(1, total + 1))
    per_doc = Counter(doc_id for _, doc_id, _ in kb.ops())
    assert max(per_doc.values()) == 1, "a document's operations were logged twice"
    assert {d.id for d in kb.list_documents(limit=total + 1)} >= set(late_ids)
    kb.close()

    settings = Settings(data_dir=tmp_path / "host-b", kb=postgres_url, starter_knowledge="none")
    engine = Engine(settings)  # the survivor's graph (its snapshot + what it replays)
    live = graph_signature(engine.store)
    assert sum(n.approvals for n in engine.store.iter_nodes()) == N_APPROVALS
    engine.rebuild()
    assert graph_signature(engine.store) == live
    engine.close()
