"""Two API replicas (two ``robobrain serve`` processes on different ports, each with a data
dir of its own, as on two hosts) over one PostgreSQL KB: with the memory store each follows
the KB's applied log, with a Bolt server both read the one graph. A feed posted through one
is read through the other within the documented delay (docs/deploy.md: two sync intervals
plus the builder's apply time); the builder replica SIGKILLed, the other takes over and
nothing accepted is lost. The review books are one per deployment too (engine.books): a
definition saved through one replica answers on the other within two sync intervals, a feed
held by the builder and approved through the other replica is applied, and an empty answer
through one is on the other's work list."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import httpx
import pytest
from fixtures_api import ADMIN, start_server, stop_server
from fixtures_core import chain_feed

from api.client import RoboBrainClient, RoboBrainError
from engine.kb_protocol import open_kb

SYNC_S = 0.25  # the default ROBOBRAIN_SYNC_INTERVAL_S
# docs/deploy.md: visible on every replica within 2 sync intervals plus the apply time; the
# apply time of a small feed is well under a second, the rest is slack for a shared machine.
DELAY_S = 2 * SYNC_S + 2.5
KINDS = "kinds n := fetch ({handle: n}) -['IsTypeOf']-> (v)"
# breaks the golden answer of `kinds 'c0'` (c1 only): held by the builder until approved
BREAKS = {"source": "z", "nodes": [{"handle": "c0"}, {"handle": "z9"}],
          "edges": [{"src": "c0", "type": "IsTypeOf", "dst": "z9"}]}


def seen(rb: RoboBrainClient, handle: str) -> bool:
    answer = rb.query("fetch ({handle: $h}) -> ['IsTypeOf'] -> (v)", h=handle)
    return bool(answer.nodes)


def define_and_use(via: RoboBrainClient, other: RoboBrainClient) -> float:
    """Save a definition through ``via``; seconds until a program calling it answers on
    ``other`` (before that, ``other`` does not know the name: an analysis error)."""
    t0 = time.monotonic()
    via.define(KINDS)
    while time.monotonic() - t0 < 30:
        try:
            if [n.handle for n in other.query("kinds 'c0'").nodes] == ["c1"]:
                return time.monotonic() - t0
        except RoboBrainError as exc:
            assert exc.status == 422 and "unknown name 'kinds'" in exc.message, exc
        time.sleep(0.02)
    raise AssertionError("the other replica never knew the saved definition")


def held_and_approved_elsewhere(urls: list[str], builder: int) -> str:
    """Mark `kinds 'c0'` golden; a feed that breaks it is held by the builder replica and
    approved through the other one; returns its id once the builder has applied it."""
    other = urls[1 - builder]
    r = httpx.put(f"{urls[builder]}/golden/kinds_c0", json={"definition": "kinds",
                                                              "args": ["c0"]}, headers=ADMIN)
    assert r.status_code == 200, r.text
    doc_id = httpx.post(f"{other}/feeds", json=BREAKS, headers=ADMIN).json()["id"]
    deadline = time.monotonic() + 30
    while (doc := httpx.get(f"{other}/feeds/{doc_id}", headers=ADMIN).json())["status"] \
            == "queued":
        assert time.monotonic() < deadline, "the breaking feed stayed queued"
        time.sleep(0.02)
    assert doc["status"] == "held", doc
    holds = httpx.get(f"{other}/golden/holds", headers=ADMIN).json()["holds"]
    assert [h["doc_id"] for h in holds] == [doc_id]  # the builder's hold, seen over here
    r = httpx.post(f"{other}/feeds/{doc_id}/approve", headers=ADMIN)
    assert r.status_code == 200 and r.json()["released"] == "approved", r.text
    while (doc := httpx.get(f"{urls[builder]}/feeds/{doc_id}", headers=ADMIN).json()
           )["status"] == "queued":
        assert time.monotonic() < deadline, "the approved feed stayed queued"
        time.sleep(0.02)
    assert doc["status"] == "applied", doc  # not held again: the approval is the builder's
    return doc_id


def post_and_read(via: RoboBrainClient, other: RoboBrainClient, feed: dict) -> float:
    """Post through ``via``; seconds until ``other`` answers with the feed's first edge."""
    t0 = time.monotonic()
    via.submit_feed(feed)
    handle = feed["edges"][0]["src"]
    while time.monotonic() - t0 < 30:
        if seen(other, handle):
            return time.monotonic() - t0
        time.sleep(0.02)
    raise AssertionError(f"the other replica never answered with {handle}")


@pytest.mark.parametrize("graph", ["memory", "bolt"])
def test_two_replicas_over_one_postgresql_kb(graph: str, postgres_url: str, tmp_path: Path,
                                             request: pytest.FixtureRequest) -> None:
    graph_url = ("memory" if graph == "memory"
                 else request.getfixturevalue("bolt_server").fresh_database("replicas"))
    env = {"ROBOBRAIN_KB": postgres_url, "ROBOBRAIN_GRAPH": graph_url,
           "ROBOBRAIN_SYNC_INTERVAL_S": str(SYNC_S), "ROBOBRAIN_RQL_SLOW_LANE": "false",
           "ROBOBRAIN_API_KEYS": json.dumps({ADMIN["X-API-Key"]: "admin"})}
    procs = [start_server(tmp_path / f"host-{k}", env=env) for k in "ab"]
    clients = [RoboBrainClient(url, ADMIN["X-API-Key"]) for _, url in procs]
    kb = open_kb(postgres_url, tmp_path / "client")
    try:
        delays = [post_and_read(clients[0], clients[1], chain_feed("a", 0)),
                  post_and_read(clients[1], clients[0], chain_feed("b", 100))]
        print(f"{graph}: post -> read on the other replica {delays[0]:.2f} s, {delays[1]:.2f} s")
        assert max(delays) < DELAY_S, delays
        builder = kb.builder_lease()
        assert builder is not None and builder.pid in {p.pid for p, _ in procs}
        defined = define_and_use(clients[0], clients[1])
        print(f"{graph}: definition saved -> used on the other replica {defined:.2f} s")
        assert defined < DELAY_S, defined
        held_and_approved_elsewhere([url for _, url in procs],
                                    next(k for k, (p, _) in enumerate(procs)
                                         if p.pid == builder.pid))
        empty = "fetch ({handle: 'nowhere'}) -['IsTypeOf']-> (v)"
        assert clients[0].query(empty).nodes == []
        gaps = httpx.get(f"{procs[1][1]}/gaps", headers=ADMIN).json()["gaps"]
        assert [g["asked"] for g in gaps if "nowhere" in g["program"]] == [1]  # one work list
        # The builder replica dies; the survivor takes the lease and applies what it accepts.
        dead = next(k for k, (p, _) in enumerate(procs) if p.pid == builder.pid)
        os.kill(procs[dead][0].pid, signal.SIGKILL)
        procs[dead][0].wait()
        alive = clients[1 - dead]
        ids = [doc_id for i in range(5)
               for doc_id in alive.submit_feed(chain_feed("c", 200 + 10 * i))]
        for doc_id in ids:
            assert alive.wait_feed(doc_id, timeout=30).status == "applied"
        assert seen(alive, "c240") and seen(alive, "c0") and seen(alive, "c100")
        assert kb.counts() == {"applied": 9} and kb.builder_lease().pid == procs[1 - dead][0].pid
    finally:
        kb.close()
        for c in clients:
            c.close()
        outs = [stop_server(p) for p, _ in procs]
    assert "Traceback" not in outs[1 - dead], outs[1 - dead][-3000:]
