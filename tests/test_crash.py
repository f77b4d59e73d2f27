"""Killing the worker with SIGKILL in the middle of an ingest loses no feed and duplicates no
edge: a real subprocess, killed for real, then restarted."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from itertools import pairwise
from pathlib import Path

from fixtures_core import chain_feed

from engine.kb import KB
from engine.oplog import EdgeOp
from engine.runtime import Engine
from engine.settings import Settings
from engine.store import graph_signature

N_FEEDS = 300
WIDTH = 120


def robobrain(data_dir: Path, *args: str, **env: str) -> subprocess.Popen:
    exe = Path(sys.executable).with_name("robobrain")
    return subprocess.Popen(
        [str(exe), "--data-dir", str(data_dir), *args],
        env={**os.environ, **env}, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )


def test_sigkill_mid_ingest_loses_nothing(tmp_path: Path):
    data = tmp_path / "data"
    feeds = tmp_path / "feeds.jsonl"
    feeds.write_text("\n".join(json.dumps(chain_feed(f"src{i % 7}", i * 50, WIDTH))
                               for i in range(N_FEEDS)))
    queued = robobrain(data, "ingest", str(feeds), "--no-apply")
    assert queued.wait(120) == 0, queued.stderr.read().decode()

    kb = KB(data / "kb.sqlite")
    assert kb.queue_length() == N_FEEDS
    # Snapshots every few feeds, so the restart exercises snapshot + replay + queue.
    worker = robobrain(data, "worker", ROBOBRAIN_SNAPSHOT_EVERY_OPS="2000")
    deadline = time.time() + 120
    while kb.counts().get("applied", 0) < N_FEEDS // 4 and time.time() < deadline:
        time.sleep(0.01)
    worker.send_signal(signal.SIGKILL)
    worker.wait(30)
    applied_at_kill = kb.counts().get("applied", 0)
    assert 0 < applied_at_kill < N_FEEDS, "the kill must land mid-ingest"

    restarted = robobrain(data, "worker")
    assert restarted.wait(300) == 0, restarted.stderr.read().decode()
    assert kb.counts() == {"applied": N_FEEDS} and kb.queue_length() == 0

    # No duplicated edge: every edge was added exactly once in the operations log.
    added = Counter(op.key for _, _, ops in kb.ops() for op in ops
                    if isinstance(op, EdgeOp) and op.kind == "+e")
    assert added and max(added.values()) == 1
    kb.close()

    # The graph a fresh process loads equals one rebuilt from the KB alone.
    engine = Engine(Settings(data_dir=data))
    expected_edges = len({(a, b) for i in range(N_FEEDS)
                          for a, b in pairwise(range(i * 50, i * 50 + WIDTH))})
    assert engine.store.count_edges() == expected_edges
    live = graph_signature(engine.store)
    engine.rebuild()
    assert graph_signature(engine.store) == live
    engine.close()
