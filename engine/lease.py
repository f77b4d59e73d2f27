"""The builder lease: exactly one process applies a KB's queue at a time.

Why a lease in the KB and not a lock file: the KB is what every builder shares, so the lock
lives with the data it protects (a PostgreSQL KB holds the same row), and it is checked in
the very transaction that marks a document applied (a fencing check), so a process that lost
the lease can never record an application. The row names its holder (a per-KB-object id, the
host and the pid) and expires unless renewed; a heartbeat thread renews it. A crashed
holder's lease is free at once on its own host (its pid is gone) and after ``ttl_s``
elsewhere.

These functions run inside the caller's transaction (``BEGIN IMMEDIATE``), so taking the
lease is atomic: of two processes that try at once, one gets it. A PostgreSQL KB (the
scale-out issue) keeps the same row and the same three operations (``acquire``, ``fence``,
``release``) in its own transactions, reading the row ``FOR UPDATE``; the KB protocol's
methods are ``acquire_builder``, ``release_builder``, ``builder_lease`` and the fence inside
``mark_applied`` / ``mark_rejected`` / ``rewrite_ops``.
"""

from __future__ import annotations

import os
import socket
import sqlite3
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from engine.runtime import Engine

LEASE_SCHEMA = """
CREATE TABLE IF NOT EXISTS builder_lease (
    name         TEXT PRIMARY KEY,        -- 'builder'
    holder       TEXT NOT NULL,           -- id of the KB object that holds it
    host         TEXT NOT NULL,
    pid          INTEGER NOT NULL,
    acquired_at  REAL NOT NULL,
    heartbeat_at REAL NOT NULL,
    expires_at   REAL NOT NULL
);
"""

DEFAULT_TTL_S = 30.0
_NAME = "builder"
HOST = socket.gethostname()
# Holders (KB objects) alive in this process, with their heartbeat while they hold the lease:
# a lease of this pid whose holder is gone (closed, or garbage-collected) is free at once.
_LIVE: dict[str, Heartbeat | None] = {}


class LeaseError(RuntimeError):
    """Base of the builder-lease errors (the API answers 409 Conflict)."""

    status = 409


class BuilderBusy(LeaseError):
    """Another live process holds the builder lease."""

    def __init__(self, lease: Lease) -> None:
        self.lease = lease
        super().__init__(
            f"another process is the builder of this KB ({lease.describe()}); only one "
            "process may apply the queue: stop it, or wait for it (robobrain worker --wait)"
        )


class LeaseLost(LeaseError):
    """This process held the lease, but it expired and another process took it."""

    def __init__(self, holder: str, now_held_by: Lease | None) -> None:
        self.now_held_by = now_held_by
        by = now_held_by.describe() if now_held_by else "nobody"
        super().__init__(
            f"this process ({holder}) lost the builder lease (now held by {by}); it stops "
            "applying: restart it to follow the new builder"
        )


@dataclass(frozen=True, slots=True)
class Lease:
    """Who holds the builder lease; ``mine`` is True for the asking KB object."""

    holder: str
    host: str
    pid: int
    acquired_at: float
    heartbeat_at: float
    expires_at: float
    mine: bool = False

    def describe(self) -> str:
        since = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(self.acquired_at))
        return f"pid {self.pid} on {self.host}, since {since}"


def new_holder_id() -> str:
    """A holder id unique to one KB object (two KB objects in one process are two holders)."""
    return f"{HOST}:{os.getpid()}:{uuid.uuid4().hex[:12]}"


def _pid_alive(pid: int) -> bool:
    """Whether ``pid`` runs on this host (a zombie, killed but not yet reaped, does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, owned by someone else
        return True
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            state = f.read().rsplit(b")", 1)[1].split()[0]
    except (OSError, IndexError):  # no /proc (not Linux): kill(0) is the answer
        return True
    return state not in (b"Z", b"X")


def read(db: sqlite3.Connection, holder: str) -> Lease | None:
    """The current lease row (expired or not), or None."""
    row = db.execute(
        "SELECT holder, host, pid, acquired_at, heartbeat_at, expires_at FROM builder_lease "
        "WHERE name = ?", (_NAME,)
    ).fetchone()
    if row is None:
        return None
    return Lease(*row, mine=row[0] == holder)


def is_free(lease: Lease | None, now: float) -> bool:
    """Whether a lease held by someone else may be taken: none, expired, or its holder is
    gone: its process (checked on the same host), or its KB object in this process."""
    if lease is None or lease.expires_at <= now:
        return True
    if lease.host != HOST:
        return False
    if lease.pid == os.getpid():
        return lease.holder not in _LIVE
    return not _pid_alive(lease.pid)


def register(holder: str) -> None:
    """A KB object of this process exists under ``holder`` (it may hold the lease)."""
    _LIVE.setdefault(holder, None)


def holding(holder: str, heartbeat: Heartbeat | None) -> None:
    """Record (or clear) the heartbeat of a registered holder."""
    if holder in _LIVE:
        _LIVE[holder] = heartbeat


def forget(holder: str) -> None:
    """The KB object is closed or collected: stop its heartbeat, its lease is free here."""
    heartbeat = _LIVE.pop(holder, None)
    if heartbeat is not None:
        heartbeat.stop(wait=False)


def acquire(db: sqlite3.Connection, holder: str, ttl_s: float) -> Lease:
    """Take (or renew) the lease inside the caller's write transaction; the returned lease
    says who holds it now (``mine`` tells whether it is the caller)."""
    now = time.time()
    current = read(db, holder)
    if current is not None and not current.mine and not is_free(current, now):
        return current
    since = current.acquired_at if current is not None and current.mine else now
    db.execute(
        "INSERT INTO builder_lease (name, holder, host, pid, acquired_at, heartbeat_at, "
        "expires_at) VALUES (?, ?, ?, ?, ?, ?, ?) ON CONFLICT(name) DO UPDATE SET "
        "holder=excluded.holder, host=excluded.host, pid=excluded.pid, "
        "acquired_at=excluded.acquired_at, heartbeat_at=excluded.heartbeat_at, "
        "expires_at=excluded.expires_at",
        (_NAME, holder, HOST, os.getpid(), since, now, now + ttl_s),
    )
    return Lease(holder, HOST, os.getpid(), since, now, now + ttl_s, mine=True)


def fence(db: sqlite3.Connection, holder: str, holding: bool, ttl_s: float) -> Lease:
    """The check a builder write makes in its own transaction: the caller must hold the lease
    (it is taken here if free, so any process that builds is the one builder).

    Raises ``LeaseLost`` if the caller held it and another process has it now, and
    ``BuilderBusy`` if another live process holds it."""
    if holding:
        current = read(db, holder)
        if current is None or not current.mine:
            raise LeaseLost(holder, current)
    lease = acquire(db, holder, ttl_s)
    if not lease.mine:
        raise BuilderBusy(lease)
    return lease


def release(db: sqlite3.Connection, holder: str) -> None:
    db.execute("DELETE FROM builder_lease WHERE name = ? AND holder = ?", (_NAME, holder))


class Heartbeat:
    """Renews a held lease every ``ttl_s / 3`` from its own connection, so a long batch (or an
    idle server) keeps it; stops by itself when the lease is gone."""

    def __init__(self, path: str, holder: str, ttl_s: float) -> None:
        self.path, self.holder, self.ttl_s = path, holder, ttl_s
        self.lost = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="robobrain-lease", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            db = sqlite3.connect(self.path, isolation_level=None, timeout=self.ttl_s / 3)
        except sqlite3.Error:  # the KB went away: the fence decides
            return
        try:
            while not self._stop.wait(self.ttl_s / 3):
                now = time.time()
                try:
                    cur = db.execute(
                        "UPDATE builder_lease SET heartbeat_at = ?, expires_at = ? "
                        "WHERE name = ? AND holder = ?",
                        (now, now + self.ttl_s, _NAME, self.holder),
                    )
                except sqlite3.OperationalError:  # busy for now (a long write): try again
                    continue
                if cur.rowcount == 0:
                    self.lost = True
                    return
        except sqlite3.Error:  # the KB went away (closed, deleted): the fence decides
            return
        finally:
            db.close()

    def stop(self, *, wait: bool = True) -> None:
        self._stop.set()
        if wait and self._thread is not threading.current_thread():
            self._thread.join(timeout=5)


def loaded_position(engine: Engine) -> int:
    """The KB applied order a memory graph reflects from its load (and catch-ups): applied
    orders are contiguous, so it is the snapshot's order plus the documents replayed."""
    loaded = engine.loaded
    return int(loaded.get("snapshot_order", 0)) + int(loaded.get("replayed", 0))


def catch_up(engine: Engine) -> int:
    """Re-apply to a memory graph the documents other builders applied since it was loaded
    (a shared Bolt store has them already); returns how many. Why: a process that becomes
    the builder, or hands its graph to a server, must start from everything applied."""
    loaded = engine.loaded
    if not loaded:
        return 0
    position = loaded_position(engine)
    n = 0
    for doc in engine.kb.applied(position):
        engine.builder.apply(doc)
        n += 1
    loaded["replayed"] = int(loaded.get("replayed", 0)) + n
    return n


def take_builder_role(engine: Engine, *, wait: bool = False, poll_s: float = 0.5,
                      on_wait: Callable[[Lease], None] | None = None) -> Lease:
    """Become the one builder of the engine's KB, then catch its graph up.

    Raises ``BuilderBusy`` when another live process holds the lease, unless ``wait``: then
    ``on_wait`` is told who holds it (once) and the lease is polled every ``poll_s``."""
    told = False
    while True:
        lease = engine.kb.acquire_builder()
        if lease.mine:
            break
        if not wait:
            raise BuilderBusy(lease)
        if on_wait is not None and not told:
            on_wait(lease)
            told = True
        time.sleep(poll_s)
    catch_up(engine)
    return lease
