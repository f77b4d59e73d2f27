"""The state one API process holds: the engine, a readers-writer lock around its graph, the
search index, the saved-definitions library, and the thread that keeps the graph current.

Why a sync thread: the memory store lives in each process, the KB is shared. One process
(the holder of the KB's builder lease, ``engine.lease``, unless ``builder_mode`` is
'external') applies the queue; every process replays, from the KB, the documents applied by others. The
builder is deterministic, so every process holds the same graph. Feedback and edit requests
wait (``apply_wait_s``) until their document is applied here, so the answer shows the result.
"""

from __future__ import annotations

import gc
import logging
import os
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from engine.builder import BuildError
from engine.kb import Document, Submitted
from engine.lease import LeaseLost, loaded_position
from engine.oplog import OpRecord
from engine.runtime import Engine
from engine.settings import Settings

log = logging.getLogger("robobrain.api")

OpsListener = Callable[[list[OpRecord]], None]


FREEZE_MIN_NODES = 20_000  # below this a full collection is cheap: leave the heap alone


def _freeze_heap() -> None:
    """Move the loaded graph out of the cyclic collector's sight (gc.freeze): its millions of
    long-lived objects would otherwise be traversed by every full collection, which shows up
    as 100 ms pauses in request latency."""
    gc.collect()
    gc.freeze()


class RWLock:
    """Many readers or one writer, phase-fair: a waiting writer blocks new readers (writers
    are not starved), and when a writer lets go, the readers that were waiting go in before
    the next writer (readers are not starved by a builder that takes the lock again right
    after each batch)."""

    def __init__(self) -> None:
        self._cond = threading.Condition(threading.Lock())
        self._readers = 0
        self._writer: int | None = None
        self._writer_depth = 0
        self._waiting_writers = 0
        self._waiting_readers = 0
        self._admitted = 0  # readers let in by the last writer's release, not yet in

    def acquire_read(self, blocking: bool = True) -> bool:
        me = threading.get_ident()
        with self._cond:
            if self._writer == me:  # a writer may read what it writes
                self._writer_depth += 1
                return True
            if self._writer is None and not self._waiting_writers:
                self._readers += 1
                return True
            if not blocking:
                return False
            self._waiting_readers += 1
            try:
                while self._writer is not None or (self._waiting_writers and
                                                   not self._admitted):
                    self._cond.wait()
            finally:
                self._waiting_readers -= 1
            if self._admitted:
                self._admitted -= 1
            self._readers += 1
            return True

    def release_read(self) -> None:
        with self._cond:
            if self._writer == threading.get_ident():
                self._writer_depth -= 1
                return
            self._readers -= 1
            if self._readers == 0:
                self._cond.notify_all()

    def acquire_write(self) -> None:
        me = threading.get_ident()
        with self._cond:
            if self._writer == me:
                self._writer_depth += 1
                return
            self._waiting_writers += 1
            while self._writer is not None or self._readers or self._admitted:
                self._cond.wait()
            self._waiting_writers -= 1
            self._writer, self._writer_depth = me, 1

    def release_write(self) -> None:
        with self._cond:
            self._writer_depth -= 1
            if self._writer_depth == 0:
                self._writer = None
                self._admitted = self._waiting_readers  # their turn before the next writer
                self._cond.notify_all()

    @contextmanager
    def read(self) -> Iterator[None]:
        self.acquire_read()
        try:
            yield
        finally:
            self.release_read()

    @contextmanager
    def write(self) -> Iterator[None]:
        self.acquire_write()
        try:
            yield
        finally:
            self.release_write()


@dataclass(frozen=True, slots=True)
class Outcome:
    """Where a submitted document stands after the request waited for it."""

    id: str
    created: bool
    status: str  # queued | applied | rejected
    reason: str | None


class Service:
    """Everything the routers reach through ``get_service``; one per app."""

    def __init__(self, settings: Settings, engine: Engine, *, owns_engine: bool) -> None:
        self.settings = settings
        self.engine = engine
        self.owns_engine = owns_engine
        self.lock = RWLock()
        self.version = 0  # bumped whenever this process's graph changes
        self.started_at = time.time()
        self.ready = False
        # ``position``: the KB applied order this process's graph reflects. An engine opened
        # for the service, or handed over by a caller that is not the builder (serve beside a
        # worker), reflects exactly what its load and catch-ups replayed (applied orders are
        # contiguous); one handed over by the builder (tests, serve) is current.
        loaded = engine.loaded or {}
        self._local_graph = bool(loaded)  # a memory store: this process holds its own graph
        if loaded and (owns_engine or not engine.kb.holds_builder):
            self.position = loaded_position(engine)
        else:
            self.position = engine.kb.last_applied_order()
        self._self_applied: set[str] = set()
        self._listeners: list[OpsListener] = []
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._sync_mutex = threading.Lock()
        # Snapshots are a cache of the KB (a restart replays what came after): written after
        # snapshot_every_ops operations and on shutdown, never per small write, which would
        # cost seconds on WordNet.
        self._ops_since_snapshot = 0
        self._media: Any = None
        self.last_error: str | None = None
        self.cache: dict[str, Any] = {}  # per-version caches of the routers (e.g. /stats)
        self._chunk = min(8, settings.builder_batch)  # documents per builder call (adaptive)
        self.status: dict[str, Any] = {"nodes": 0, "edges": 0, "queued": 0, "builder": False}
        from api.definitions import DefinitionLibrary
        from api.search import SearchIndex

        self.search = SearchIndex()
        self.definitions = DefinitionLibrary(engine.kb)  # in the KB's database
        self.add_listener(self.search.apply_ops_for(engine.store))
        from api.rql_lane import SlowLane

        # long RQL programs run in a separate process once one shows up (api/rql_lane.py)
        self.lane = SlowLane(settings) if settings.rql_slow_lane else None

    # -- lifecycle ------------------------------------------------------------------------
    def start(self, *, background: bool = True) -> None:
        """Index the graph, then keep it current (in a daemon thread unless told not to)."""
        with self.lock.write():
            self.search.rebuild(self.engine.store)
        self.definitions.refresh()
        self.sync_once()
        self.refresh_status()
        if self.engine.store.count_nodes() >= FREEZE_MIN_NODES:
            _freeze_heap()
        if background:
            self._thread = threading.Thread(target=self._run, name="robobrain-sync", daemon=True)
            self._thread.start()
        self.ready = True

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=30)
        if self.lane is not None:
            self.lane.close()
        if self.engine.kb.holds_builder:
            if self._ops_since_snapshot:
                try:
                    self.snapshot()
                except Exception:  # the KB has it all; the next start replays
                    log.exception("snapshot at shutdown failed")
            self.engine.kb.release_builder()
        self.definitions.close()
        if self.owns_engine:
            self.engine.close()

    def add_listener(self, listener: OpsListener) -> None:
        """Called (under the write lock) with the operations of every document applied here."""
        self._listeners.append(listener)

    @property
    def media(self) -> Any:
        if self._media is None:
            from engine.media import open_media

            self._media = open_media(self.settings)
        return self._media

    # -- the builder role ------------------------------------------------------------------
    @property
    def is_builder(self) -> bool:
        if self.settings.builder_mode == "external":
            return False
        kb = self.engine.kb
        if kb.holds_builder:
            return True  # its heartbeat renews it; the KB's fence checks every write
        held = kb.builder_lease()
        if held is not None and not held.mine:
            return False  # a read, not a write transaction, on every sync of a follower
        if not kb.acquire_builder().mine:
            return False
        log.info("process %d applies the queue (builder)", os.getpid())
        return True

    def notify(self) -> None:
        """Something was queued: wake the sync thread."""
        self._wake.set()

    def _run(self) -> None:
        while not self._stop.is_set():
            self._wake.wait(self.settings.sync_interval_s)
            self._wake.clear()
            if self._stop.is_set():
                break
            try:
                self.sync_once()
                self.definitions.refresh()
                self.refresh_status()
                self.last_error = None
            except Exception as exc:  # keep serving; the next round retries
                self.last_error = f"{type(exc).__name__}: {exc}"
                log.exception("sync failed")
                time.sleep(1.0)

    def sync_once(self, *, until_done: str | None = None, deadline: float | None = None
                  ) -> None:
        """Replay what others applied, then (as the builder) apply the queue in batches,
        releasing the write lock between batches so reads go on."""
        kb = self.engine.kb
        with self._sync_mutex:
            # The lease first, then the replay: whatever the previous builder applied is
            # replayed here before this process applies anything.
            builder = self.is_builder
            if kb.last_applied_order() > self.position:  # others applied: replay it here
                with self.lock.write():
                    self._follow()
            if not builder or not kb.queue_length():
                return  # nothing to do: do not hold up readers for the write lock
            while True:
                try:
                    with self.lock.write():
                        done = self._apply_batch()
                        self._follow()
                except LeaseLost as exc:  # frozen past the lease: another process builds now
                    log.warning("%s; reloading the graph from the KB", exc)
                    self._reload()
                    return
                if not done:
                    break
                if self._ops_since_snapshot >= self.settings.snapshot_every_ops:
                    self.snapshot()
                if until_done is not None:
                    doc = self.engine.kb.get(until_done)
                    if doc is None or doc.status != "queued":
                        break
                if deadline is not None and time.monotonic() >= deadline:
                    break  # the rest waits for the sync thread

    def _apply_batch(self) -> int:
        """Apply queued documents for about ``builder_batch_max_s`` (at most
        ``builder_batch``), in chunks sized by how long the last ones took; the count done.
        Called under the write lock, which readers get between two batches."""
        settings = self.settings
        limit = settings.builder_batch
        deadline = time.monotonic() + settings.builder_batch_max_s
        chunk = self._chunk
        done = 0
        while done < limit:
            t0 = time.monotonic()
            report = self.engine.builder.run(batch=chunk, max_docs=chunk,
                                             on_applied=self._applied_here)
            n = report.applied + report.rejected + report.held
            if n == 0:
                break
            done += n
            now = time.monotonic()
            per_doc = max((now - t0) / n, 1e-6)
            # the next batch starts with what fits in one batch time at this pace
            self._chunk = max(1, min(limit, int(settings.builder_batch_max_s / per_doc)))
            fits = int((deadline - now) / per_doc)
            if fits < 1:
                break
            chunk = min(fits, limit - done)
        return done

    def refresh_status(self) -> None:
        """Take what /readyz reports (counts, queue, builder role) here, off the event loop,
        so the probe itself never waits for the graph's lock, the KB or a build."""
        store = self.engine.store
        with self.lock.read():
            nodes, edges = store.count_nodes(), store.count_edges()
        self.status = {"nodes": nodes, "edges": edges,
                       "queued": self.engine.kb.queue_length(), "builder": self.is_builder}

    def _reload(self) -> None:
        """The graph again from the KB alone (a lost lease left an application the KB never
        recorded in it); then follow from there."""
        with self.lock.write():
            gc.unfreeze()
            self.engine.reload()
            self.position = (loaded_position(self.engine) if self._local_graph
                             else self.engine.kb.last_applied_order())
            self._self_applied.clear()
            self.search.rebuild(self.engine.store)
            self.version += 1

    def snapshot(self) -> None:
        """Write the memory graph's snapshot (readers go on; writers wait)."""
        with self.lock.read():
            self.engine.save_snapshot()
            self._ops_since_snapshot = 0

    def _applied_here(self, doc: Document, n_ops: int) -> None:
        self._ops_since_snapshot += n_ops
        self._self_applied.add(doc.id)
        if n_ops:
            ops = [op for _, _, batch in self.engine.kb.ops(doc_id=doc.id) for op in batch]
            self._changed(ops)

    def _follow(self) -> None:
        for doc in self.engine.kb.applied(self.position):
            if doc.id in self._self_applied:
                self._self_applied.discard(doc.id)
            elif not self._local_graph:  # a shared store (Bolt): already applied there
                ops = [op for _, _, batch in self.engine.kb.ops(doc_id=doc.id) for op in batch]
                if ops:
                    self._changed(ops)
            else:
                try:
                    ops = self.engine.builder.apply(doc)
                except BuildError as exc:  # deterministic builder: should not happen
                    log.error("replaying %s failed: %s", doc.id, exc)
                    ops = []
                if ops:
                    self._changed(ops)
            self.position = max(self.position, doc.applied_order or 0)

    def _changed(self, ops: list[OpRecord]) -> None:
        self.version += 1
        for listener in self._listeners:
            listener(ops)

    def rebuild(self) -> int:
        """Drop and rebuild the graph from the KB (admin)."""
        with self._sync_mutex, self.lock.write():
            gc.unfreeze()  # the old graph becomes garbage: let the collector see it
            n = self.engine.rebuild()
            self.search.rebuild(self.engine.store)
            self.version += 1
        self.refresh_status()
        if self.engine.store.count_nodes() >= FREEZE_MIN_NODES:
            _freeze_heap()
        return n

    # -- writes that show their result -----------------------------------------------------
    def submit_and_wait(self, kind: str, body: dict[str, Any], *, source: str,
                        meta: dict[str, Any] | None = None) -> Outcome:
        """Store a document in the KB, then wait (bounded) until it is applied here."""
        sub: Submitted = self.engine.kb.submit(kind, body, source=source, meta=meta)
        return self.wait_applied(sub.id, created=sub.created)

    def wait_applied(self, doc_id: str, *, created: bool = True,
                     timeout: float | None = None) -> Outcome:
        deadline = time.monotonic() + (self.settings.apply_wait_s if timeout is None
                                       else timeout)
        while True:
            doc = self.engine.kb.get(doc_id)
            assert doc is not None
            if doc.status == "queued" and self.is_builder:
                self.sync_once(until_done=doc_id, deadline=deadline)
                doc = self.engine.kb.get(doc_id)
                assert doc is not None
            if doc.status == "applied" and (doc.applied_order or 0) > self.position:
                self.sync_once()
            done = doc.status in ("rejected", "held") or (
                doc.status == "applied" and (doc.applied_order or 0) <= self.position)
            if done or time.monotonic() >= deadline:
                self.refresh_status()
                return Outcome(doc.id, created, doc.status, doc.reason)
            self.notify()
            time.sleep(0.02)
