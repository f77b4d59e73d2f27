"""Two API replicas (two ``robobrain serve`` processes on different ports, each with a data
dir of its own, as on two hosts) over one PostgreSQL KB: with the memory store each follows
the KB's applied log, with a Bolt server both read the one graph. A feed posted through one
is read through the other within the documented delay (docs/deploy.md: two sync intervals
plus the builder's apply time); the builder replica SIGKILLed, the other takes over and
nothing accepted is lost."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest
from fixtures_api import start_server, stop_server
from fixtures_core import chain_feed

from api.client import RoboBrainClient
from engine.kb_protocol import open_kb

SYNC_S = 0.25  # the default ROBOBRAIN_SYNC_INTERVAL_S
# docs/deploy.md: visible on every replica within 2 sync intervals plus the apply time; the
# apply time of a small feed is well under a second, the rest is slack for a shared machine.
DELAY_S = 2 * SYNC_S + 2.5


def seen(rb: RoboBrainClient, handle: str) -> bool:
    answer = rb.query("fetch ({handle: $h}) -> ['IsTypeOf'] -> (v)", h=handle)
    return bool(answer.nodes)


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
           "ROBOBRAIN_SYNC_INTERVAL_S": str(SYNC_S), "ROBOBRAIN_RQL_SLOW_LANE": "false"}
    procs = [start_server(tmp_path / f"host-{k}", env=env) for k in "ab"]
    clients = [RoboBrainClient(url) for _, url in procs]
    kb = open_kb(postgres_url, tmp_path / "client")
    try:
        delays = [post_and_read(clients[0], clients[1], chain_feed("a", 0)),
                  post_and_read(clients[1], clients[0], chain_feed("b", 100))]
        print(f"{graph}: post -> read on the other replica {delays[0]:.2f} s, {delays[1]:.2f} s")
        assert max(delays) < DELAY_S, delays
        builder = kb.builder_lease()
        assert builder is not None and builder.pid in {p.pid for p, _ in procs}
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
        assert kb.counts() == {"applied": 7} and kb.builder_lease().pid == procs[1 - dead][0].pid
    finally:
        kb.close()
        for c in clients:
            c.close()
        outs = [stop_server(p) for p, _ in procs]
    assert "Traceback" not in outs[1 - dead], outs[1 - dead][-3000:]
