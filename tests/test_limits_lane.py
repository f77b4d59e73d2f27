"""The RQL slow lane (api/rql_lane.py): long runs are handed over (rql/budget.py) to a
separate process and keep their budget; large programs are parsed there and their rejection
cached here; large feeds are parsed and stored there, so the event loop answers probes while
they are; a lane that dies leaves the server answering."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient
from fixtures_api import KEYS, assert_envelope, seed, start_server, stop_server

import rql
from api.app import create_app
from api.runtime import open_engine
from engine.runtime import Engine
from engine.settings import Settings
from rql.budget import Handover, hand_over_after, run_from


def doubling(n: int) -> str:
    """A program that applies ``+1`` 2**n times (n=13: about 0.1 s), touching no graph."""
    return "t f x := f (f x)\n" + "t (" * n + "\\y -> y + 1" + ")" * n + " 0"


FLOOD = "\n".join(f"x{i} := {i}" for i in range(7000)) + "\nnope"  # 96 KB, fails analysis


def until_lane(post, program: str, timeout: float = 90.0) -> httpx.Response:
    """Send ``program`` until the slow lane answers it (the lane starts on the first long
    run, in the background)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        r = post(program)
        assert r.status_code == 200, r.text
        if r.json()["stats"].get("lane"):
            return r
        time.sleep(0.3)
    raise AssertionError(f"the slow lane did not answer within {timeout:.0f} s")


def test_handover_is_on_cpu_time_and_run_from_keeps_the_first_start() -> None:
    store_settings = Settings(data_dir=Path("/nonexistent"), starter_knowledge="none")
    from engine.memory import MemoryStore

    store = MemoryStore()
    limits = rql.limits_from(None, store_settings)
    with hand_over_after(0.005), pytest.raises(Handover):
        rql.execute(store, doubling(13), limits=limits)
    with hand_over_after(None):  # no lane: the run goes on
        assert rql.execute(store, doubling(8), limits=limits)["result"] == 256
    with hand_over_after(5.0):  # a short run is never handed over
        assert rql.execute(store, doubling(4), limits=limits)["result"] == 16
    # a run counted from a start 10 s ago has no budget left: truncated or a limit error
    with run_from(time.perf_counter() - 10), pytest.raises(rql.RQLLimitError) as err:
        rql.execute(store, doubling(13), limits=limits)
    assert "rql_time_budget_s" in str(err.value)


def test_long_programs_run_in_the_lane_with_their_budget(tmp_path: Path) -> None:
    """Against a real server: a long program is answered by the lane (the same answer), a
    new text that runs long is handed over mid-run, a 96 KB program that fails analysis is
    rejected there with the caller's line numbers and then answered from the cache, a
    program past its budget stops within budget plus slack, and programs that make millions
    of values leave the event loop answering probes."""
    data = tmp_path / "lane"
    eng = Engine(Settings(data_dir=data, starter_knowledge="none"))
    seed(eng)
    eng.close()
    proc, url = start_server(data, env={"ROBOBRAIN_RQL_TIME_BUDGET_S": "3.0",
                                        "ROBOBRAIN_ANONYMOUS_ROLE": "read"})
    try:
        with httpx.Client(base_url=url, timeout=60) as h:
            def post(program: str) -> httpx.Response:
                return h.post("/rql", json={"program": program})

            assert until_lane(post, doubling(12)).json()["result"] == 4096
            # a text never seen: it starts here and is handed over past 10 ms of CPU
            r = post("# new\n" + doubling(12))
            assert r.json()["result"] == 4096 and r.json()["stats"].get("lane") is True
            # a quick query stays here
            r = post("fetch ({handle: 'cup'}) -> ['IsTypeOf'] -> (v)")
            assert [n["handle"] for n in r.json()["result"]] == ["drinking_vessel.n.01"]
            assert "lane" not in r.json()["stats"]
            # the graph in the lane is the server's: the hub's 120 spokes counted there
            spokes = doubling(12)[:-2] + " (count (fetch ({handle: 'hub'}) <- (s)))"
            r = post(spokes)
            assert r.json()["result"] == 4096 + 120 and r.json()["stats"].get("lane") is True
            err = assert_envelope(post("# flood\n" + FLOOD), 422, "rql_analysis")
            assert err["details"]["line"] == 7002
            t0 = time.perf_counter()
            again = post("# flood\n" + FLOOD)
            assert again.status_code == 422 and time.perf_counter() - t0 < 0.5
            assert again.json() == {"error": err}
            # /rql/explain of a new large text: checked in the lane, rejection cached here
            explained = h.post("/rql/explain", json={"program": "# explain\n" + FLOOD})
            assert assert_envelope(explained, 422, "rql_analysis")["details"]["line"] == 7002
            t0 = time.perf_counter()
            assert post("# explain\n" + FLOOD).status_code == 422
            assert time.perf_counter() - t0 < 0.5
            ok = h.post("/rql/explain", json={"program": "# long\n" * 700 + "fetch (v)"})
            assert ok.status_code == 200 and ok.json()["plan"]
            t0 = time.perf_counter()
            slow = assert_envelope(post(doubling(26)), 422, "rql_limit")
            took = time.perf_counter() - t0
            # programs that make millions of lists: in the server, the collector's passes
            # over them stopped the event loop (probes of 204 and 264 ms, against 30 ms)
            lists = "t f x := f (f x)\n" + "t (" * 22 + "\\y -> [y, y]" + ")" * 22 + " 0"
            answers: list[int] = []
            runner = threading.Thread(target=lambda: answers.extend(
                httpx.post(url + "/rql", json={"program": f"# {i}\n{lists}"},
                           timeout=60).status_code for i in range(3)))
            probes = []
            runner.start()
            while runner.is_alive():
                t1 = time.perf_counter()
                assert h.get("/healthz").status_code == 200
                probes.append(time.perf_counter() - t1)
                time.sleep(0.01)
            runner.join()
    finally:
        stop_server(proc)
    assert answers == [422, 422, 422]
    assert len(probes) >= 20 and max(probes) < 0.15, sorted(probes)[-5:]
    assert "rql_time_budget_s" in slow["message"]
    assert took < 3.0 + 0.3 + 1.5, took  # budget, slack, and a margin for a loaded machine


def big_feed(n: int) -> bytes:
    return json.dumps({
        "source": "big-lab",
        "nodes": [{"handle": f"b{i}", "name": f"big {i}", "props": {"note": "x" * 40}}
                  for i in range(n)],
        "edges": [{"src": f"b{i}", "type": "IsTypeOf", "dst": f"b{(i + 1) % n}"}
                  for i in range(n)]}).encode()


def test_the_loop_answers_while_a_large_feed_is_parsed(tmp_path: Path) -> None:
    """A 10 MB feed is parsed and stored in the lane: /healthz answers in milliseconds
    meanwhile (parsed in a worker thread of the server, the collector's passes over its
    objects stopped the event loop for 250-400 ms at a time); the feed is stored once, and
    a bad one is refused as before."""
    data = tmp_path / "feeds"
    eng = Engine(Settings(data_dir=data, starter_knowledge="none"))
    seed(eng)
    eng.close()
    # no builder in this server: what is measured is the parse, not the build after it
    proc, url = start_server(data, env={"ROBOBRAIN_API_KEYS": json.dumps(KEYS),
                                        "ROBOBRAIN_ANONYMOUS_ROLE": "read",
                                        "ROBOBRAIN_BUILDER_MODE": "external"})
    body = big_feed(60_000)  # 10 MB: its parse outlasts the stalls it checks for (5 MB took
    # 0.27 s in a CI rehearsal once the bulk check got faster: about the 250 ms bound)
    headers = {"X-API-Key": "contrib-key", "Content-Type": "application/json"}
    try:
        with httpx.Client(base_url=url, timeout=120) as h:
            until_lane(lambda p: h.post("/rql", json={"program": p}), doubling(12))
            answers: list[httpx.Response] = []
            poster = threading.Thread(target=lambda: answers.append(
                httpx.post(url + "/feeds", content=body, headers=headers, timeout=300)))
            latencies = []
            t0 = time.perf_counter()
            poster.start()
            while poster.is_alive():
                t1 = time.perf_counter()
                assert h.get("/healthz").status_code == 200
                latencies.append(time.perf_counter() - t1)
                time.sleep(0.01)
            took = time.perf_counter() - t0
            poster.join()
            again = h.post("/feeds", content=body, headers=headers)
            bad = h.post("/feeds", content=body.replace(b'"IsTypeOf"', b'"IsTypeOff"', 1),
                         headers=headers)
    finally:
        stop_server(proc)
    assert answers[0].status_code == 202, answers[0].text
    assert answers[0].json()["created"] == [True]
    assert again.status_code == 202 and again.json()["created"] == [False]
    assert again.json()["id"] == answers[0].json()["id"]
    err = assert_envelope(bad, 422, "invalid_feed")
    assert "IsTypeOf" in json.dumps(err)  # the closest known type
    assert took > 0.3, "the feed should have taken a while to parse"
    assert len(latencies) >= 5 and max(latencies) < 0.25, sorted(latencies)[-5:]


def test_a_lane_that_dies_leaves_the_server_answering(tmp_path: Path) -> None:
    settings = Settings(data_dir=tmp_path / "dies", starter_knowledge="none",
                        anonymous_role="read")
    eng = open_engine(settings)
    seed(eng)
    try:
        with TestClient(create_app(settings, eng), raise_server_exceptions=False) as c:
            def post(program: str) -> httpx.Response:
                return c.post("/rql", json={"program": program})

            until_lane(post, doubling(12))
            lane = c.app.state.service.lane
            os.kill(lane.pid, signal.SIGKILL)  # the lane this test's server started
            deadline = time.monotonic() + 10
            while lane.ready and time.monotonic() < deadline:
                time.sleep(0.05)
            assert lane.state == "off"
            r = post(doubling(12))  # answered here, with turns, not a 500
            assert r.status_code == 200 and r.json()["result"] == 4096
            assert "lane" not in r.json()["stats"]
        assert lane.state == "closed"
    finally:
        eng.close()
