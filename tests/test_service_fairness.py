"""Readers are not starved by the builder (issue 16, section 2): the graph's read-write lock
lets waiting readers in between two writer turns, and the builder holds it for about
``builder_batch_max_s`` per batch, however long the queue (30,000 queued feeds once kept a
one-hop query waiting 8.3 s)."""

from __future__ import annotations

import threading
import time
from pathlib import Path

from api.service import RWLock, Service
from engine.runtime import Engine
from engine.settings import Settings
from ingest.parser import submit_feeds


def test_a_writer_that_takes_the_lock_again_lets_waiting_readers_in() -> None:
    lock = RWLock()
    stop = threading.Event()
    turns = [0]

    def builder() -> None:  # as the sync thread does: batch after batch, no pause (3 s)
        end = time.monotonic() + 3.0
        while not stop.is_set() and time.monotonic() < end:
            with lock.write():
                turns[0] += 1
                time.sleep(0.01)

    t = threading.Thread(target=builder)
    t.start()
    try:
        while not turns[0]:
            time.sleep(0.001)
        waits = []
        for _ in range(5):
            t0 = time.perf_counter()
            with lock.read():
                waits.append(time.perf_counter() - t0)
    finally:
        stop.set()
        t.join()
    assert max(waits) < 0.3, waits
    # and a waiting writer still blocks new readers (writers are not starved either)
    lock2 = RWLock()
    lock2.acquire_read()
    got = threading.Event()
    w = threading.Thread(target=lambda: (lock2.acquire_write(), got.set(), lock2.release_write()))
    w.start()
    time.sleep(0.05)
    assert not lock2.acquire_read(blocking=False)
    lock2.release_read()
    w.join(5)
    assert got.is_set()


def test_readers_get_in_while_the_builder_drains_a_long_queue(tmp_path: Path) -> None:
    settings = Settings(data_dir=tmp_path / "q", starter_knowledge="none",
                        builder_batch=64, builder_batch_max_s=0.02)
    engine = Engine(settings)
    feeds = [{"source": f"s{i % 7}", "nodes": [{"handle": f"n{i}", "name": f"n {i}"},
                                                {"handle": f"n{i // 2}"}],
              "edges": [{"src": f"n{i}", "type": "IsTypeOf", "dst": f"n{i // 2}"}]}
             for i in range(1, 6000)]  # a drain of about 1 s here: long enough to compete with
    submit_feeds(engine.kb, feeds)
    service = Service(settings, engine, owns_engine=False)
    try:
        drain = threading.Thread(target=service.sync_once)
        t_start = time.perf_counter()
        drain.start()
        waits = []
        while drain.is_alive():
            t0 = time.perf_counter()
            with service.lock.read():
                waits.append(time.perf_counter() - t0)
                engine.store.count_nodes()
            time.sleep(0.005)
        drain.join()
        drain_s = time.perf_counter() - t_start
        assert engine.kb.queue_length() == 0 and engine.store.count_nodes() == 6000
    finally:
        service.stop()
        engine.close()
    assert drain_s > 0.5, "the drain should have taken long enough to compete with"
    assert len(waits) >= 5 and max(waits) < 0.5, (drain_s, max(waits), len(waits))
