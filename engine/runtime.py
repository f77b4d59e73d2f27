"""The running engine: KB + graph store + builder, wired from the settings.

The memory store is durable through the KB: on open it loads the latest snapshot and
re-applies the documents applied after it (deterministic, so the graph is the same), then the
builder takes the queue from there. ``rebuild`` drops the graph and rebuilds it from the KB.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from engine.asof import ASOF_DIR, interval_snapshots, keep_interval_snapshot
from engine.builder import BuildReport, Validator
from engine.features import use_media
from engine.golden import KIND as GOLDEN_KIND
from engine.golden import apply_golden
from engine.golden_guard import Guard, Runner
from engine.inference import InferenceBuilder
from engine.inference.media_signal import media_signal_for
from engine.input_policy import configure as configure_input_policy
from engine.kb import Document
from engine.kb_protocol import open_kb
from engine.lease import loaded_position, take_builder_role
from engine.media import open_media
from engine.memory import MemoryStore
from engine.perf import gc_paused
from engine.settings import Settings
from engine.store import GraphStore

log = logging.getLogger(__name__)

SNAPSHOT_FILE = "graph.snapshot"
KB_FILE = "kb.sqlite"

Progress = Callable[[Document, int], None]


def open_store(settings: Settings) -> GraphStore:
    """The graph store named by ``settings.graph``: 'memory' or a bolt:// URL."""
    if settings.graph == "memory":
        return MemoryStore()
    if settings.graph.startswith(("bolt://", "neo4j://", "bolt+s://", "neo4j+s://")):
        from engine.bolt import BoltStore  # the scale-out backend, imported only when used

        return BoltStore.from_url(settings.graph, user=settings.graph_user,
                                  password=settings.graph_password,
                                  database=settings.graph_database)
    raise ValueError(
        f"graph store '{settings.graph}' is not known: use 'memory' or "
        "bolt://user:password@host:port/database"
    )


class Engine:
    """What every entry point (CLI, service, worker) opens."""

    def __init__(self, settings: Settings, *, store: GraphStore | None = None,
                 validators: Mapping[str, Validator] | None = None,
                 golden_runner: Runner | None = None) -> None:
        """``validators``: each document kind's schema check for the builder. The engine layer
        owns no schema (DESIGN.md: engine imports no layer above it), so the entry points
        pass ingest's (``api.runtime.open_engine``); without them the builder applies what
        the KB holds with its own checks only (edge-type registry, handlers).
        ``golden_runner``: runs a golden query's RQL (the same entry points pass it); without
        it a feed that arrives while golden queries are in force is held, unchecked."""
        self.settings = settings
        self.data_dir = Path(settings.data_dir)
        self.data_dir.mkdir(parents=True, exist_ok=True)
        configure_input_policy(max_depth=settings.input_max_depth)
        # 'sqlite' (data_dir/kb.sqlite) or a shared PostgreSQL database (ROBOBRAIN_KB)
        self.kb = open_kb(settings.kb, self.data_dir, lease_s=settings.builder_lease_s)
        self.store = store if store is not None else open_store(settings)
        # where its DeepFeature vectors are, for RQL's `similar` (engine/features.py)
        use_media(self.store, lambda: open_media(settings))
        self.builder = InferenceBuilder(
            self.kb, self.store, default_trust=settings.default_source_trust,
            wordnet_dir=settings.wordnet_dir, validators=validators,
            media_signal=media_signal_for(settings),
        )
        # Golden queries guard every feed the builder applies here (docs/golden.md).
        self.builder.handlers[GOLDEN_KIND] = apply_golden
        self.guard = Guard(self.kb, golden_runner)
        self.builder.guard = self.guard
        self._ops_since_snapshot = 0
        # The newest as-of interval snapshot (engine/asof.py): the builder keeps one every
        # asof_snapshot_every positions as it applies, so no past position is far from one.
        found = interval_snapshots(self.data_dir / ASOF_DIR)
        self._asof_top = found[-1] if found else 0
        self.loaded: dict[str, Any] = {}
        if isinstance(self.store, MemoryStore):
            with gc_paused():
                self.loaded = self._load_memory()

    @property
    def snapshot_path(self) -> Path:
        return self.data_dir / SNAPSHOT_FILE

    def close(self) -> None:
        self.store.close()
        self.guard.close()
        self.kb.close()

    # -- durability of the memory store ---------------------------------------------------
    def _load_memory(self) -> dict[str, Any]:
        t0 = time.perf_counter()
        after, source = 0, "replay"
        if self.snapshot_path.exists():
            try:
                meta = self.store.load_snapshot(self.snapshot_path)  # type: ignore[attr-defined]
                after, source = int(meta["applied_order"]), "snapshot"
            except Exception as exc:  # a bad snapshot is only a cache: replay the KB instead
                log.warning("ignoring snapshot %s (%s); replaying the KB", self.snapshot_path, exc)
                self.store.clear()
        replayed = 0
        for doc in self.kb.applied(after):
            self.builder.apply(doc)
            replayed += 1
        return {"from": source, "snapshot_order": after, "replayed": replayed,
                "seconds": time.perf_counter() - t0}

    def reload(self) -> None:
        """Drop the memory graph and load it again (snapshot, then the KB). Why: a process
        that lost the builder lease in the middle of a document holds an application the KB
        never recorded; the KB is the truth. No-op on a shared (Bolt) store."""
        if not isinstance(self.store, MemoryStore):
            return
        self.store.clear()
        self.builder.reset()
        self.guard.forget()
        with gc_paused():
            self.loaded = self._load_memory()

    def save_snapshot(self) -> None:
        """Write the memory graph with the KB position it reflects (no-op on other stores)."""
        if isinstance(self.store, MemoryStore):
            # A name of this process and thread first, then one atomic rename: two writers
            # never share a temp file (a shared 'graph.tmp' once vanished under the other).
            mine = self.snapshot_path.with_name(
                f"{SNAPSHOT_FILE}.{os.getpid()}-{threading.get_ident()}.part")
            # The builder's graph has all that is applied; another process's graph has what
            # it loaded (a snapshot claiming more would skip documents on the next load).
            order = (self.kb.last_applied_order() if self.kb.holds_builder
                     else loaded_position(self))
            meta: dict[str, Any] = {"applied_order": order}
            if order:  # names the document it was written after (as-of checks it)
                meta["doc_id"] = next((d.id for d in self.kb.applied(order - 1, batch=1)), None)
            with gc_paused():
                self.store.save_snapshot(mine, meta)
            mine.replace(self.snapshot_path)
            self._ops_since_snapshot = 0
            if self.kb.holds_builder and self._asof_due(order):
                keep_interval_snapshot(self.snapshot_path, self.data_dir / ASOF_DIR, order)
                self._asof_top = order

    def _asof_due(self, order: int) -> bool:
        """Whether the graph at ``order`` starts a new as-of interval (docs/asof.md)."""
        every = self.settings.asof_snapshot_every
        return order > 0 and order // every > self._asof_top // every

    # -- building -------------------------------------------------------------------------
    def drain(self, *, max_docs: int | None = None, progress: Progress | None = None,
              snapshot_when_idle: bool = True) -> BuildReport:
        """Apply the queued documents; snapshot the memory graph when enough has changed, and
        (unless ``snapshot_when_idle`` is off, as for a polling worker) when the queue is empty.
        Takes the KB's builder lease first (``BuilderBusy`` if another process builds) and
        catches the graph up with what the previous builder applied."""
        if not self.kb.holds_builder:
            take_builder_role(self)

        position = self.kb.last_applied_order()  # the builder's own: it holds the lease

        def applied(doc: Document, n_ops: int) -> None:
            nonlocal position
            position += 1
            self._ops_since_snapshot += n_ops
            due = (self._ops_since_snapshot >= self.settings.snapshot_every_ops  # crash replay
                   or (isinstance(self.store, MemoryStore)  # as-of replays (docs/asof.md)
                       and self._asof_due(position)))
            if due and not self.guard.pending:  # (a checked batch is recorded in full first)
                self.save_snapshot()
            if progress is not None:
                progress(doc, n_ops)

        with gc_paused():
            report = self.builder.run(
                batch=self.settings.builder_batch, max_docs=max_docs, on_applied=applied
            )
        if snapshot_when_idle and self._ops_since_snapshot and self.kb.queue_length() == 0:
            self.save_snapshot()
        return report

    def rebuild(self, *, progress: Progress | None = None) -> int:
        """Drop the graph and re-apply every applied document in order; rewrites the ops log.
        Returns the number of operations. Takes the builder lease first: while another
        process builds, ``BuilderBusy`` leaves this graph and the ops log as they are."""
        if not self.kb.holds_builder:
            take_builder_role(self)
        self.store.clear()
        self.builder.reset()
        self.guard.forget()

        def ops_by_doc():
            for doc in self.kb.applied(0):
                ops = self.builder.apply(doc)
                if progress is not None:
                    progress(doc, len(ops))
                yield doc.id, ops

        with gc_paused():
            n = self.kb.rewrite_ops(ops_by_doc())
            self.save_snapshot()
        return n
