"""The API as a real ``robobrain serve`` process on a loopback port, through the Python
client: one process, several worker processes that must agree, and the first start that
loads starter knowledge."""

from __future__ import annotations

import hashlib
import time
from pathlib import Path

import httpx
import pytest
from fixtures_api import KEYS, seed, start_server, stop_server

from api.cli import EXIT_FAILURE
from api.cli_serve import STARTER_META, load_starter_knowledge
from api.client import (
    AuthError,
    FeedRejected,
    NotFoundError,
    QueryError,
    RoboBrainClient,
    RoboBrainError,
)
from engine.runtime import Engine
from engine.settings import Settings

PNG = b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(16)
WORDNET = Path("/usr/share/wordnet/data.noun").exists()


def test_client_against_a_live_server(live_server: str) -> None:
    with RoboBrainClient(live_server) as rb:
        assert rb.ready()
        hits = rb.search("mug")
        assert {h.handle for h in hits if h.match == "exact"} == {"mug.n.01", "mug.n.04"}
        hood = rb.node("human")
        assert hood.counts["out"] == {"CanUse": 2}
        assert {e.dst for e in hood.edges} == {"cup", "mug.n.04"}
        before = next(e for e in hood.edges if e.dst == "cup").belief
        result = rb.feedback(edge=("human", "CanUse", "cup"), verdict="approve")
        assert result.status == "applied" and result.edge is not None
        assert result.edge.belief > before and result.edge.approvals == 1
        # the feed path: 202, then applied by the in-process builder
        (doc_id,) = rb.submit_feed({"source": "client", "nodes": [
            {"handle": "kettle", "name": "kettle"}, {"handle": "cup"}],
            "edges": [{"src": "kettle", "type": "SimilarTo", "dst": "cup"}]})
        assert rb.wait_feed(doc_id).status == "applied"
        assert rb.node("kettle").counts["out"] == {"SimilarTo": 1}
        media = rb.upload_media(PNG, filename="kettle.png")
        assert media.key == hashlib.sha256(PNG).hexdigest() and media.mime == "image/png"
        assert rb.media(media.key) == PNG
        # typed errors
        with pytest.raises(NotFoundError) as nf:
            rb.node("no.such.node")
        assert nf.value.status == 404 and nf.value.type == "not_found"
        with pytest.raises(FeedRejected) as bad:
            rb.submit_feed({"source": "x", "nodes": [{"handle": "a"}],
                            "edges": [{"src": "a", "type": "CanUze", "dst": "a"}]})
        assert bad.value.issues[0]["path"] == "edges.0.type"
        with pytest.raises(RoboBrainError) as e:
            rb.feedback(node="cup", verdict="maybe")
        assert e.value.status == 422
        stats = rb.stats()
        assert stats["nodes"] == 132 and stats["queued"] == 0
        # RQL through the client: typed answers, positioned errors, the saved library
        answer = rb.query("fetch ({handle: $h}) -> ['IsTypeOf'] -> (v)", h="mug.n.04")
        assert [n.handle for n in answer.nodes] == ["drinking_vessel.n.01"]
        assert answer.truncated is False and answer.raw["stats"]["values"] == 1
        assert rb.query("fetch (v)", limit=2).truncated is True
        assert rb.query("$limit + 1", params={"limit": 41}).value == 42
        with pytest.raises(QueryError) as qe:
            rb.query("x := 1\nfetch ({name: 'Human'}) -> ['CanUze'] -> (v)")
        assert (qe.value.line, qe.value.column) == (2, 29) and "^" in qe.value.excerpt
        rb.define("users n := fetch({name: n}) -> ['CanUse'] -> (v)")
        assert [d["name"] for d in rb.definitions()] == ["users"]
        assert sorted(n.handle for n in rb.query("users 'Human'").nodes) == ["cup", "mug.n.04"]
        assert "plan" in rb.explain("users 'Human'")
        rb.undefine("users")
        assert rb.definitions() == []


def test_keys_against_a_live_server(tmp_path: Path) -> None:
    import json

    data = tmp_path / "keyed"
    eng = Engine(Settings(data_dir=data, starter_knowledge="none"))
    seed(eng)
    eng.close()
    proc, url = start_server(data, env={"ROBOBRAIN_API_KEYS": json.dumps(KEYS)})
    try:
        with RoboBrainClient(url) as anon, RoboBrainClient(url, "contrib-key") as rb:
            assert anon.node("cup").node.name == "cup"
            with pytest.raises(AuthError) as e:
                anon.feedback(node="cup", verdict="approve")
            assert e.value.status == 401
            assert rb.feedback(node="cup", verdict="approve").node.approvals == 1
    finally:
        stop_server(proc)


def test_worker_processes_agree(tmp_path: Path) -> None:
    """Two server processes: one applies the queue, the other follows the KB."""
    data = tmp_path / "multi"
    eng = Engine(Settings(data_dir=data, starter_knowledge="none"))
    seed(eng)
    eng.close()
    proc, url = start_server(data, workers=2)
    try:
        with RoboBrainClient(url) as rb:
            builders: set[bool] = set()
            deadline = time.monotonic() + 30  # the second process may still be starting
            while builders != {True, False} and time.monotonic() < deadline:
                with httpx.Client(base_url=url) as h:  # a new connection: either process
                    r = h.get("/readyz")
                    if r.status_code == 200:
                        builders.add(r.json()["builder"])
            assert builders == {True, False}, "expected one builder and one follower"
            # writes through any process show their result, and every process sees them
            for i in range(4):
                r = rb.feedback(node="egg", verdict="approve")
                assert r.status == "applied" and r.node.approvals == i + 1
            (doc_id,) = rb.submit_feed({"source": "multi", "nodes": [{"handle": "whisk"}]})
            assert rb.wait_feed(doc_id).status == "applied"
            deadline = time.monotonic() + 5
            seen: set[tuple[int, bool]] = set()
            while time.monotonic() < deadline:
                seen = set()
                for _ in range(20):
                    with httpx.Client(base_url=url) as h:
                        egg = h.get("/nodes/egg").json()["node"]["approvals"]
                        whisk = h.get("/nodes/whisk").status_code == 200
                        seen.add((egg, whisk))
                if seen == {(4, True)}:
                    break
                time.sleep(0.1)
            assert seen == {(4, True)}
    finally:
        stop_server(proc)


@pytest.mark.skipif(not WORDNET, reason="WordNet 3.0 (wordnet-base) is not installed")
def test_first_start_loads_starter_knowledge_once(tmp_path: Path) -> None:
    settings = Settings(data_dir=tmp_path / "wn", starter_knowledge="wordnet",
                        starter_wordnet_limit=300)
    eng = Engine(settings)
    try:
        assert load_starter_knowledge(eng, settings) == "wordnet"
        nodes = eng.store.count_nodes()
        assert nodes > 300 and eng.kb.get_meta(STARTER_META) == "wordnet"
        assert load_starter_knowledge(eng, settings) is None  # second start: nothing to do
        assert eng.store.count_nodes() == nodes
    finally:
        eng.close()
    external = Settings(data_dir=tmp_path / "ext", starter_knowledge="wordnet",
                        starter_wordnet_limit=50, builder_mode="external")
    eng = Engine(external)
    try:  # an external worker builds: the server only queues the starter feeds
        assert load_starter_knowledge(eng, external) == "wordnet"
        assert eng.store.count_nodes() == 0 and eng.kb.queue_length() > 0
    finally:
        eng.close()
    none = Settings(data_dir=tmp_path / "empty", starter_knowledge="none")
    eng = Engine(none)
    try:
        assert load_starter_knowledge(eng, none) is None and eng.store.count_nodes() == 0
    finally:
        eng.close()


@pytest.mark.skipif(not WORDNET, reason="WordNet 3.0 (wordnet-base) is not installed")
def test_serve_on_a_fresh_data_dir_serves_wordnet(tmp_path: Path) -> None:
    proc, url = start_server(tmp_path / "fresh", env={
        "ROBOBRAIN_STARTER_KNOWLEDGE": "wordnet", "ROBOBRAIN_STARTER_WORDNET_LIMIT": "200"})
    try:
        with RoboBrainClient(url) as rb:
            assert rb.stats()["nodes"] > 200
            hits = rb.search("entity")
            assert hits and hits[0].handle == "entity.n.01"
    finally:
        out = stop_server(proc)
    assert "reading WordNet" in out and "first start" in out


def test_serve_exits_when_the_port_is_taken(tmp_path: Path) -> None:
    import os
    import socket
    import subprocess
    import sys

    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen()
    port = taken.getsockname()[1]
    env = {**os.environ, "ROBOBRAIN_DATA_DIR": str(tmp_path / "d"),
           "ROBOBRAIN_STARTER_KNOWLEDGE": "none"}
    try:
        for workers in ("1", "2"):
            proc = subprocess.run(
                [sys.executable, "-c", "from api.cli import app; app(prog_name='robobrain')",
                 "serve", "--port", str(port), "--workers", workers, "--log-level", "warning"],
                env=env, capture_output=True, text=True, timeout=120)
            said = " ".join(proc.stderr.split())  # the console wraps long lines
            assert proc.returncode == EXIT_FAILURE, (workers, proc.returncode, said)
            assert said.startswith(f"error: cannot listen on 127.0.0.1:{port}: Address already "
                                   "in use; stop the process that holds it or choose another "
                                   "--port"), (workers, said)
            assert "serving" not in said  # nothing was loaded or started
    finally:
        taken.close()
