"""The engine on the Bolt store: a WordNet slice ingested through the KB and the graph
builder gives the same graph as on the memory store; ``rebuild`` and every CLI command work
with ``--graph bolt://...`` (and with ROBOBRAIN_GRAPH)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from fixtures_core import chain_feed
from rql_conformance import canonical
from typer.testing import CliRunner

import rql
from api.cli import app
from engine.bolt import BoltStore
from engine.kb import KB
from engine.runtime import Engine
from engine.settings import Settings
from engine.store import graph_signature

WORDNET = Path("/usr/share/wordnet")
SLICE = 2000  # synsets: about 6,500 nodes and 7,500 edges


def _copy_kb(src: Path, dst: Path) -> Path:
    dst.mkdir(parents=True)
    for f in src.iterdir():
        if f.name.startswith("kb.sqlite"):
            shutil.copy(f, dst / f.name)
    return dst


@pytest.fixture(scope="module")
def wordnet_kb(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A data dir whose KB holds a WordNet slice, queued and not applied yet (each engine
    gets a copy, so both apply the very same documents, timestamps included)."""
    if not (WORDNET / "data.noun").exists():
        pytest.fail("WordNet 3.0 is missing: install the Debian package wordnet-base "
                    "(make setup does)")
    from ingest import wordnet
    from ingest.parser import submit_feeds

    d = tmp_path_factory.mktemp("wordnet_kb")
    kb = KB(d / "kb.sqlite")
    try:
        submit_feeds(kb, wordnet.wordnet_feeds(WORDNET, limit=SLICE, chunk_size=500))
    finally:
        kb.close()
    return d


@pytest.mark.slow
def test_wordnet_slice_gives_equal_graphs(bolt_server, tmp_path: Path, wordnet_kb: Path) -> None:
    base = {"starter_knowledge": "none", "wordnet_dir": WORDNET}
    url = bolt_server.fresh_database("wordnet_slice")  # no big delete afterwards
    memory = Engine(Settings(data_dir=_copy_kb(wordnet_kb, tmp_path / "m"), **base))
    bolt = Engine(Settings(data_dir=_copy_kb(wordnet_kb, tmp_path / "b"), graph=url, **base))
    try:
        assert bolt.store.kind == "bolt"
        rm, rb = memory.drain(), bolt.drain()
        assert (rm.applied, rm.rejected) == (rb.applied, rb.rejected) and rm.applied > 0
        assert memory.store.count_nodes() > 5000
        assert graph_signature(memory.store) == graph_signature(bolt.store)
        assert memory.store.counts_by_type() == bolt.store.counts_by_type()
        program = ("hyper := fetch ({name: 'entity'}) <-['IsTypeOf']- (v)\n"
                   "map (λu → fetch (u) <-['IsTypeOf']- (w)) hyper")
        a, b = rql.execute(memory.store, program), rql.execute(bolt.store, program)
        assert a["result"] and canonical(a["result"]) == canonical(b["result"])
    finally:
        memory.close()
        bolt.close()


@pytest.fixture
def cli(bolt_store: BoltStore, bolt_server, tmp_path: Path):
    runner = CliRunner()
    data = tmp_path / "data"

    def invoke(*args: str, env: dict | None = None, graph: bool = True):
        pre = ["--data-dir", str(data)] + (["--graph", bolt_server.url] if graph else [])
        result = runner.invoke(app, [*pre, *args], catch_exceptions=False, env=env)
        assert result.exit_code == 0, result.output
        return result

    invoke.data = data  # type: ignore[attr-defined]
    return invoke


def test_every_command_on_bolt(cli, bolt_server, tmp_path: Path) -> None:
    feeds = tmp_path / "feeds.jsonl"
    feeds.write_text("\n".join(json.dumps(chain_feed("s", i)) for i in range(4)))
    cli("ingest", str(feeds), "--no-apply")
    cli("worker")
    stats = json.loads(cli("stats", "--json").stdout)
    assert stats["store"] == "bolt" and (stats["nodes"], stats["edges"]) == (6, 5)
    assert stats["degree"]["max"] == 2 and stats["queued"] == 0
    cli("ingest", "wordnet", "--limit", "20")
    stats = json.loads(cli("stats", "--json").stdout)
    assert stats["nodes"] > 40 and "wordnet" in json.dumps(stats["nodes_by_source"])

    answer = json.loads(cli("query", "--json", "fetch ({handle: 'c0'}) -['IsTypeOf']-> (v)").stdout)
    assert [v["handle"] for v in answer["result"]] == ["c1"]
    explained = cli("query", "--explain", "fetch ({handle: 'c0'}) -['IsTypeOf']-> (v)").stdout
    assert "MATCH (n0:Node)-[r0:`IsTypeOf`]->(n1:Node)" in explained

    listed = json.loads(cli("feeds", "--json").stdout)
    assert {f["status"] for f in listed} == {"applied"}
    shown = json.loads(cli("feeds", "show", listed[0]["id"], "--json").stdout)
    assert shown["id"] == listed[0]["id"]
    why = json.loads(cli("explain", "c1", "--json").stdout)
    assert why and "c1" in json.dumps(why)
    cli("trust", "s", "0.9")
    assert "0.9" in cli("trust").stdout

    store = _bolt(bolt_server)
    before = graph_signature(store)
    store.close()
    cli("rebuild")
    after_store = _bolt(bolt_server)
    assert graph_signature(after_store) == before
    # the memory store, rebuilt from the same KB, is the same graph
    memory = Engine(Settings(data_dir=cli.data, starter_knowledge="none"))
    try:
        assert graph_signature(memory.store) == before
    finally:
        memory.close()
    # the graph URL from the environment (ROBOBRAIN_GRAPH), credentials apart
    store = _bolt(bolt_server)
    user, password = "root", bolt_server.url.split("//", 1)[1].split("@", 1)[0].split(":", 1)[1]
    env = {"ROBOBRAIN_GRAPH": "bolt://" + bolt_server.url.split("@", 1)[1],
           "ROBOBRAIN_GRAPH_USER": user, "ROBOBRAIN_GRAPH_PASSWORD": password}
    stats = json.loads(cli("stats", "--json", env=env, graph=False).stdout)
    assert stats["store"] == "bolt" and stats["nodes"] == store.count_nodes()
    store.close()
    after_store.close()


def _bolt(server) -> BoltStore:
    return BoltStore.from_url(server.url)


def test_unreachable_bolt_server_is_a_clear_error(tmp_path: Path) -> None:
    from engine.arcadedb import free_port

    result = CliRunner().invoke(app, ["--data-dir", str(tmp_path), "--graph",
                                      f"bolt://u:p@127.0.0.1:{free_port()}/db", "stats"])
    assert result.exit_code != 0
    assert "cannot reach the Bolt server" in str(result.exception or result.output)


def test_serve_on_bolt(bolt_store: BoltStore, bolt_server, tmp_path: Path) -> None:
    """``robobrain serve`` with ROBOBRAIN_GRAPH=bolt://...: the API answers from Neo4j's
    stand-in, RQL included (through the Cypher generator)."""
    from fixtures_api import seed, start_server, stop_server

    from api.client import RoboBrainClient

    data = tmp_path / "served"
    engine = Engine(Settings(data_dir=data, starter_knowledge="none", graph=bolt_server.url))
    try:
        seed(engine)
        nodes = engine.store.count_nodes()
    finally:
        engine.close()
    proc, url = start_server(data, env={"ROBOBRAIN_GRAPH": bolt_server.url})
    try:
        with RoboBrainClient(url) as rb:
            assert rb.ready()
            stats = rb.stats()
            assert stats["nodes"] == nodes and stats["store"] == "bolt"
            answer = rb.query("fetch ({handle: $h}) -> ['IsTypeOf'] -> (v)", h="mug.n.04")
            assert [n.handle for n in answer.nodes] == ["drinking_vessel.n.01"]
            assert {e.dst for e in rb.node("human").edges} == {"cup", "mug.n.04"}
    finally:
        out = stop_server(proc)
    assert "Traceback" not in out, out[-3000:]


def test_raw_driver_floor_writes_what_the_store_writes(bolt_store: BoltStore) -> None:
    """bench/bolt_bench.py's floor is only a fair floor if its plain ``UNWIND ... MERGE``
    statements store the very graph that put_nodes / put_edges store."""
    import importlib.util

    from engine.memory import MemoryStore
    from engine.model import Edge, Node

    path = Path(__file__).resolve().parent.parent / "bench" / "bolt_bench.py"
    spec = importlib.util.spec_from_file_location("bolt_bench", path)
    bench = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    spec.loader.exec_module(bench)  # type: ignore[union-attr]
    nodes = [Node(handle=f"n{i}", name=f"n {i}", type="Concept" if i % 2 else "Object",
                  props={"k": i, "tags": ["a", "b"], "deep": {"x": [1, 2]}}, sources=["s"])
             for i in range(7)]
    edges = [Edge(src=f"n{i}", type="IsTypeOf" if i % 2 else "HasPart", dst=f"n{i + 1}",
                  belief=0.25 * (i % 4), props={"w": i}) for i in range(6)]
    memory = MemoryStore()
    memory.put_nodes(nodes)
    memory.put_edges(edges)
    seconds = bench.raw_write(bolt_store, nodes, edges, batch=3)  # several batches each
    assert seconds > 0
    assert graph_signature(bolt_store) == graph_signature(memory)
    assert bolt_store.get_nodes(["n3"])["n3"] == nodes[3]
