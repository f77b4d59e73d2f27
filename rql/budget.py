"""The bounds of one RQL run: a time budget and a memory budget for the values it makes.

Why one object: every backend (the memory matcher, the protocol-only matcher, the Cypher
runner) and every built-in loop reports its work to the same :class:`Budget` through two
calls, so a bound cannot be forgotten in one place:

- ``tick(n)``: *n* units of work were done (an emitted match, an examined edge, a list
  element, a function call). The clock is read every ``CHECK_EVERY`` units, so the cost is
  an integer subtraction per call. Past the *soft* deadline (``time_budget_s``) fetches
  stop and the answer says it was truncated (``stop_fetch`` raises :class:`Stop` for the
  matcher); past the *hard* deadline (``time_budget_s + slack``) the run is aborted with
  :class:`~rql.errors.RQLLimitError`.
- ``charge(nbytes)``: a value of about *nbytes* is about to be made (a string, a list, a
  fetch's matches). Over ``memory_bytes`` in total the run is aborted with a limit error
  that names ``rql_memory_budget_bytes``. Sizes are estimates of CPython's (a list costs 56
  bytes plus 8 per element; nodes and edges belong to the store and cost their reference
  only); the total counts what the run made, so it bounds the peak from above.

The slack is ``max(SLACK_MIN_S, SLACK_RATIO * time_budget_s)`` (50 ms, or 10 % of the
budget): after the soft deadline the rest of the program still runs on what the fetches
returned (a sort, a count), and it gets that much more time before it is aborted.

Long runs take turns (``configure_long_runs``, set by the API server): a run still going
after ``LONG_RUN_S`` must hold one of a few process-wide slots to go on, waiting for one
within its own deadline. Python runs one thread at a time, so a handful of slow programs
would otherwise take the interpreter from every short query and the event loop; this way
they queue behind each other while quick queries pass. A slot is given back by
``end_run()`` or, at the latest, when the same thread starts its next run.

A run can also be *handed over* (``hand_over_after``, set by the API server for its own
runs when its slow lane is up, api/rql_lane.py): once it has used ``LONG_RUN_S`` of its
thread's CPU time, :class:`Handover` is raised and the server runs the program again in the
lane, a separate process. CPU time, not wall time: a quick query that the OS descheduled
must not be sent away. RQL only reads, so the run can start over elsewhere; ``run_from(t0)``
lets the new run keep the first one's start, so the budget counts from the first start.

Example::

    >>> b = Budget(0.2, 1 << 20)
    >>> b.charge(2 << 20)
    Traceback (most recent call last):
    RQLLimitError: the values of the run would take more than 1 MiB (rql_memory_budget_bytes)
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from engine.model import Edge, Node
from rql.errors import RQLLimitError

CHECK_EVERY = 64  # units of work between two reads of the clock
SLACK_MIN_S = 0.05
SLACK_RATIO = 0.1
INT_BITS = 64  # integers are 64-bit, as in Cypher: larger results are an error
LONG_RUN_S = 0.01  # a run past this needs a long-run slot (when slots are configured)
YIELD_EVERY_S = 0.002  # a long run steps aside this often ...
YIELD_S = 0.0002  # ... for this long

YIELD_MAX_S = 0.02  # ... or, while others wait, up to this long

_gate: threading.BoundedSemaphore | None = None


def _none_in_flight() -> int:
    return 0


_in_flight: Callable[[], int] = _none_in_flight  # requests the process is answering
_long_now = [0]  # long-run turns held now
_turn_waiters = [0]  # runs waiting for a turn (they could not use the interpreter anyway)
_counts = threading.Lock()


def _bump(counter: list[int], by: int) -> None:
    with _counts:
        counter[0] += by
_held = threading.local()  # .slot: the semaphore this thread holds a slot of


def configure_long_runs(slots: int | None, in_flight: Callable[[], int] | None = None) -> None:
    """How many runs past ``LONG_RUN_S`` may go on at once in this process (None: no
    limit, the default for in-process use), and how many requests the process is answering
    (while there are more than the long runs, a long run steps aside, up to
    ``YIELD_MAX_S`` at a time)."""
    global _gate, _in_flight
    _gate = threading.BoundedSemaphore(slots) if slots else None
    _in_flight = in_flight or _none_in_flight


def _others_waiting() -> bool:
    return _in_flight() > _long_now[0] + _turn_waiters[0]


def _acquire(gate: threading.BoundedSemaphore, timeout_s: float) -> bool:
    _bump(_turn_waiters, 1)
    try:
        return gate.acquire(timeout=timeout_s)
    finally:
        _bump(_turn_waiters, -1)


def end_run() -> None:
    """Give back this thread's long-run slot, if it holds one (callers that run programs
    for others call it when a run ends; the next run on the thread does it anyway)."""
    slot = getattr(_held, "slot", None)
    if slot is not None:
        _held.slot = None
        _bump(_long_now, -1)
        slot.release()


@contextmanager
def long_turn(timeout_s: float) -> Iterator[None]:
    """Hold a long-run slot for work known to be long before it starts (parsing a large
    program), waiting at most ``timeout_s`` for one."""
    gate = _gate
    if gate is None or getattr(_held, "slot", None) is not None:
        yield
        return
    if not _acquire(gate, timeout_s):
        raise RQLLimitError(
            f"waited more than {timeout_s:g} s (rql_time_budget_s) for a turn among the "
            "long-running programs", hint="other slow programs are running; retry later")
    _bump(_long_now, 1)
    try:
        yield
    finally:
        _bump(_long_now, -1)
        gate.release()


class Handover(BaseException):
    """The run used its CPU allowance in this process (``hand_over_after``): run it again in
    the slow lane. A BaseException, so that no ``except Exception`` of a store call swallows
    it."""


@contextmanager
def hand_over_after(cpu_s: float | None) -> Iterator[None]:
    """Runs started on this thread inside the block raise :class:`Handover` after ``cpu_s``
    of the thread's CPU time (None: never; they take long-run turns instead)."""
    before = getattr(_held, "handover_s", None)
    _held.handover_s = cpu_s
    try:
        yield
    finally:
        _held.handover_s = before


@contextmanager
def run_from(t0: float) -> Iterator[None]:
    """Runs started on this thread inside the block count their budget from ``t0`` (a
    ``time.perf_counter()`` reading; on Linux and macOS it is the same clock in every
    process), not from their own start: a run handed over keeps its first start."""
    before = getattr(_held, "t0", None)
    _held.t0 = t0
    try:
        yield
    finally:
        _held.t0 = before


class Stop(Exception):
    """The soft time budget ran out in the middle of a fetch (caught by the fetch, which
    returns what it has and marks the answer truncated)."""


def slack_s(time_budget_s: float) -> float:
    """How long past its time budget a run may go on before it is aborted."""
    return max(SLACK_MIN_S, SLACK_RATIO * time_budget_s)


def _mib(n: int) -> str:
    return f"{n / (1 << 20):g} MiB"


class Budget:
    """Time and memory left to one run (see the module doc); not thread-safe (one run)."""

    __slots__ = ("time_budget_s", "memory_bytes", "t0", "soft", "hard", "left",
                 "mem_left", "spent", "long_at", "handover_at")

    def __init__(self, time_budget_s: float, memory_bytes: int) -> None:
        end_run()  # a slot the previous run on this thread left behind
        self.time_budget_s = time_budget_s
        self.memory_bytes = memory_bytes
        self.t0 = getattr(_held, "t0", None) or time.perf_counter()
        self.soft = self.t0 + time_budget_s
        self.hard = self.soft + slack_s(time_budget_s)
        self.left = CHECK_EVERY
        self.mem_left = memory_bytes
        self.spent = False  # the soft deadline has passed: fetches return at once
        # when this run must hold a long-run slot to go on (never, without slots)
        self.long_at = self.t0 + LONG_RUN_S if _gate is not None else float("inf")
        cpu_s = getattr(_held, "handover_s", None)
        self.handover_at = None if cpu_s is None else time.thread_time() + cpu_s
        if cpu_s is not None:
            self.long_at = float("inf")  # it leaves before it would need a turn

    # -- time -----------------------------------------------------------------------------
    def tick(self, n: int = 1) -> None:
        """``n`` units of work done; aborts the run past the hard deadline."""
        self.left -= n
        if self.left <= 0:
            self._check()

    def fetch_tick(self, n: int = 1) -> None:
        """``n`` units of matching work done; a spent soft budget stops the fetch (raises
        :class:`Stop`), a spent hard budget aborts the run."""
        self.left -= n
        if self.left <= 0:
            self._check()
            if self.spent:
                raise Stop

    def _check(self) -> None:
        if self.handover_at is not None and time.thread_time() > self.handover_at:
            raise Handover
        now = time.perf_counter()
        if now > self.long_at:
            self._wait_turn(now)
            now = time.perf_counter()
        if now <= self.soft:
            self.left = CHECK_EVERY
            return
        if self.spent and now > self.hard:
            raise self.time_error()
        # the first look past the deadline only stops the fetches (a process descheduled
        # across both deadlines still gets a truncated answer rather than an error); from
        # now on every call looks at the clock, so fetches stop at once
        self.spent = True
        self.left = 1

    def _wait_turn(self, now: float) -> None:
        """Take a long-run slot, waiting at most until the hard deadline; once held, step
        aside for ``YIELD_S`` every ``YIELD_EVERY_S`` (longer while other requests wait), so
        short queries find the interpreter free."""
        gate = _gate
        if gate is None:
            self.long_at = float("inf")
            return
        if getattr(_held, "slot", None) is not None:
            until = now + YIELD_MAX_S
            time.sleep(YIELD_S)
            while _others_waiting() and time.perf_counter() < until:
                time.sleep(YIELD_S)
            self.long_at = time.perf_counter() + YIELD_EVERY_S
            return
        if not _acquire(gate, max(self.hard - now, 0.0)):
            raise RQLLimitError(
                f"the run waited past its time budget of {self.time_budget_s:g} s "
                "(rql_time_budget_s) for a turn among the long-running programs",
                hint="other slow programs are running; retry, or make this one faster")
        _held.slot = gate
        _bump(_long_now, 1)
        self.long_at = time.perf_counter() + YIELD_EVERY_S

    def remaining_s(self) -> float:
        """Seconds until the hard deadline (at least 1 ms): the timeout of a store query."""
        return max(self.hard - time.perf_counter(), 0.001)

    def time_error(self) -> RQLLimitError:
        return RQLLimitError(
            f"the run took more than its time budget of {self.time_budget_s:g} s "
            f"(rql_time_budget_s) plus {slack_s(self.time_budget_s):g} s of slack",
            hint="narrow the templates, take fewer results, or raise rql_time_budget_s")

    @property
    def truncation_reason(self) -> str:
        return (f"the time budget of {self.time_budget_s:g} s ran out during a fetch "
                "(rql_time_budget_s)")

    # -- memory ---------------------------------------------------------------------------
    def charge(self, nbytes: int) -> None:
        """About ``nbytes`` of values are made; aborts the run over the memory budget."""
        self.mem_left -= nbytes
        if self.mem_left < 0:
            raise RQLLimitError(
                f"the values of the run would take more than {_mib(self.memory_bytes)} "
                "(rql_memory_budget_bytes)",
                hint="take fewer results, or build smaller lists and strings")

    def charge_list(self, items: list) -> None:
        """A new list of ``items`` (their own sizes estimated from the first one)."""
        n = len(items)
        per = 8 + (size_of(items[0]) if n else 0)
        self.charge(56 + n * per)

    @property
    def used_bytes(self) -> int:
        return self.memory_bytes - self.mem_left


def size_of(value: Any) -> int:
    """An estimate of the bytes a value adds, beyond the reference to it (shallow for
    lists: their elements were charged when they were made)."""
    if value is None or isinstance(value, (bool, Node, Edge)):
        return 0  # shared singletons, or objects the store owns
    if isinstance(value, str):
        return 49 + len(value)
    if isinstance(value, int):
        return 28 + value.bit_length() // 8
    if isinstance(value, float):
        return 24
    if isinstance(value, list):
        return 56 + 8 * len(value)
    if isinstance(value, dict):
        return 64 + 100 * len(value)
    nodes = getattr(value, "nodes", None)  # a Path: two tuples of references
    if isinstance(nodes, tuple):
        return 56 + 40 + 8 * len(nodes) + 40 + 8 * len(value.edges)
    values = getattr(value, "values", None)  # a Record: one tuple of values
    if isinstance(values, tuple):
        return 56 + 40 + sum(8 + size_of(v) for v in values)
    return 64


def check_int(value: Any) -> Any:
    """Integers stay within 64 bits (as Cypher's do), so arithmetic cannot grow a number
    without bound: a larger result is a limit error, not a multi-megabyte integer."""
    if type(value) is int and not -(1 << (INT_BITS - 1)) <= value < (1 << (INT_BITS - 1)):
        raise RQLLimitError("the integer result does not fit in 64 bits",
                            hint="RQL integers are 64-bit, as Cypher's; use a decimal "
                            "number (1.0 * x) for larger magnitudes")
    return value
