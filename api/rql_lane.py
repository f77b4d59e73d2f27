"""The slow lane: RQL runs that turn out long, and large programs to parse, go to a separate
process that holds its own copy of the graph and runs at a lower CPU priority.

Why a process (measured with bench/hostile_bench.py and timers in the server, docs/api.md):
inside the server a hostile program slows every other request in ways no thread can avoid.
The cyclic garbage collector stops all threads while it walks the long run's values: with
the hostile client, gen-2 collections of 170-245 ms each, 2.3 s of the 17.5 s run, and every
event-loop stall over 170 ms coincided with one. Python also runs one thread at a time, so a
long run takes the interpreter from short ones. In its own process the long run's heap is
collected there, and the OS scheduler, not the interpreter lock, divides the CPU: the lane
runs at ``os.nice(LANE_NICE)``, so the server's short queries go first.

How: the lane starts on the first need (``want``), in the background; until it is up, and
whenever it is gone, long runs stay in the server with long-run turns (rql/budget.py). A
job carries the whole source (the server's prelude of saved definitions and the program),
the params, the answer limit, the graph position the server's answer must reflect and the
run's start. The lane first replays, from the KB, what was applied up to that position (it
follows the KB as every API process does, never builds), then runs the program with the
budget counted from the first start, and answers with the JSON the server sends on:
``("answer", 200, body)``, ``("rejected", status, body)`` for a program that does not
parse or analyze (the server caches it), ``("error", status, body)`` for other RQL errors.
A ``check`` job (``/rql/explain`` of a large new text) only parses and analyzes.
Answers from the lane say so: ``stats.lane`` is true.

Large feed bodies (``POST /feeds`` over ``FEED_BYTES``) are parsed and stored in the KB by
the lane too (``feed`` jobs): parsing megabytes of JSON makes hundreds of thousands of
objects, and the collector's passes over them stopped the server's event loop for hundreds
of milliseconds even with the parse in a worker thread. The server then only wakes its
builder, which applies the feed in batches as it does any other.
"""

from __future__ import annotations

import hashlib
import logging
import multiprocessing as mp
import os
import threading
import time
from collections import OrderedDict
from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass
from typing import Any

from engine.settings import Settings

log = logging.getLogger("robobrain.api")

LANE_NICE = 10  # added to the lane's nice value: the OS runs the server's threads first
START_TIMEOUT_S = 120.0  # loading the graph (WordNet) may take this long
RETRY_S = 10.0  # a lane that failed to start or exited is started again after this
IDLE_FOLLOW_S = 1.0  # an idle lane replays what the KB applied this often
REPLY_MARGIN_S = 2.0  # beyond the run's own hard deadline, the server waits this much more
CACHE_SIZE = 256
FEED_BYTES = 256 * 1024  # feed bodies larger than this are parsed in the lane


class LaneUnavailable(Exception):
    """The lane cannot take the run (not started, or gone): run it in the server."""


@dataclass(frozen=True, slots=True)
class Reply:
    """What the lane answered: kind ('answer' | 'rejected' | 'error'), HTTP status, JSON, and
    for an answer its gap kind (engine.gaps.gap_kind: 'empty', 'low belief' or None)."""

    kind: str
    status: int
    body: bytes
    gap: str | None = None


class SlowLane:
    """The server's end: starts the lane process, sends it jobs from worker threads and hands
    each its reply (one reader thread); thread-safe."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self._lock = threading.Lock()
        self._state = "off"  # off | starting | ready | closed
        self._tried_at = -RETRY_S
        self._conn: Any = None
        self._proc: Any = None
        self._pending: dict[int, Future] = {}
        self._next = 0
        self._send_lock = threading.Lock()  # a large job's send must not hold up replies
        self.pid: int | None = None

    @property
    def ready(self) -> bool:
        return self._state == "ready"

    @property
    def state(self) -> str:
        return self._state

    def want(self) -> None:
        """Start the lane in the background unless it runs, is starting, or failed less than
        ``RETRY_S`` ago."""
        with self._lock:
            now = time.monotonic()
            if self._state != "off" or now - self._tried_at < RETRY_S:
                return
            self._state, self._tried_at = "starting", now
        threading.Thread(target=self._start, name="robobrain-lane-start", daemon=True).start()

    def _start(self) -> None:
        ctx = mp.get_context("spawn")  # no fork of a process with threads and open databases
        conn, child = ctx.Pipe()
        proc = ctx.Process(target=lane_main, args=(self.settings, child),
                           name="robobrain-rql-lane", daemon=True)
        try:
            proc.start()
            child.close()
            if not conn.poll(START_TIMEOUT_S):
                raise TimeoutError(f"not ready after {START_TIMEOUT_S:g} s")
            hello = conn.recv()
            if hello[0] != "ready":
                raise RuntimeError(hello[1])
        except (Exception, EOFError) as exc:
            log.warning("the RQL slow lane did not start (%s); long programs run in the "
                        "server", exc)
            proc.kill()
            with self._lock:
                if self._state == "starting":
                    self._state = "off"
            return
        with self._lock:
            if self._state != "starting":  # closed while it started
                conn.send(None)
                return
            self._conn, self._proc, self.pid, self._state = conn, proc, proc.pid, "ready"
        log.info("RQL slow lane: process %d", proc.pid)
        threading.Thread(target=self._read, args=(conn,), name="robobrain-lane-reader",
                         daemon=True).start()

    def _read(self, conn: Any) -> None:
        while True:
            try:
                job_id, reply = conn.recv()
            except (EOFError, OSError):
                break
            with self._lock:
                fut = self._pending.pop(job_id, None)
            if fut is not None:
                fut.set_result(Reply(*reply))
        with self._lock:
            pending, self._pending = self._pending, {}
            if self._state == "ready":
                log.warning("the RQL slow lane exited; it starts again on the next need")
                self._state = "off"
            self._conn = None
        for fut in pending.values():
            fut.set_exception(LaneUnavailable("the slow lane exited"))

    def run(self, job: dict[str, Any], wait_s: float) -> Reply:
        """Send a job and wait for its reply, at most ``wait_s`` plus a margin; raises
        :class:`LaneUnavailable` when the lane is not up or goes away meanwhile."""
        fut: Future = Future()
        with self._lock:
            conn = self._conn
            if self._state != "ready" or conn is None:
                raise LaneUnavailable("the slow lane is not running")
            job_id = self._next
            self._next += 1
            self._pending[job_id] = fut
        try:
            with self._send_lock:
                conn.send((job_id, job))
        except (OSError, ValueError) as exc:
            with self._lock:
                self._pending.pop(job_id, None)
            raise LaneUnavailable(f"the slow lane is gone: {exc}") from None
        try:
            return fut.result(wait_s + REPLY_MARGIN_S)
        except FutureTimeout:
            with self._lock:
                self._pending.pop(job_id, None)
            raise LaneUnavailable("the slow lane did not answer in time") from None

    def close(self) -> None:
        """Stop the lane (jobs still running in it are dropped)."""
        with self._lock:
            conn, proc, self._state = self._conn, self._proc, "closed"
        if conn is not None:
            try:
                with self._send_lock:
                    conn.send(None)
            except (OSError, ValueError):
                pass
        if proc is not None:
            proc.join(5)
            if proc.is_alive():
                proc.kill()
                proc.join(5)


# -- the lane process ---------------------------------------------------------------------
class _Follower:
    """The lane's graph, kept current from the KB on demand (the follow step of
    api.service.Service, without the builder role, search index or probes)."""

    def __init__(self, settings: Settings) -> None:
        from api.runtime import open_engine
        from api.service import RWLock
        from engine.lease import loaded_position

        self.engine = open_engine(settings)
        self.local = bool(self.engine.loaded)  # a memory store (a Bolt one is shared)
        self.position = (loaded_position(self.engine) if self.local
                         else self.engine.kb.last_applied_order())
        self.lock = RWLock()
        self._mutex = threading.Lock()

    def catch_up(self, position: int | None = None) -> None:
        """Replay what the KB applied up to ``position`` (None: all of it)."""
        if position is not None and self.position >= position:
            return
        from engine.builder import BuildError

        with self._mutex:
            if position is not None and self.position >= position:
                return
            kb = self.engine.kb
            if kb.last_applied_order() <= self.position:
                return
            with self.lock.write():
                for doc in kb.applied(self.position):
                    if self.local:
                        try:
                            self.engine.builder.apply(doc)
                        except BuildError as exc:  # deterministic builder: should not happen
                            log.error("lane: replaying %s failed: %s", doc.id, exc)
                    self.position = max(self.position, doc.applied_order or 0)


class _Lane:
    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.graph = _Follower(settings)
        self.cache: OrderedDict[bytes, Any] = OrderedDict()
        self._cache_lock = threading.Lock()

    def _prepared(self, source: str) -> Any:
        import rql

        key = hashlib.blake2b(source.encode("utf-8", "surrogatepass"), digest_size=16).digest()
        with self._cache_lock:
            hit = self.cache.get(key)
        if hit is not None:
            return hit
        prep = rql.prepare(source, max_path_length=self.settings.rql_max_path_length)
        with self._cache_lock:
            self.cache[key] = prep
            if len(self.cache) > CACHE_SIZE:
                self.cache.popitem(last=False)
        return prep

    def feed(self, job: dict[str, Any]) -> tuple[str, int, bytes, None]:
        """Parse and store a feed body: ``{ids, created, status}`` or the error envelope
        POST /feeds answers."""
        import orjson

        from api.errors import APIError, error_response
        from api.routers.feeds import parse_body, stored
        from engine.input_policy import InputRejected

        try:
            out = stored(self.graph.engine.kb, parse_body(job["body"]))
        except APIError as exc:
            resp = error_response(exc.status, exc.type, exc.message, exc.details)
            return "error", resp.status_code, bytes(resp.body), None
        except InputRejected as exc:  # as api.errors' handler answers it
            issues = [{"path": i.path, "message": i.message} for i in exc.issues]
            resp = error_response(422, "invalid_input", f"invalid input: {exc}",
                                  {"issues": issues})
            return "error", resp.status_code, bytes(resp.body), None
        return "answer", 202, orjson.dumps(out), None

    def job(self, job: dict[str, Any]) -> tuple[str, int, bytes, str | None]:
        if job.get("kind") == "feed":
            return self.feed(job)
        import orjson

        import rql
        from api.errors import rql_error_response
        from api.routers.rql import _shifted
        from engine import input_policy
        from engine.gaps import gap_kind
        from rql.budget import run_from

        def error(kind: str, exc: Any) -> tuple[str, int, bytes, None]:
            resp = rql_error_response(_shifted(exc, job["offset"], job["program"]))
            return kind, resp.status_code, bytes(resp.body), None

        budget_s = self.settings.rql_time_budget_s
        if time.perf_counter() > job["t0"] + budget_s:
            return error("error", rql.RQLLimitError(
                f"the run waited past its time budget of {budget_s:g} s (rql_time_budget_s) "
                "for a turn among the long-running programs",
                hint="other slow programs are running; retry, or make this one faster"))
        try:
            prep = self._prepared(job["source"])
        except rql.RQLError as exc:
            return error("rejected", exc)
        except RecursionError:
            return error("rejected", rql.RQLLimitError(input_policy.NESTED_PROGRAM))
        if job.get("kind") == "check":  # /rql/explain: it parses and analyzes; no run
            return "answer", 200, b"", None
        self.graph.catch_up(job["position"])
        limit = job["limit"]
        limits = rql.limits_from({"limit": limit} if limit is not None else None,
                                 self.settings)
        try:
            with self.graph.lock.read(), run_from(job["t0"]):
                answer = rql.execute(self.graph.engine.store, prep, params=job["params"],
                                     limits=limits)
        except rql.RQLError as exc:
            return error("error", exc)
        except RecursionError:
            return error("error", rql.RQLLimitError(input_policy.NESTED_PROGRAM))
        answer["stats"]["lane"] = True
        gap = gap_kind(answer, belief_below=self.settings.gaps_belief_below)
        try:
            return "answer", 200, orjson.dumps(answer, option=orjson.OPT_NON_STR_KEYS), gap
        except TypeError as exc:
            return error("error", rql.RQLLimitError(input_policy.answer_problem(exc)))


def lane_main(settings: Settings, conn: Any) -> None:
    """The lane process: load the graph, then run jobs (``rql_max_long_runs`` at a time)
    until the server sends None or goes away (0 long runs, no limit: 4)."""
    try:
        os.nice(LANE_NICE)
    except OSError:  # not allowed here: the lane still has its own heap and scheduler share
        pass
    try:
        lane = _Lane(settings.model_copy(update={"builder_mode": "external"}))
        import api.routers.feeds  # noqa: F401  (what jobs use, loaded before the first one)
        import api.routers.rql  # noqa: F401
        import rql

        rql.execute(lane.graph.engine.store, "1")  # the grammar and the interpreter, warm
    except Exception as exc:
        conn.send(("failed", f"{type(exc).__name__}: {exc}"))
        return
    conn.send(("ready", os.getpid()))
    send_lock = threading.Lock()

    def work(job_id: int, job: dict[str, Any]) -> None:
        try:
            reply = lane.job(job)
        except Exception as exc:  # answered as an error, never a silent drop
            log.exception("lane job failed")
            from api.errors import error_response

            resp = error_response(500, "internal_error",
                                  f"the slow lane failed: {type(exc).__name__}")
            reply = ("error", 500, bytes(resp.body), None)
        with send_lock:
            try:
                conn.send((job_id, reply))
            except (OSError, ValueError):
                pass

    pool = ThreadPoolExecutor(settings.rql_max_long_runs or 4, "robobrain-lane")
    try:
        while True:
            try:
                if not conn.poll(IDLE_FOLLOW_S):
                    lane.graph.catch_up()
                    continue
                msg = conn.recv()
            except (EOFError, OSError):
                break  # the server is gone
            if msg is None:
                break
            pool.submit(work, *msg)
    finally:
        pool.shutdown(wait=False, cancel_futures=True)
        lane.graph.engine.close()
