"""POST /rql and /rql/explain: the paper's examples, positioned errors, limits, saved
definitions in scope, one route for every request, cached rejections, per-client limits,
probes that never wait, and (against a real server) an event loop that slow programs do
not block."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import pytest
from fastapi.testclient import TestClient
from fixtures_api import KEYS, assert_envelope, seed, start_server, stop_server

from api.app import create_app
from engine.runtime import Engine
from engine.settings import Settings


def rql(client: TestClient, program: str, **kw: Any) -> Any:
    return client.post("/rql", json={"program": program, **kw})


def test_rql_runs_the_papers_examples(client: TestClient) -> None:
    r = rql(client, "fetch(({name: 'Human'}) -> ['CanUse'] -> (v))")
    assert r.status_code == 200 and set(r.json()) == {"result", "truncated", "reason", "stats"}
    assert sorted(n["handle"] for n in r.json()["result"]) == ["cup", "mug.n.04"]
    r = rql(client, "objects := fetch({name: 'Human'}) → ['CanUse'] → (v)\n"
                    "affordances n := fetch({name: n}) → ['HasAffordance'] → (v)\n"
                    "map(λu → affordances u.name) objects")
    assert r.status_code == 200, r.text
    assert [[n["handle"] for n in xs] for xs in r.json()["result"]] == [["drinking"], []]
    r = rql(client, "fetch ({handle: $h}) -> ['IsTypeOf'] -> (v)", params={"h": "mug.n.04"})
    assert [n["handle"] for n in r.json()["result"]] == ["drinking_vessel.n.01"]


def test_rql_errors_are_positioned(client: TestClient) -> None:
    err = assert_envelope(rql(client, "x := 1\nfetch ({name: 'Human'}) -> ['CanUze'] -> (v)"),
                          422, "rql_analysis")
    d = err["details"]
    assert (d["line"], d["column"]) == (2, 29) and "CanUse" in d["hint"]
    assert d["excerpt"].split("\n")[1] == " " * 28 + "^" * 8
    err = assert_envelope(rql(client, "fetch (a) -> ['CanUse' -> (b)"), 400, "rql_syntax")
    assert err["details"]["line"] == 1 and err["details"]["expected"]
    err = assert_envelope(rql(client, "fetch ({handle: $h}) -> ['IsTypeOf'] -> (v)"), 422)
    assert "$h" in err["message"]
    assert_envelope(rql(client, "fetch (v)", limit=10**9), 422, "rql_limit")
    assert_envelope(client.post("/rql", json={"params": {}}), 422, "validation_error")


def test_rql_limits_say_truncated(client: TestClient) -> None:
    body = rql(client, "fetch (v)", limit=5).json()
    assert body["truncated"] is True and "limit" in body["reason"] and len(body["result"]) == 5


def test_rql_saved_definitions_are_in_scope(client: TestClient) -> None:
    src = "affordances n := fetch({name: n}) -> ['HasAffordance'] -> (v)"
    assert client.put("/definitions/affordances", json={"source": src}).status_code == 200
    r = rql(client, "affordances 'cup'")
    assert [n["handle"] for n in r.json()["result"]] == ["drinking"]
    # a program's own definition replaces the saved one for that request
    r = rql(client, "affordances n := fetch({name: n}) -> ['IsTypeOf'] -> (v)\naffordances 'cup'")
    assert [n["handle"] for n in r.json()["result"]] == ["drinking_vessel.n.01"]
    # positions stay the caller's own, with the library ahead of the program
    err = assert_envelope(rql(client, "affordances 'cup'\nnope"), 422)
    assert err["details"]["line"] == 2
    # a definition that breaks the library is refused, and nothing is saved
    err = assert_envelope(client.put("/definitions/broken", json={
        "source": "broken n := fetch({name: n}) -> ['CanUze'] -> (v)"}), 422, "rql_analysis")
    assert client.get("/definitions").json()["definitions"][0]["name"] == "affordances"
    users = "users n := map(\\v -> affordances v.name) (fetch ({name: n}) -> ['CanUse'] -> (v))"
    assert client.put("/definitions/users", json={"source": users}).status_code == 200
    assert rql(client, "users 'Human'").status_code == 200
    assert_envelope(client.delete("/definitions/affordances"), 409, "conflict")
    assert client.delete("/definitions/users").status_code == 204
    assert client.delete("/definitions/affordances").status_code == 204
    assert_envelope(rql(client, "affordances 'cup'"), 422)


def test_rql_sees_feedback_right_away(client: TestClient) -> None:
    program = "map(\\r -> r.e.belief) (fetch (({handle: 'egg'}) -[e:'HasAttribute']-> (v)))"
    before = rql(client, program).json()["result"]
    client.post("/feedback", json={"target": {"src": "egg", "type": "HasAttribute",
                                              "dst": "fragile"}, "verdict": "approve"})
    after = rql(client, program).json()["result"]
    assert after[0] > before[0]


def test_rql_explain(client: TestClient) -> None:
    r = client.post("/rql/explain", json={"program": "fetch ({handle: $h}) -> ['IsTypeOf'] -> (v)"})
    assert r.status_code == 200 and "plan" in r.json() and "program" in r.json()
    assert_envelope(client.post("/rql/explain", json={"program": "fetch ("}), 400, "rql_syntax")


def test_one_implementation_of_post_rql(client: TestClient) -> None:
    """POST /rql is the route alone (no ASGI fast path beside it, issue 9): whatever the
    content type, the same answers and errors; what validation refuses, it refuses."""
    from api.routers import rql as rql_router

    assert not hasattr(rql_router, "FastRQL")
    route = {"content-type": "application/merge-patch+json"}
    cases = [
        {"program": "fetch ({handle: $h}) -> ['IsTypeOf'] -> (v)", "params": {"h": "cup"}},
        {"program": "fetch (v)", "limit": 3},
        {"program": "fetch ({name: 'Human'}) -> ['CanUze'] -> (v)"},
        {"program": "fetch ("},
        {"program": "fetch (v)", "limit": 10**9},
    ]
    for body in cases:
        a = client.post("/rql", json=body)
        b = client.post("/rql", content=json.dumps(body), headers=route)
        assert a.status_code == b.status_code, body
        ja, jb = a.json(), b.json()
        if "stats" in ja:
            ja["stats"].pop("elapsed_ms"), jb["stats"].pop("elapsed_ms")
        assert ja == jb, body
    assert_envelope(client.post("/rql", json={"program": 3}), 422, "validation_error")
    assert_envelope(client.post("/rql", json={"program": "1", "extra": 1}), 422)
    assert_envelope(client.post("/rql", json={"program": "1"}, headers={"X-API-Key": "bad"}),
                    401)


def test_rejected_programs_are_answered_from_the_cache(client: TestClient) -> None:
    """A large program that fails analysis is parsed once; sending it again costs a lookup
    (four clients resending one 96 KB program pushed /healthz to 1.2 s)."""
    program = "\n".join(f"x{i} := {i}" for i in range(6000)) + "\nnope"
    t0 = time.perf_counter()
    first = rql(client, program)
    first_s = time.perf_counter() - t0
    err = assert_envelope(first, 422, "rql_analysis")
    assert err["details"]["line"] == 6001
    t0 = time.perf_counter()
    again = rql(client, program)
    again_s = time.perf_counter() - t0
    assert again.status_code == 422 and again.json() == first.json()
    assert again_s < first_s / 4, (first_s, again_s)
    from api.routers.rql import Rejected, prepare

    with pytest.raises(Rejected):  # the cache holds the rejection itself
        prepare(client.app.state.service, program)
    # a syntax error too, and explain answers it from the same cache
    bad = "fetch (" + " " * 50_000
    assert_envelope(rql(client, bad), 400, "rql_syntax")
    assert_envelope(client.post("/rql/explain", json={"program": bad}), 400, "rql_syntax")
    # a program that fails only against the library is tried again once the library changes
    assert_envelope(rql(client, "later 'cup'"), 422)
    src = "later n := fetch({name: n}) -> ['HasAffordance'] -> (v)"
    assert client.put("/definitions/later", json={"source": src}).status_code == 200
    assert rql(client, "later 'cup'").status_code == 200


def test_readyz_never_waits_for_the_graph_lock(client: TestClient) -> None:
    """A build holds the write lock: /readyz and /healthz still answer at once."""
    service = client.app.state.service
    held, release = threading.Event(), threading.Event()

    def writer() -> None:
        with service.lock.write():
            held.set()
            release.wait(10)

    t = threading.Thread(target=writer)
    t.start()
    try:
        assert held.wait(5)
        t0 = time.perf_counter()
        r = client.get("/readyz")
        assert r.status_code == 200 and r.json()["nodes"] == 131
        assert client.get("/healthz").status_code == 200
        assert time.perf_counter() - t0 < 1.0
    finally:
        release.set()
        t.join()


def test_rate_limit_per_key_answers_429(tmp_path: Path) -> None:
    """Half a request per second (bursts of one): the second request in a row is refused
    with Retry-After, for this client only."""
    settings = Settings(data_dir=tmp_path / "rl", starter_knowledge="none", api_keys=KEYS,
                        anonymous_role="read", rate_limit_per_s=0.5)
    with TestClient(create_app(settings), raise_server_exceptions=False) as c:
        assert c.post("/rql", json={"program": "1"}).status_code == 200
        r = c.post("/rql", json={"program": "1"})
        err = assert_envelope(r, 429, "too_many_requests")
        assert r.headers["Retry-After"] in ("1", "2") and "RATE_LIMIT_PER_S" in err["message"]
        assert_envelope(c.get("/stats"), 429)  # every endpoint counts
        # another key has its own allowance; an unknown key shares the address's
        assert c.post("/rql", json={"program": "1"}, headers={"X-API-Key": "read-key"}
                      ).status_code == 200
        assert c.post("/rql", json={"program": "1"}, headers={"X-API-Key": "made-up"}
                      ).status_code == 429
        # probes are never limited
        assert all(c.get(p).status_code == 200 for p in ["/healthz", "/readyz"] * 10)


SLOW = "t f x := f (f x)\n" + "t (" * 24 + "\\y -> y + 1" + ")" * 24 + " 0"


def test_no_program_runs_on_the_event_loop(tmp_path: Path) -> None:
    """Against a real server: while slow programs run (first runs, salted with comments so
    that no cache knows them), /healthz answers in milliseconds; a second program of the
    same client over its RQL slots gets 429, another key is served."""
    data = tmp_path / "loop"
    eng = Engine(Settings(data_dir=data, starter_knowledge="none"))
    seed(eng)
    eng.close()
    keys = json.dumps({"k1": "read", "k2": "read"})
    proc, url = start_server(data, env={"ROBOBRAIN_RQL_TIME_BUDGET_S": "1.5",
                                        "ROBOBRAIN_RQL_MAX_CONCURRENT_PER_KEY": "2",
                                        "ROBOBRAIN_API_KEYS": keys,
                                        "ROBOBRAIN_ANONYMOUS_ROLE": "read"})
    try:
        with httpx.Client(base_url=url, timeout=30) as h:
            assert h.post("/rql", json={"program": "1 + 1"}).json()["result"] == 2
            slow_answers: list[httpx.Response] = []

            def slow(salt: int) -> None:
                with httpx.Client(base_url=url, timeout=30, headers={"X-API-Key": "k1"}) as c:
                    for _ in range(10):  # a probe below may hold a slot when this one arrives
                        r = c.post("/rql", json={"program": f"# salt {salt}\n{SLOW}"})
                        if r.status_code != 429:
                            break
                    slow_answers.append(r)

            threads = [threading.Thread(target=slow, args=(i,)) for i in range(2)]
            t0 = time.perf_counter()
            for t in threads:
                t.start()
            for _ in range(30):  # once both slow programs are in, a third one is refused
                over = h.post("/rql", json={"program": "1"}, headers={"X-API-Key": "k1"})
                if over.status_code == 429:
                    break
                time.sleep(0.05)
            other = h.post("/rql", json={"program": "fetch ({handle: 'cup'}) -> (v)"},
                           headers={"X-API-Key": "k2"})
            latencies = []
            while any(t.is_alive() for t in threads):
                t1 = time.perf_counter()
                assert h.get("/healthz").status_code == 200
                latencies.append(time.perf_counter() - t1)
                time.sleep(0.02)
            slow_s = time.perf_counter() - t0
            for t in threads:
                t.join()
    finally:
        stop_server(proc)
    assert slow_s > 1.0, "the slow programs should have overlapped the probes"
    assert [r.status_code for r in slow_answers] == [422, 422]
    assert all("rql_time_budget_s" in r.json()["error"]["message"] for r in slow_answers)
    assert_envelope(over, 429, "too_many_requests")
    assert over.headers["Retry-After"] == "1"
    assert other.status_code == 200
    assert len(latencies) >= 10 and max(latencies) < 0.5, latencies


def test_an_error_on_a_long_line_shows_a_window_of_it(client: TestClient) -> None:
    """The excerpt of a 60 KB one-line program is a window around the culprit, so an
    answer (and the cached rejection) stays small."""
    program = "x := [" + "1, " * 15_000 + "nope]"
    err = assert_envelope(rql(client, program), 422, "rql_analysis")
    text, caret = err["details"]["excerpt"].split("\n")
    assert len(text) <= 200 and text.startswith("…") and text.endswith("nope]")
    assert text[caret.index("^"):caret.index("^") + 4] == "nope"
