"""Benchmark: the Bolt graph store next to the memory store, measured in the same run.

    .venv/bin/python bench/bolt_bench.py [--limit N] [--bolt-url URL] [--repeat R] [--json]

Without ``--bolt-url`` a local ArcadeDB with its Bolt plugin is started (engine/arcadedb.py,
the server the tests use); with it, any Bolt server (Neo4j 5), whose :Node graph is
cleared. A WordNet 3.0 slice (``--limit`` synsets) is measured three ways:

1. ingest through the engine (KB -> queue -> graph builder -> store), the same KB
   documents on both stores: edges/s, and the two graphs are checked equal;
2. bulk writes of the finished records straight into each store (put_nodes / put_edges),
   and the floor: the same records written by plain batched ``UNWIND ... MERGE``
   statements through the neo4j driver (``raw_write``), same server, same run, printed as
   engine-ingest/raw and bulk-put/raw (``--write-only`` stops after these);
3. RQL latency of the queries of bench/rql_bench.py on sampled start nodes: memory
   (interpreter), bolt (Cypher generator: one round trip per fetch, fused map), and bolt
   through the GraphStore protocol only (the interpreter's matcher, a round trip per step),
   with the answers checked equal to memory's.

Every figure is printed with its ratio to the memory store's. ArcadeDB is a stand-in for
Neo4j here: its absolute speed says little about a Neo4j deployment; the round-trip counts
and the memory ratios are what the design is judged by.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from rql_bench import QUERIES, samples  # noqa: E402  (the same queries as the RQL bench)

import rql  # noqa: E402
from engine.bolt import NODE_LABEL, BoltStore, _chunks, edge_row, node_row, rel_type  # noqa: E402
from engine.kb import KB  # noqa: E402
from engine.memory import MemoryStore  # noqa: E402
from engine.perf import gc_paused  # noqa: E402
from engine.runtime import Engine  # noqa: E402
from engine.settings import Settings  # noqa: E402
from engine.store import graph_signature  # noqa: E402
from ingest import wordnet  # noqa: E402
from ingest.parser import submit_feeds  # noqa: E402


class ProtocolOnly:
    """The Bolt store without ``run_cypher``: RQL then walks it through the protocol."""

    def __init__(self, store: BoltStore) -> None:
        self._store = store
        self.calls = 0

    def __getattr__(self, name: str) -> Any:
        if name == "run_cypher":
            raise AttributeError(name)
        attr = getattr(self._store, name)
        if callable(attr):
            def counted(*a: Any, **k: Any) -> Any:
                self.calls += 1
                return attr(*a, **k)
            return counted
        return attr


class _WriteOnly(Exception):
    """Ends the measurements after the writes (``--write-only``)."""


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def canonical(v: Any) -> Any:
    if isinstance(v, list):
        return sorted((canonical(x) for x in v), key=lambda x: json.dumps(x, sort_keys=True))
    if isinstance(v, dict):
        return {k: canonical(x) for k, x in v.items() if k != "stats"}
    return v


def comparable(query: str, answer: dict) -> Any:
    """What must be equal across stores: the answer, except that a ranking cut among equal
    beliefs may keep different (equally ranked) paths, so there the beliefs and lengths."""
    if "ranked" in query:
        return sorted((p["belief"], p["length"]) for p in answer["result"])
    return canonical(answer)


def submit_slice(data_dir: Path, limit: int) -> int:
    kb = KB(data_dir / "kb.sqlite")
    try:
        with gc_paused():
            subs = submit_feeds(kb, wordnet.wordnet_feeds(limit=limit, chunk_size=500))
    finally:
        kb.close()
    return len(subs)


def copy_kb(src: Path, dst: Path) -> Path:
    dst.mkdir(parents=True, exist_ok=True)
    for f in src.iterdir():
        if f.name.startswith("kb.sqlite"):
            shutil.copy(f, dst / f.name)
    return dst


def ingest(settings: Settings) -> tuple[Engine, float]:
    engine = Engine(settings)
    t0 = time.perf_counter()
    engine.drain()
    return engine, time.perf_counter() - t0


def bulk_write(store: Any, nodes: list, edges: list) -> float:
    store.clear()
    t0 = time.perf_counter()
    store.put_nodes(nodes)
    store.put_edges(edges)
    return time.perf_counter() - t0


def raw_write(store: BoltStore, nodes: list, edges: list, batch: int = 1000) -> float:
    """The floor: the same nodes and edges (the same property maps) written by plain batched
    ``UNWIND ... MERGE`` statements through the driver, one transaction per batch, with the
    handle constraint in place and none of the store's bookkeeping (no reads, no checks)."""
    store.clear()
    node_rows = [{"handle": n.handle, "props": node_row(n)} for n in nodes]
    by_type: dict[str, list[dict]] = {}
    for e in edges:
        by_type.setdefault(rel_type(e.type), []).append(
            {"src": e.src, "dst": e.dst, "props": edge_row(e)})
    t0 = time.perf_counter()
    with store.driver.session(database=store.database) as s:
        for rows in _chunks(node_rows, batch):
            s.execute_write(lambda tx, rows=rows: tx.run(
                f"UNWIND $rows AS r MERGE (n:{NODE_LABEL} {{handle: r.handle}}) SET n += r.props",
                rows=rows).consume())
        for rel, typed in by_type.items():
            for rows in _chunks(typed, batch):
                s.execute_write(lambda tx, rows=rows, rel=rel: tx.run(
                    f"UNWIND $rows AS r MATCH (a:{NODE_LABEL} {{handle: r.src}}) "
                    f"MATCH (b:{NODE_LABEL} {{handle: r.dst}}) MERGE (a)-[e:{rel}]->(b) "
                    "SET e += r.props", rows=rows).consume())
    return time.perf_counter() - t0


def latencies(fn: Callable[[], Any], repeat: int) -> list[float]:
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) * 1000)
    return out


def pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--limit", type=int, default=3000, help="WordNet synsets (default 3000)")
    ap.add_argument("--bolt-url", default=None, help="a Bolt server instead of ArcadeDB")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each query per sample")
    ap.add_argument("--samples", type=int, default=20, help="start nodes per query")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    ap.add_argument("--write-only", action="store_true",
                    help="measure the write path only (ingest, bulk put, raw floor), no RQL")
    args = ap.parse_args()

    tmp = Path(tempfile.mkdtemp(prefix="robobrain-bolt-bench-"))
    server = None
    if args.bolt_url:
        url = args.bolt_url
    else:
        from engine.arcadedb import start_arcadedb

        log("starting ArcadeDB (Bolt) ...")
        server = start_arcadedb(tmp / "arcadedb", heap="2g")
        url = server.url
    r: dict[str, Any] = {"limit": args.limit, "server": "arcadedb" if server else url.split("@")[-1]}
    try:
        base = {"starter_knowledge": "none"}
        # JIT and caches of the server warm up on a small slice in a database of its own
        warm = tmp / "warm"
        warm.mkdir()
        submit_slice(warm, 200)
        warm_url = server.create_database("warmup") if server else url
        e, _ = ingest(Settings(data_dir=warm, graph=warm_url, **base))
        e.store.clear()
        e.close()

        log(f"submitting a WordNet slice of {args.limit} synsets to the KB ...")
        kb_dir = tmp / "kb"
        kb_dir.mkdir()
        r["feeds"] = submit_slice(kb_dir, args.limit)
        memory, t_mem = ingest(Settings(data_dir=copy_kb(kb_dir, tmp / "m"), **base))
        log(f"memory ingest: {t_mem:.2f} s; bolt ingest ...")
        bolt, t_bolt = ingest(Settings(data_dir=copy_kb(kb_dir, tmp / "b"), graph=url, **base))
        n_nodes, n_edges = memory.store.count_nodes(), memory.store.count_edges()
        r.update(nodes=n_nodes, edges=n_edges)
        r["graphs_equal"] = graph_signature(memory.store) == graph_signature(bolt.store)
        r["ingest_edges_per_s"] = {"memory": n_edges / t_mem, "bolt": n_edges / t_bolt}
        r["ingest_s"] = {"memory": t_mem, "bolt": t_bolt}

        log("bulk writes ...")
        nodes = list(memory.store.iter_nodes())
        edges = list(memory.store.iter_edges())
        scratch = BoltStore.from_url(server.create_database("bulk") if server else url)
        t_bm = bulk_write(MemoryStore(), nodes, edges)
        # Interleaved, best of two each: the first writes into a fresh database run slower
        # (its pages and the JIT warm up), which would favour whichever went second.
        # The first raw write goes into a fresh database, as the engine's ingest did: that
        # one is the ingest's floor.
        t_raw_fresh = t_raw = raw_write(scratch, nodes, edges)
        t_bb = bulk_write(scratch, nodes, edges)
        t_raw = min(t_raw, raw_write(scratch, nodes, edges))
        t_bb = min(t_bb, bulk_write(scratch, nodes, edges))
        scratch.clear()
        scratch.close()
        r["bulk_edges_per_s"] = {"memory": len(edges) / t_bm, "bolt": len(edges) / t_bb}
        r["raw_driver_s"] = {"fresh_db": t_raw_fresh, "best": t_raw}
        r["vs_raw_driver"] = {"ingest": t_bolt / t_raw_fresh, "bulk_put": t_bb / t_raw}

        if args.write_only:
            memory.close()
            bolt.close()
            raise _WriteOnly
        log("RQL latency ...")
        xs = samples(memory.store, args.samples)
        protocol = ProtocolOnly(bolt.store)  # type: ignore[arg-type]
        trips = {"n": 0}
        run_cypher = bolt.store.run_cypher

        def counting(*a: Any, **k: Any) -> Any:
            trips["n"] += 1
            return run_cypher(*a, **k)

        bolt.store.run_cypher = counting  # type: ignore[method-assign]
        r["queries"] = {}
        for name, program, kind in QUERIES:
            prep = rql.prepare(program)
            row: dict[str, Any] = {}
            for label, store in (("memory", memory.store), ("bolt", bolt.store),
                                 ("bolt_protocol", protocol)):
                times: list[float] = []
                trips["n"] = protocol.calls = 0
                answers = []
                for x in xs[kind]:
                    def run(s: Any = store, x: str = x, p: Any = prep) -> Any:
                        return rql.execute(s, p, params={"x": x})

                    run()  # warm
                    times += latencies(run, args.repeat)
                    answers.append(comparable(name, run()))
                calls = trips["n"] if label == "bolt" else protocol.calls
                row[label] = {"p50_ms": pct(times, 0.5), "p99_ms": pct(times, 0.99),
                              "round_trips": calls / ((args.repeat + 2) * len(xs[kind]))
                              if label != "memory" else 0}
                row[label + "_answers"] = answers
            row["equal"] = row["bolt_answers"] == row["memory_answers"] == \
                row["bolt_protocol_answers"]
            for label in ("memory", "bolt", "bolt_protocol"):
                del row[label + "_answers"]
            r["queries"][name] = row
        memory.close()
        bolt.close()
    except _WriteOnly:
        pass
    finally:
        if server is not None:
            server.stop()
        shutil.rmtree(tmp, ignore_errors=True)

    if args.json:
        print(json.dumps(r, indent=2))
        return
    ie, be = r["ingest_edges_per_s"], r["bulk_edges_per_s"]
    print(f"WordNet slice: {r['limit']} synsets, {r['nodes']:,} nodes, {r['edges']:,} edges, "
          f"{r['feeds']} feeds; Bolt server: {r['server']}")
    print(f"graphs equal after ingest (memory vs bolt): {'yes' if r['graphs_equal'] else 'NO'}")
    print(f"{'':28}{'memory':>12}{'bolt':>12}{'memory/bolt':>13}")
    print(f"{'ingest (engine), edges/s':28}{ie['memory']:>12,.0f}{ie['bolt']:>12,.0f}"
          f"{ie['memory'] / ie['bolt']:>12.1f}x")
    print(f"{'bulk put, edges/s':28}{be['memory']:>12,.0f}{be['bolt']:>12,.0f}"
          f"{be['memory'] / be['bolt']:>12.1f}x")
    raw = r["raw_driver_s"]
    print(f"raw driver floor (UNWIND ... MERGE, same nodes and edges): fresh database "
          f"{r['edges'] / raw['fresh_db']:,.0f} edges/s, best of two "
          f"{r['edges'] / raw['best']:,.0f} edges/s")
    print(f"engine ingest into bolt / raw (fresh database): {r['vs_raw_driver']['ingest']:.2f}x;"
          f" bulk put / raw (best of two each): {r['vs_raw_driver']['bulk_put']:.2f}x")
    if args.write_only:
        if not r["graphs_equal"]:
            sys.exit("the stores differ")
        return
    print()
    print(f"{'RQL p50 / p99 (ms)':18}{'memory':>16}{'bolt (Cypher)':>18}{'bolt/memory':>12}"
          f"{'protocol':>17}{'protocol/Cypher':>16}{'trips C/P':>11}  equal")
    for name, q in r["queries"].items():
        m, b, p = q["memory"], q["bolt"], q["bolt_protocol"]
        print(f"{name:18}{m['p50_ms']:>8.3f}/{m['p99_ms']:<7.3f}{b['p50_ms']:>9.2f}/"
              f"{b['p99_ms']:<8.2f}{b['p50_ms'] / m['p50_ms']:>11.0f}x{p['p50_ms']:>9.2f}/"
              f"{p['p99_ms']:<7.2f}{p['p50_ms'] / b['p50_ms']:>15.1f}x"
              f"{b['round_trips']:>6.1f}/{p['round_trips']:<5.1f} {'yes' if q['equal'] else 'NO'}")
    if not r["graphs_equal"] or not all(q["equal"] for q in r["queries"].values()):
        sys.exit("the stores differ")


if __name__ == "__main__":
    main()
