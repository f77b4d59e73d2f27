"""Pipelined ingest: the producer submits feeds while a builder worker process applies them.

Why two processes: reading and validating a large source (WordNet: 59 feeds, 750K specs)
and applying it to the graph are each about half of the CPU, and the KB's queue already
decouples them (a feed is durable once submitted). With the builder in its own process the
two halves overlap on two cores, as an API process and a ``robobrain worker`` do in a
deployment; the graph, the ops log and the snapshot are those of submitting everything and
then draining in one process, because the builder applies the queue in submission order
either way.

Why ``spawn``: the producer has threads (the progress bar's refresher, a lease heartbeat) and
an open SQLite connection, and a forked child would inherit their locks and file handles in
whatever state they were; a spawned one starts clean and opens its own engine from the
settings. The worker takes the KB's builder lease (``engine.lease``), so it is the one
builder or none: if another process holds the lease, nothing is spawned and the feeds are
left queued for that process.

The engine layer owns no schema or reader, so the caller hands in how to submit (the
parser's ``submit_feeds``) and how the worker opens its engine (``api.runtime.open_engine``,
a module-level function, so the spawned process imports it by name).
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from importlib.machinery import ModuleSpec
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess
from multiprocessing.synchronize import Event
from pathlib import Path
from typing import Any

from engine.builder import BuildReport
from engine.input_policy import configure as configure_input_policy
from engine.kb import Document, Submitted
from engine.kb_protocol import KBProtocol, open_kb
from engine.lease import BuilderBusy, take_builder_role
from engine.runtime import Engine
from engine.settings import Settings

__all__ = ["PipelineResult", "WorkerFailed", "ingest_pipelined", "open_producer_kb"]

# submit(kb, [feed]) -> what the KB did with it (``ingest.parser.submit_feeds``)
Submit = Callable[[KBProtocol, list[Any]], list[Submitted]]
# the worker's engine from the settings (``api.runtime.open_engine``); picklable by name
Opener = Callable[[Settings], Engine]
# (feed, what the KB did with it) after each submit
OnSubmitted = Callable[[Any, list[Submitted]], None]
# (feeds applied so far, feeds to apply so far, edges in the graph) after each application
OnApplied = Callable[[int, int, int], None]

POLL_S = 0.02  # how often an idle worker looks at the queue
JOIN_S = 30.0  # how long a worker that said it is done may take to exit


class WorkerFailed(RuntimeError):
    """The builder worker stopped before it applied every submitted feed. Nothing accepted is
    lost: the feeds are in the KB, queued or applied, and ``robobrain worker`` applies the
    rest."""

    def __init__(self, pid: int | None, why: str, submitted: list[Submitted],
                 queued: int) -> None:
        self.pid, self.why, self.submitted, self.queued = pid, why, submitted, queued
        super().__init__(
            f"the graph builder worker (pid {pid}) {why}; the {len(submitted)} feed(s) are in "
            f"the KB, {queued} still queued: apply them with `robobrain worker` (or run the "
            "ingest again, or with --sequential)")


@dataclass
class PipelineResult:
    """What one pipelined ingest did. ``report`` is the worker's, summed over its drains;
    ``builder`` names the other process that builds instead (then ``report`` is None)."""

    submitted: list[Submitted] = field(default_factory=list)
    report: BuildReport | None = None
    nodes: int = 0
    edges: int = 0
    builder: str | None = None
    worker_cpu_s: float = 0.0  # CPU seconds of the worker process, start-up included
    worker_start_cpu_s: float = 0.0  # of which before it could build (interpreter, engine)
    # ``time.monotonic()`` (one clock for every process of a host) when the worker recorded
    # its last feed: queryable from then on; the snapshot is written after it
    applied_at: float | None = None


def open_producer_kb(settings: Settings) -> KBProtocol:
    """The KB the producer submits to, under the input policy an engine would configure.
    Why not an engine: the producer needs no graph (the worker loads it), and loading one
    would cost the producer a snapshot's read for nothing."""
    data_dir = Path(settings.data_dir)
    data_dir.mkdir(parents=True, exist_ok=True)
    configure_input_policy(max_depth=settings.input_max_depth)
    return open_kb(settings.kb, data_dir, lease_s=settings.builder_lease_s)


def ingest_pipelined(settings: Settings, feeds: Iterable[Any], *, submit: Submit,
                     open_engine: Opener, on_submitted: OnSubmitted | None = None,
                     on_applied: OnApplied | None = None) -> PipelineResult:
    """Submit ``feeds`` one by one here while a spawned worker process applies the queue.

    The worker drains as the queue fills and, once the last feed is in, drains the rest and
    saves the snapshot as ``Engine.drain`` does when idle. A feed ``submit`` refuses raises
    here as it would sequentially: nothing after it is submitted, and the worker first
    applies what was accepted before it. Raises ``WorkerFailed`` if the worker dies or fails
    (the feeds stay in the KB). Example::

        ingest_pipelined(settings, wordnet_feeds(), submit=submit_feeds,
                         open_engine=api.runtime.open_engine)
    """
    kb = open_producer_kb(settings)
    try:
        holder = kb.builder_lease()
        if holder is not None and not holder.mine:  # a running service or worker builds
            submitted = _submit_all(kb, feeds, submit, on_submitted, lambda: None)
            return PipelineResult(submitted, builder=holder.describe())
        return _run(kb, settings, feeds, submit, open_engine, on_submitted, on_applied)
    finally:
        kb.close()


def _submit_all(kb: KBProtocol, feeds: Iterable[Any], submit: Submit,
                on_submitted: OnSubmitted | None, poll: Callable[[], None]) -> list[Submitted]:
    submitted: list[Submitted] = []
    for feed in feeds:
        got = submit(kb, [feed])
        submitted.extend(got)
        if on_submitted is not None:
            on_submitted(feed, got)
        poll()
    return submitted


def _run(kb: KBProtocol, settings: Settings, feeds: Iterable[Any], submit: Submit,
         open_engine: Opener, on_submitted: OnSubmitted | None,
         on_applied: OnApplied | None) -> PipelineResult:
    ctx = mp.get_context("spawn")
    reader, writer = ctx.Pipe(duplex=False)
    done, stop = ctx.Event(), ctx.Event()
    proc = ctx.Process(target=_worker, args=(settings, open_engine, writer, done, stop),
                       name="robobrain-builder", daemon=True)
    try:
        with _sigint_deferred(), _main_left_out(open_engine, settings):
            proc.start()  # (SIGINT inherited blocked: Ctrl-C is the producer's, ``stop``)
        writer.close()  # the worker's copy is the only one left: its exit is our EOF
        watch = _Watch(reader, proc, kb.queue_length(), on_applied)
        try:
            submitted = _submit_all(kb, feeds, submit, _count_new(watch, on_submitted),
                                    watch.poll)
        except Exception:
            done.set()  # what was accepted before the bad feed is applied, then the error
            watch.wait()
            raise
        done.set()
        final = watch.wait()
    except BaseException:  # the worker has finished (a bad feed), or stops after the
        stop.set()  # document it is applying (interrupted): never left running alone
        if proc.pid is not None:
            proc.join(JOIN_S)
        if proc.is_alive():
            proc.terminate()
        raise
    finally:
        reader.close()
        writer.close()
    proc.join(JOIN_S)
    kind = final[0] if final else None
    if kind == "done":
        _, report, nodes, edges, cpu, start_cpu, applied_at = final
        return PipelineResult(submitted, report, nodes, edges, worker_cpu_s=cpu,
                              worker_start_cpu_s=start_cpu, applied_at=applied_at)
    if kind == "busy":  # another process took the lease first: it applies them
        return PipelineResult(submitted, builder=final[1])
    why = f"failed: {final[1]}" if kind == "failed" else _exit_words(proc)
    raise WorkerFailed(proc.pid, why, submitted, kb.queue_length())


@contextmanager
def _sigint_deferred() -> Iterator[None]:
    """A Ctrl-C held back while a child is started, then raised here. The signal is blocked
    in this thread, and the child inherits the mask, so one sent to the whole process group
    stays pending in the child until the worker has set it to be ignored (it never stops in
    its start-up or inside a document); one that another thread takes is only noted, so a
    start is never cut off halfway (the child would read half its instructions). Only the
    main thread may set handlers; elsewhere nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # a pending one: noted
        signal.signal(signal.SIGINT, previous)
    if caught:
        raise KeyboardInterrupt


@contextmanager
def _main_left_out(*passed: object) -> Iterator[None]:
    """Start a spawned child without running this process's main script again. Why: spawn
    runs the parent's ``__main__`` file in the child (as ``__mp_main__``) so that what was
    defined there can be unpickled; for ``robobrain`` that is the CLI module and all its
    commands (0.1 s of the worker's start-up CPU), which the worker never uses. It is left out
    only when nothing handed to the child comes from ``__main__`` (the opener, the settings'
    class): then the child needs nothing from it. How: for the start, the main module's spec
    names ``__main__``, which spawn's child skips, as it does for ``python -m pkg``."""
    main = sys.modules.get("__main__")
    needed = any(getattr(obj, "__module__", None) == "__main__" for obj in passed) or any(
        type(obj).__module__ == "__main__" for obj in passed)
    if main is None or needed or getattr(main, "__spec__", None) is not None:
        yield  # a ``-m`` module is imported by name, as before
        return
    main.__spec__ = ModuleSpec("__main__", None)
    try:
        yield
    finally:
        main.__spec__ = None


def _count_new(watch: _Watch, on_submitted: OnSubmitted | None) -> OnSubmitted:
    def counted(feed: Any, got: list[Submitted]) -> None:
        watch.to_apply += sum(1 for s in got if s.created)
        if on_submitted is not None:
            on_submitted(feed, got)

    return counted


def _exit_words(proc: BaseProcess) -> str:
    proc.join(JOIN_S)
    code = proc.exitcode
    if code is not None and code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"was killed ({name}) before it applied every feed"
    return f"exited with code {code} before it applied every feed"


class _Watch:
    """The parent's end of the worker's pipe: progress while it applies, its last word."""

    def __init__(self, reader: Connection, proc: BaseProcess, queued: int,
                 on_applied: OnApplied | None) -> None:
        self.reader, self.proc, self.on_applied = reader, proc, on_applied
        self.to_apply = queued  # queued before + new feeds submitted so far
        self.final: tuple[Any, ...] | None = None
        self.closed = False

    def poll(self, timeout: float = 0.0) -> None:
        """Read what the worker said so far (waiting at most ``timeout`` for the first)."""
        while not self.closed and self.reader.poll(timeout):
            timeout = 0.0
            try:
                msg = self.reader.recv()
            except (EOFError, OSError):  # it exited (or was killed): no more words
                self.closed = True
                return
            if msg[0] == "applied":
                if self.on_applied is not None:
                    self.on_applied(msg[1], max(self.to_apply, msg[1]), msg[2])
            else:
                self.final = msg

    def wait(self) -> tuple[Any, ...] | None:
        """Read until the worker's last word or its exit; returns the last word (None if it
        died without one)."""
        while not self.closed and self.final is None:
            self.poll(0.1)
            if not self.closed and self.final is None and not self.proc.is_alive():
                self.poll(0.0)  # what it wrote before it went
                break
        return self.final


class _Stopped(Exception):
    """The producer was interrupted: the worker stops after the document it recorded."""


def _worker(settings: Settings, open_engine: Opener, conn: Connection, done: Event,
            stop: Event) -> None:
    """The builder process: takes the lease, applies the queue as it fills, and after the
    producer's last feed (or its death) drains the rest and snapshots when idle."""
    # Ctrl-C reaches the whole process group: the producer decides (``stop``), so this
    # process ends after a recorded document instead of inside one (blocked from its start,
    # ``_sigint_deferred``; a pending one is dropped here).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    say = _Say(conn)
    engine: Engine | None = None
    try:
        engine = open_engine(settings)
        try:
            take_builder_role(engine)
        except BuilderBusy as exc:
            say("busy", exc.lease.describe())
            return
        start_cpu = time.process_time()
        parent = mp.parent_process()
        total, applied, applied_at = BuildReport(), 0, None
        store = engine.store

        def tick(doc: Document, n_ops: int) -> None:
            nonlocal applied, applied_at
            applied += 1
            applied_at = time.monotonic()
            say("applied", applied, store.count_edges())
            if stop.is_set():
                raise _Stopped

        while True:
            if stop.is_set():
                raise _Stopped
            finished = done.is_set() or (parent is not None and not parent.is_alive())
            _add(total, engine.drain(progress=tick, snapshot_when_idle=finished))
            if finished:
                break
            done.wait(POLL_S)
        say("done", total, store.count_nodes(), store.count_edges(), time.process_time(),
            start_cpu, applied_at)
    except _Stopped:
        say("failed", "was stopped (the ingest was interrupted)")
    except BaseException as exc:
        say("failed", f"{type(exc).__name__}: {exc}")
        raise SystemExit(1) from exc
    finally:
        if engine is not None:
            engine.close()
        conn.close()


class _Say:
    """The worker's end of the pipe. A producer that is gone hears nothing, and the worker
    goes on: what it applies was accepted."""

    def __init__(self, conn: Connection) -> None:
        self.conn, self.deaf = conn, False

    def __call__(self, *msg: Any) -> None:
        if self.deaf:
            return
        try:
            self.conn.send(msg)
        except OSError:  # broken pipe: the producer exited
            self.deaf = True


def _add(total: BuildReport, part: BuildReport) -> None:
    total.applied += part.applied
    total.rejected += part.rejected
    total.held += part.held
    total.ops += part.ops
    total.nodes += part.nodes
    total.edges += part.edges
    total.rejections.extend(part.rejections)
