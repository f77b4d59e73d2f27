"""As-of graphs: the graph as it stood at a KB position (or a time), rebuilt from the KB.

Why: the KB is an append-only, ordered log, so what a robot was told last week can be asked
again: a program answered *as of* position ``p`` sees exactly the documents applied up to
``p`` (``docs/asof.md``).

Cost, by design: a past graph is built in a fresh memory store from the nearest *interval
snapshot* at or below ``p`` (one is written every ``asof_snapshot_every`` positions, the
first time a replay passes that position) plus the replay of at most
``asof_snapshot_every`` documents; the last ``asof_cache_size`` graphs built are kept (an
LRU), so repeated questions about one moment cost a dictionary lookup. Old positions are
bounded the same way as recent ones: one snapshot load plus a bounded replay.

Replays never write the KB: the builder reads it through :class:`PastKB`, a read-only view
whose trust table is the one in force at the starting position.
"""

from __future__ import annotations

import logging
import os
import shutil
import threading
from collections import OrderedDict
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from engine.inference import InferenceBuilder
from engine.inference.media_signal import media_signal_for
from engine.kb import KB
from engine.memory import MemoryStore
from engine.perf import gc_paused
from engine.settings import Settings

log = logging.getLogger(__name__)

__all__ = ["AsOf", "AsOfError", "PastGraphs", "PastKB", "for_settings", "interval_snapshots",
           "keep_interval_snapshot", "parse_as_of", "resolve", "trust_at"]

ASOF_DIR = "asof"  # under the data dir: the interval snapshots
MAX_TEXT = 64  # the longest as-of text read (an ISO 8601 time is at most 32 characters)
EXAMPLE = "an integer KB position such as 1234, or an ISO 8601 time such as 2026-12-01T00:00Z"


class AsOfError(ValueError):
    """An as-of request that cannot be answered (bad value, position past the KB's end)."""


@dataclass(frozen=True, slots=True)
class AsOf:
    """Which KB position an answer reflects, when it was reached, and what was asked."""

    position: int
    time: float | None  # when the document at ``position`` was applied (None: position 0)
    requested: int | str | None = None

    def to_dict(self) -> dict[str, Any]:
        """The ``as_of`` member of an answer."""
        return {"position": self.position, "time": iso_time(self.time),
                "requested": self.requested}


def iso_time(t: float | None) -> str | None:
    """``t`` (epoch seconds) as ISO 8601 UTC, None for None."""
    if t is None:
        return None
    return datetime.fromtimestamp(t, UTC).isoformat().replace("+00:00", "Z")


def parse_as_of(value: int | str) -> int | float:
    """A KB position (int) or a time (epoch seconds, float) from what a caller wrote.

    ``1234`` and ``"1234"`` are positions; ``"2026-12-01T00:00Z"`` (any ISO 8601 time; no
    zone means UTC) is a time. Anything else raises :class:`AsOfError` saying what to write.
    """
    if isinstance(value, bool) or not isinstance(value, int | str):
        raise AsOfError(f"as_of {value!r} is not {EXAMPLE}")
    if isinstance(value, str) and len(value) > MAX_TEXT:
        raise AsOfError(f"as_of is {len(value)} characters long, not {EXAMPLE}")
    if isinstance(value, int):
        if value < 0:
            raise AsOfError(f"as_of position {value} is negative: give {EXAMPLE}")
        return value
    text = value.strip()
    if text.isdigit():
        return int(text)
    try:
        when = datetime.fromisoformat(text)
    except ValueError:
        raise AsOfError(f"as_of {value!r} is not {EXAMPLE}") from None
    if when.tzinfo is None:
        when = when.replace(tzinfo=UTC)
    return float(when.timestamp())


def resolve(kb: KB, value: int | str) -> AsOf:
    """The KB position ``value`` names (see :func:`parse_as_of`): a time maps to the last
    document applied by then. A position past the KB's last one is refused (it has not
    happened yet); a time in the future is the present."""
    parsed = parse_as_of(value)
    last = kb.last_applied_order()
    if isinstance(parsed, float):
        # a written time is exact to the microsecond: what happened within it is included
        position = kb.position_at(parsed + 1e-6)
    else:
        position = parsed
        if position > last:
            raise AsOfError(f"as_of position {position} is past the KB's last position "
                            f"{last}: ask for {last} or less, or leave as_of out for the "
                            "live graph")
    return AsOf(position, kb.applied_at(position) if position else None, value)


def trust_at(kb: KB, position: int) -> dict[str, float]:
    """The source-trust table in force at ``position``: the table's entries that no trust
    document set, then every trust document applied up to ``position``, in order."""
    docs = sorted((d for d in kb.list_documents(kind="trust", limit=10**9)
                   if d.applied_order is not None), key=lambda d: d.applied_order or 0)
    by_doc = {d.body.get("source") for d in docs}
    table = {s: t for s, t in kb.trust().items() if s not in by_doc}
    for d in docs:
        if (d.applied_order or 0) <= position:
            table[str(d.body["source"])] = float(d.body["trust"])
    return table


class PastKB:
    """A read-only view of a KB for a replay that starts at some position: reads go to the
    KB, the trust table is the one of that position, and nothing is ever written."""

    _READS = frozenset({"sources_of", "list_documents", "ops", "get", "applied", "path",
                        "last_applied_order", "applied_at", "position_at", "get_meta"})

    def __init__(self, kb: KB, trust: dict[str, float]) -> None:
        self._kb = kb
        self._trust = dict(trust)

    def trust(self) -> dict[str, float]:
        return dict(self._trust)

    def set_trust(self, source: str, trust: float) -> None:
        """Ignored: a replayed trust document changes the replay's builder only (the KB's
        table is the present's)."""

    def __getattr__(self, name: str) -> Any:
        if name in PastKB._READS:
            return getattr(self._kb, name)
        raise AttributeError(f"an as-of view of the KB only reads; '{name}' is not one of "
                             f"its reads ({', '.join(sorted(PastKB._READS))})")


class PastGraphs:
    """Past graphs of one KB: interval snapshots on disk, an LRU of built graphs in memory.

    ``every``: a snapshot every this many positions; ``cache_size``: graphs kept built;
    ``live_snapshot``: the data dir's own graph snapshot (engine.runtime), a starting point
    for the positions at and after its own, so recent positions are cheap even before any
    interval snapshot exists. Thread-safe (one graph is built at a time); the graphs it
    returns are shared: read them.
    """

    def __init__(self, kb: KB, directory: Path, *, every: int = 500, cache_size: int = 2,
                 default_trust: float = 0.6, wordnet_dir: Path | str | None = None,
                 live_snapshot: Path | None = None) -> None:
        if every < 1 or cache_size < 0:
            raise ValueError(f"every must be >= 1 and cache_size >= 0, got {every}, "
                             f"{cache_size}")
        self.kb = kb
        self.directory = Path(directory)
        self.every = every
        self.cache_size = cache_size
        self.default_trust = default_trust
        self.wordnet_dir = wordnet_dir
        self.media_signal: Any = None  # the live builder's (for_settings): the same decisions
        self._lock = threading.Lock()
        self._cache: OrderedDict[int, MemoryStore] = OrderedDict()
        self.live_snapshot = Path(live_snapshot) if live_snapshot is not None else None
        self._live_seen: tuple[int, int] | None = None  # (mtime_ns, position) of the last look
        self.stats = {"hits": 0, "built": 0, "replayed": 0, "snapshots_written": 0,
                      "from_live": 0}

    # -- snapshots on disk --------------------------------------------------------------------
    def _path(self, position: int) -> Path:
        return self.directory / f"{position:012d}.snapshot"

    def snapshots(self) -> list[int]:
        """Positions that have an interval snapshot, ascending."""
        return interval_snapshots(self.directory)

    def _doc_at(self, position: int) -> str | None:
        for doc in self.kb.applied(position - 1, batch=1):
            return doc.id if doc.applied_order == position else None
        return None

    def _load(self, store: MemoryStore, position: int) -> bool:
        """Load the snapshot at ``position`` if it belongs to this KB (the document at that
        position is the one it was written after); a stale or broken one is removed."""
        path = self._path(position)
        try:
            meta = store.load_snapshot(path)
            if meta.get("applied_order") != position or meta.get("doc_id") != \
                    self._doc_at(position):
                raise ValueError("written for another KB")
            return True
        except Exception as exc:  # a snapshot is only a cache: replay further instead
            log.warning("ignoring as-of snapshot %s (%s)", path, exc)
            store.clear()
            path.unlink(missing_ok=True)
            return False

    def _save(self, store: MemoryStore, position: int, doc_id: str) -> None:
        self.directory.mkdir(parents=True, exist_ok=True)
        part = self._path(position).with_name(
            f"{position:012d}.{os.getpid()}-{threading.get_ident()}.part")
        store.save_snapshot(part, {"applied_order": position, "doc_id": doc_id})
        part.replace(self._path(position))
        self.stats["snapshots_written"] += 1

    # -- building ---------------------------------------------------------------------------
    def graph(self, position: int) -> MemoryStore:
        """The graph as it stood at ``position`` (0: empty). O(1) for a cached position;
        else one snapshot load plus the replay of at most ``every`` documents (more only the
        first time a stretch of the KB is replayed, writing its snapshots on the way)."""
        if position < 0 or position > self.kb.last_applied_order():
            raise AsOfError(f"no KB position {position}: positions run from 0 to "
                            f"{self.kb.last_applied_order()}")
        with self._lock:
            hit = self._cache.get(position)
            if hit is not None:
                self._cache.move_to_end(position)
                self.stats["hits"] += 1
                return hit
            with gc_paused():
                store = self._build(position)
            self.stats["built"] += 1
            if self.cache_size:
                self._cache[position] = store
                while len(self._cache) > self.cache_size:
                    self._cache.popitem(last=False)
            return store

    def _from_live(self, store: MemoryStore, position: int, floor: int) -> int:
        """Load the live graph snapshot into ``store`` if its position is in
        ``(floor, position]`` (its position is remembered per file version, so a snapshot
        of no use is not loaded again); returns that position, or 0."""
        path = self.live_snapshot
        if path is None:
            return 0
        try:
            version = path.stat().st_mtime_ns
        except OSError:
            return 0
        seen = self._live_seen
        if seen is not None and seen[0] == version and not floor < seen[1] <= position:
            return 0
        try:
            order = int(store.load_snapshot(path)["applied_order"])
        except Exception as exc:  # only a cache: the interval snapshots and the KB remain
            log.info("not starting from %s (%s)", path, exc)
            store.clear()
            return 0
        self._live_seen = (version, order)
        if floor < order <= position:
            self.stats["from_live"] += 1
            return order
        store.clear()
        return 0

    def _build(self, position: int) -> MemoryStore:
        store = MemoryStore()
        below = [s for s in self.snapshots() if s <= position]
        start = self._from_live(store, position, below[-1] if below else 0)
        if not start:
            for s in reversed(below):
                if self._load(store, s):
                    start = s
                    break
        if start == position:
            return store
        builder = InferenceBuilder(PastKB(self.kb, trust_at(self.kb, start)), store,
                                   default_trust=self.default_trust,
                                   media_signal=self.media_signal,
                                   **({"wordnet_dir": self.wordnet_dir}
                                      if self.wordnet_dir is not None else {}))
        for doc in self.kb.applied(start):
            order = doc.applied_order or 0
            if order > position:
                break
            builder.apply(doc)
            self.stats["replayed"] += 1
            if order % self.every == 0 and not self._path(order).exists():
                self._save(store, order, doc.id)
        return store

    def prepare(self, up_to: int | None = None) -> int:
        """Write every missing interval snapshot up to ``up_to`` (default: the KB's end), so
        that no later as-of question replays more than ``every`` documents; returns how many
        were written."""
        last = self.kb.last_applied_order() if up_to is None else up_to
        before = self.stats["snapshots_written"]
        top = (last // self.every) * self.every
        if top and not self._path(top).exists():
            with self._lock, gc_paused():
                self._build(top)
        return self.stats["snapshots_written"] - before


def interval_snapshots(directory: Path) -> list[int]:
    """Positions that have an interval snapshot in ``directory``, ascending."""
    if not directory.is_dir():
        return []
    return sorted(int(p.stem) for p in directory.glob("*.snapshot") if p.stem.isdigit())


def keep_interval_snapshot(snapshot: Path, directory: Path, position: int) -> None:
    """Keep the live graph's snapshot (just written at ``position``, naming its document)
    as the interval snapshot of ``position``. Why: the builder passes every position once, so
    it can leave the as-of snapshots behind as it goes and no question about the past ever
    replays more than an interval. A hard link costs nothing; a copy where links fail."""
    directory.mkdir(parents=True, exist_ok=True)
    target = directory / f"{position:012d}.snapshot"
    part = target.with_name(f"{position:012d}.{os.getpid()}-{threading.get_ident()}.part")
    try:
        os.link(snapshot, part)
    except OSError:
        shutil.copyfile(snapshot, part)
    part.replace(target)


def for_settings(kb: KB, settings: Settings, *, live_snapshot: Path | None = None
                 ) -> PastGraphs:
    """The past graphs of a data dir, sized by its settings (``asof_snapshot_every``,
    ``asof_cache_size``); snapshots in ``data_dir/asof``; ``live_snapshot``: the data dir's
    graph snapshot (``Engine.snapshot_path``)."""
    graphs = PastGraphs(kb, Path(settings.data_dir) / ASOF_DIR,
                        every=settings.asof_snapshot_every, cache_size=settings.asof_cache_size,
                        default_trust=settings.default_source_trust,
                        wordnet_dir=settings.wordnet_dir, live_snapshot=live_snapshot)
    graphs.media_signal = media_signal_for(settings)
    return graphs
