"""Every RQL run stops within its bounds (issue 16, section 1): the time budget plus the
documented slack, and the memory budget for the values it makes, with a truncated answer
or a limit error that names the bound. Hostile programs here are the issue's own (a hub's
neighbourhood per element, string and list doubling) and generated ones (hypothesis)."""

from __future__ import annotations

import threading
import time
from typing import Any

import pytest
from fixtures_rql import ProtocolOnly
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import rql
from engine.memory import MemoryStore
from engine.model import Edge, Node
from rql import budget
from rql.budget import SLACK_MIN_S, Budget, slack_s
from rql.errors import RQLLimitError

BUDGET_S = 0.2
# the budget, its slack, and room for what no tick can see (a full collection of the cyclic
# garbage collector over the run's values); before the fix these programs ran 9 s to
# minutes against this budget. The bound is checked on the CPU time the run took, and the
# wall time only loosely: on a loaded 2-core machine (load average 12-20 while these tests
# were written) a process waits for a core longer than the budget itself.
BOUND_S = BUDGET_S + slack_s(BUDGET_S) + 0.6
WALL_BOUND_S = 4 * BOUND_S + 1.0
HUB_MAP = "map (\\x -> fetch (x) <- (h) -> (y)) (fetch ({handle: 'hub'}) -> (s))"


def hub_store(spokes: int) -> MemoryStore:
    """One hub with ``spokes`` out-edges: what one contributor feed can make."""
    s = MemoryStore()
    s.put_nodes([Node("hub", "hub")] + [Node(f"s{i}", f"spoke {i}") for i in range(spokes)])
    s.put_edges(Edge("hub", "HasPart", f"s{i}", 0.5) for i in range(spokes))
    return s


def bounded_run(store: Any, program: str, **limits: Any) -> tuple[float, dict | RQLLimitError]:
    """Run a program: the CPU seconds it took (the wall time is checked here, loosely), and
    the answer or the limit error it stopped with."""
    t0, c0 = time.perf_counter(), time.thread_time()
    try:
        out: dict | RQLLimitError = rql.execute(
            store, program, limits={"time_budget_s": BUDGET_S, **limits})
    except RQLLimitError as err:
        out = err
    wall = time.perf_counter() - t0
    assert wall < WALL_BOUND_S + limits.get("time_budget_s", BUDGET_S), (program, wall)
    return time.thread_time() - c0, out


def says_which_bound(out: dict | RQLLimitError) -> bool:
    if isinstance(out, RQLLimitError):
        return any(b in out.message for b in ("rql_time_budget_s", "rql_memory_budget_bytes",
                                              "more memory than the graph store allows"))
    return out["truncated"] and ("rql_time_budget_s" in out["reason"]
                                 or "limit" in out["reason"])


@pytest.fixture(scope="module")
def hub() -> MemoryStore:
    return hub_store(2000)


@pytest.mark.parametrize("wrap", [False, True], ids=["memory", "memory-protocol"])
@pytest.mark.parametrize("program", [HUB_MAP, f"take 400 ({HUB_MAP})",
                                     f"count (flatten ({HUB_MAP}))"])
def test_a_hubs_neighbourhood_per_element_stops_in_time(hub, wrap, program) -> None:
    """The issue's program: 2,000 spokes x 2,000 took 9 s against a 0.2 s budget."""
    store = ProtocolOnly(hub) if wrap else hub
    elapsed, out = bounded_run(store, program)
    assert elapsed < BOUND_S, (elapsed, out)
    assert says_which_bound(out), out


def test_the_memory_budget_stops_a_run_that_matches_too_much(hub) -> None:
    elapsed, out = bounded_run(hub, HUB_MAP, time_budget_s=30.0,
                               memory_budget_bytes=8 * 1024 * 1024)
    assert isinstance(out, RQLLimitError), out
    assert "8 MiB (rql_memory_budget_bytes)" in out.message
    assert elapsed < 5.0


def doubling(kind: str, times: int) -> str:
    seed = "'abcdefgh'" if kind == "string" else "[1, 2, 3, 4, 5, 6, 7, 8]"
    lines = [f"d0 := {seed}"] + [f"d{i} := d{i - 1} + d{i - 1}" for i in range(1, times + 1)]
    return "\n".join(lines + [f"length d{times}"])


@pytest.mark.parametrize("kind", ["string", "list"])
def test_doubling_hits_the_memory_budget(kind) -> None:
    """Before: 1 GiB of string in 1.3 s, 134M list items in 1.5 s; now the value budget
    (1 MiB here) stops it before the value is made."""
    store = MemoryStore()
    assert rql.execute(store, doubling(kind, 4))["result"] == 8 * 16
    elapsed, out = bounded_run(store, doubling(kind, 40), memory_budget_bytes=1 << 20)
    assert isinstance(out, RQLLimitError), out
    assert "1 MiB (rql_memory_budget_bytes)" in out.message
    assert elapsed < BOUND_S


def test_a_list_of_one_list_many_times_is_not_compared_for_free(hub) -> None:
    """``ys == ys`` over N references to one list of N walks N * N keys."""
    program = ("xs := fetch ({handle: 'hub'}) -> (s)\nys := map (\\x -> xs) xs\n"
               "[ys == ys, count (distinct ys)]")
    elapsed, out = bounded_run(hub, program)
    assert elapsed < BOUND_S and says_which_bound(out), out


def test_function_calls_count_as_work() -> None:
    """``t f x := f (f x)`` nested 22 times calls the lambda 4M times, with no list in
    sight: every call is a unit of work."""
    program = "t f x := f (f x)\n" + "t (" * 22 + "\\y -> y + 1" + ")" * 22 + " 0"
    elapsed, out = bounded_run(MemoryStore(), program)
    assert isinstance(out, RQLLimitError) and "rql_time_budget_s" in out.message, out
    assert elapsed < BOUND_S
    assert rql.execute(MemoryStore(), "t f x := f (f x)\nt (t (\\y -> y + 1)) 0")["result"] == 4


def test_integers_stay_within_64_bits() -> None:
    store = MemoryStore()
    assert rql.execute(store, "4294967296 * 2147483647")["result"] == 4294967296 * 2147483647
    for program in ("x := 4294967296\nx * x * x", "9223372036854775807 + 1",
                    "- (0 - 9223372036854775807 - 1)"):
        with pytest.raises(RQLLimitError, match="64 bits"):
            rql.execute(store, program)
    with pytest.raises(RQLLimitError, match="64 bits") as info:
        rql.prepare("1 + 9999999999999999999")  # 19 digits, past 2**63 - 1
    assert info.value.column == 5


def test_budget_reports_and_slack() -> None:
    b = Budget(10.0, 1 << 20)
    b.charge(1 << 19)
    assert b.used_bytes == 1 << 19
    with pytest.raises(RQLLimitError, match="1 MiB"):
        b.charge(1 << 20)
    assert slack_s(0.2) == SLACK_MIN_S and slack_s(5.0) == 0.5
    assert 9.0 < b.remaining_s() <= 10.0 + slack_s(10.0)


def test_the_setting_reaches_the_run() -> None:
    from engine.settings import Settings

    s = Settings(rql_memory_budget_bytes=4096)
    assert rql.limits_from(None, s).memory_budget_bytes == 4096
    with pytest.raises(RQLLimitError, match="rql_memory_budget_bytes"):
        rql.execute(MemoryStore(), doubling("string", 12), settings=s)


# -- generated hostile programs over generated graphs -----------------------------------------

SOURCES = [  # each gives a list of nodes, so every wrap below is well typed
    "fetch (a) -[*1..{k}]- ()",
    "fetch ({{handle: 'hub'}}) -> (s)",
    "fetch (x) <- () -> ()",
    "fetch (v)",
]
WRAPS = [
    "{src}",
    "map (\\x -> fetch (x) -[*1..{k}]- (z)) ({src})",
    "map (\\x -> {src}) ({src})",
    "flatten (map (\\x -> {src}) ({src}))",
    "sort_by 'handle' (flatten (map (\\x -> {src}) ({src})))",
    "distinct (map (\\x -> {src}) ({src}))",
    "count (filter (\\x -> x in ({src})) ({src}))",
]


@st.composite
def hostile(draw: st.DrawFn) -> tuple[MemoryStore, str]:
    spokes = draw(st.integers(50, 1500))
    extra = draw(st.integers(0, 4))  # edges among the spokes: many long paths
    s = hub_store(spokes)
    s.put_edges(Edge(f"s{i}", "SimilarTo", f"s{(i + k) % spokes}", 0.5)
                for i in range(spokes) for k in range(1, extra + 1))
    k = draw(st.integers(1, 6))
    src = draw(st.sampled_from(SOURCES)).format(k=k)
    program = draw(st.sampled_from(WRAPS)).format(src=src, k=k)
    if draw(st.booleans()):
        program = f"count ({program})"
    return s, program


@settings(max_examples=12, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(hostile())
def test_generated_hostile_programs_stay_within_bounds(case: tuple[MemoryStore, str]) -> None:
    store, program = case
    elapsed, out = bounded_run(store, program, memory_budget_bytes=16 * 1024 * 1024)
    assert elapsed < BOUND_S, (program, elapsed)
    if isinstance(out, RQLLimitError) or out["truncated"]:
        assert says_which_bound(out), (program, out)


# -- the Bolt backend (ArcadeDB over Bolt): fetches run as Cypher, the same bounds hold ----------


def test_bounds_hold_on_bolt(bolt_store) -> None:
    """The hub program on Bolt runs as one fused Cypher query (LIMIT $cap, the rest of the
    budget as the transaction timeout); its rows count as work and memory, so the run ends
    with a limit error that names the bound (time, our memory budget, or the server's own
    memory bound for a query), near the budget; doubling needs no fetch at all."""
    spokes = 40
    bolt_store.put_nodes([Node("hub", "hub")]
                         + [Node(f"s{i}", f"spoke {i}") for i in range(spokes)])
    bolt_store.put_edges(Edge("hub", "HasPart", f"s{i}", 0.5) for i in range(spokes))
    t0 = time.perf_counter()
    full = rql.execute(bolt_store, f"count (flatten ({HUB_MAP}))",
                       limits={"time_budget_s": 60.0})
    full_s = time.perf_counter() - t0  # one round trip of the same fused query
    assert full["result"] == spokes * (spokes - 1)
    t0 = time.perf_counter()
    _, out = bounded_run(bolt_store, HUB_MAP, time_budget_s=1.0, memory_budget_bytes=32 * 1024)
    elapsed = time.perf_counter() - t0
    assert isinstance(out, RQLLimitError) and says_which_bound(out), out
    # ArcadeDB ignores the transaction timeout; the run stops waiting for the rows at its
    # deadline all the same (rql/cypher_run.py), however long the round trip (full_s)
    assert elapsed < 1.0 + slack_s(1.0) + 1.0, (elapsed, full_s, out)
    elapsed, out = bounded_run(bolt_store, doubling("string", 40), memory_budget_bytes=1 << 20)
    assert isinstance(out, RQLLimitError) and "1 MiB" in out.message


def test_long_runs_take_turns() -> None:
    """With one long-run turn (as the API server sets it), a second slow program waits for
    it within its own deadline, and the turn is free again once the first run ends."""
    from rql.budget import configure_long_runs

    slow = "t f x := f (f x)\n" + "t (" * 24 + "\\y -> y + 1" + ")" * 24 + " 0"
    outcomes: dict[str, Any] = {}

    def first() -> None:
        try:
            rql.execute(MemoryStore(), slow, limits={"time_budget_s": 3.0})
        except RQLLimitError as err:
            outcomes["first"] = err.message

    configure_long_runs(1)
    try:
        t = threading.Thread(target=first)
        t.start()
        deadline = time.monotonic() + 10
        while budget._long_now[0] == 0:  # wait until the first run holds the turn
            assert time.monotonic() < deadline, "the first run never took a long-run turn"
            time.sleep(0.01)
        with pytest.raises(RQLLimitError, match="for a turn among the long-running"):
            rql.execute(MemoryStore(), slow, limits={"time_budget_s": 0.2})
        t.join()
        assert "rql_time_budget_s" in outcomes["first"]
        with pytest.raises(RQLLimitError, match="plus 0.05 s of slack"):  # its turn now
            rql.execute(MemoryStore(), slow, limits={"time_budget_s": 0.2})
    finally:
        configure_long_runs(None)
