"""Benchmark: all of WordNet 3.0 end to end (read -> parse/validate -> KB -> queue -> builder ->
memory store), next to the floor measured in the same run: networkx ``add_edges_from`` of the
same edge list. The memory snapshot is written after the batch and timed apart (end to end is
shown without and with it). Also rebuild and cold-start times (from snapshot, from replay).

``--per-record`` takes the reference path instead: every feed validated by the schema field by
field, every record through the builder's general merge path (what the fast paths replaced;
the snapshot is the same), for a before / after on one machine.

    .venv/bin/python bench/ingest_wordnet.py [--limit N] [--per-record] [--split] [--data-dir DIR]
        [--json]
    .venv/bin/python bench/ingest_wordnet.py --pipelined [--limit N]   # the command's path
"""

from __future__ import annotations

import argparse
import gc
import json
import multiprocessing as mp
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import networkx as nx

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from api.runtime import open_engine  # noqa: E402
from engine.perf import gc_paused  # noqa: E402
from engine.pipeline import ingest_pipelined  # noqa: E402
from engine.runtime import Engine  # noqa: E402
from engine.settings import Settings  # noqa: E402
from ingest import wordnet  # noqa: E402
from ingest.parser import submit_feeds  # noqa: E402

# Issue 15's goal for the embedded write path, in CPU seconds (the figure that compares on a
# shared machine): end to end within 3x the floor and at least 50,000 edges per second.
GOAL_RATIO = 3.0
GOAL_EDGES = 50_000


def peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def pipelined(data_dir: Path, limit: int | None) -> dict[str, float]:
    """What ``robobrain ingest wordnet`` runs (``engine.pipeline.ingest_pipelined``, the same
    submit and engine opener as the command): WordNet read and submitted here while a
    spawned builder worker applies the queue and saves the snapshot at the end. Returns the
    wall seconds until the last feed is applied and recorded (queryable: the sequential run's
    end to end) and until the command's end (snapshot written), the CPU seconds of both
    processes (the worker's start-up included) and the edges."""
    settings = Settings(data_dir=data_dir, starter_knowledge="none")
    c0, t0 = time.process_time(), time.monotonic()
    _, feeds = wordnet.counted_feeds(settings.wordnet_dir, limit=limit)  # as the command reads
    result = ingest_pipelined(settings, feeds, submit=submit_feeds, open_engine=open_engine)
    end = time.monotonic() - t0
    producer_cpu = time.process_time() - c0
    assert result.report is not None and result.report.rejected == 0, result
    assert result.applied_at is not None
    return {"applied_s": result.applied_at - t0, "end_s": end, "edges": result.edges,
            "producer_cpu_s": producer_cpu, "worker_cpu_s": result.worker_cpu_s,
            "worker_start_cpu_s": result.worker_start_cpu_s,
            "cpu_s": producer_cpu + result.worker_cpu_s}


def _pipelined_child(data_dir: Path, limit: int | None, out: Any) -> None:
    out.put(pipelined(data_dir, limit))


def pipelined_fresh(data_dir: Path, limit: int | None) -> dict[str, float]:
    """``pipelined`` in a freshly spawned process: it inherits none of this process's state."""
    ctx = mp.get_context("spawn")
    out = ctx.Queue()
    child = ctx.Process(target=_pipelined_child, args=(data_dir, limit, out))
    child.start()
    result = out.get()
    child.join()
    if child.exitcode:
        sys.exit(f"the pipelined run failed (exit code {child.exitcode})")
    return result


def _fresh_floor_child(limit: int | None, out: Any) -> None:
    feeds = list(wordnet.wordnet_feeds(limit=limit))
    edges = [(e["src"], e["dst"], e["type"], {"e": e}) for f in feeds for e in f["edges"]]
    gc.collect()
    with gc_paused():
        t0, c0 = time.perf_counter(), time.process_time()
        nx.MultiDiGraph().add_edges_from(edges)
        out.put((time.perf_counter() - t0, time.process_time() - c0))


def fresh_floor(limit: int | None) -> tuple[float, float]:
    """The floor in a freshly spawned process (seconds, CPU seconds), the same edges by
    their specs' handles: the reference for the pipelined run, which also runs fresh."""
    ctx = mp.get_context("spawn")
    out = ctx.Queue()
    child = ctx.Process(target=_fresh_floor_child, args=(limit, out))
    child.start()
    result = out.get()
    child.join()
    return result


def pipelined_only(data_dir: Path, limit: int | None, as_json: bool) -> None:
    """``--pipelined``: the command's pipelined ingest and the floor, each in a fresh process,
    twice in turn, best of each. Run after the sequential measurements in one process
    (gigabytes allocated and freed) they took 2-4x as long on this machine, the VM's memory
    reclaim and not the write path, so they have their own invocation."""
    floors, runs = [], []
    for i in range(2):
        floors.append(fresh_floor(limit))
        run_dir = data_dir / f"pipelined{i}"
        run_dir.mkdir()
        runs.append(pipelined_fresh(run_dir, limit))
    floor_s, floor_cpu = min(f[0] for f in floors), min(f[1] for f in floors)
    best = min(runs, key=lambda run: run["applied_s"])
    edges = int(best["edges"])
    r: dict[str, Any] = {**best, "floor_s": floor_s, "floor_cpu_s": floor_cpu,
                         "ratio_to_floor": best["applied_s"] / floor_s,
                         "ratio_with_snapshot_to_floor": best["end_s"] / floor_s,
                         "cpu_ratio_to_floor": best["cpu_s"] / floor_cpu,
                         "edges_per_s": edges / best["applied_s"],
                         "edges_per_cpu_s": edges / best["cpu_s"], "runs": runs}
    shutil.rmtree(data_dir, ignore_errors=True)
    if as_json:
        print(json.dumps(r))
        return
    each = " / ".join(f"{run['applied_s']:.2f}s ({run['end_s']:.2f}s)" for run in runs)
    print(f"pipelined, robobrain ingest wordnet's path (producer + spawned builder worker at "
          f"once), runs {each}: best {best['applied_s']:.2f}s wall until every feed is "
          f"applied for {edges:,} edges -> {r['edges_per_s']:,.0f} edges/s; "
          f"{best['end_s']:.2f}s with the snapshot written (the command's end)")
    print(f"  floor (fresh process, best of 2) {floor_s:.2f}s -> wall {r['ratio_to_floor']:.1f}x "
          f"the floor ({r['ratio_with_snapshot_to_floor']:.1f}x with the snapshot), on two cores")
    print(f"  CPU of both processes {best['cpu_s']:.2f}s (producer {best['producer_cpu_s']:.2f}s"
          f" + worker {best['worker_cpu_s']:.2f}s, its start-up {best['worker_start_cpu_s']:.2f}s"
          f" and the snapshot included) = "
          f"{r['cpu_ratio_to_floor']:.1f}x the floor's CPU ({floor_cpu:.2f}s), "
          f"{r['edges_per_cpu_s']:,.0f} edges per CPU second")
    goal = r["ratio_to_floor"] <= GOAL_RATIO and r["edges_per_s"] >= GOAL_EDGES
    print(f"  goal in wall time (<= {GOAL_RATIO:.0f}x the floor, >= {GOAL_EDGES:,} edges/s): "
          f"{'met' if goal else 'missed'}; in CPU seconds see the sequential run")


def adjacency_order(engine: Engine) -> tuple[list[int], list[int]]:
    """Per node, a hash of its out- and its in-neighbours with their edge types, in the
    adjacency's order (what a walk over the edges meets): a graph reloaded from the
    snapshot must give the replayed graph's orders back."""
    def per_node(adj: Any) -> list[int]:
        return [hash(tuple((b, tuple(keyed)) for b, keyed in nbrs.items()))
                for nbrs in adj.values()]
    store = engine.store
    return per_node(store.out_adjacency), per_node(store.in_adjacency)


def _time_builder_parts(engine: Engine) -> dict[str, float]:
    """Time (CPU) the parts of the drain that are not the builder's own per-record work,
    by wrapping this engine's KB and store methods (59 calls each: no measurable cost)."""
    parts = {"bodies read back (KB.queued)": ("kb", "queued"),
             "ops log + dequeue (KB.mark_applied)": ("kb", "mark_applied"),
             "store put_nodes": ("store", "put_nodes"), "store put_edges": ("store", "put_edges")}
    spent = dict.fromkeys(parts, 0.0)
    for name, (owner, method) in parts.items():
        target = getattr(engine, owner)
        inner = getattr(target, method)

        def timed(*args: Any, _inner: Any = inner, _name: str = name, **kw: Any) -> Any:
            c = time.process_time()
            try:
                return _inner(*args, **kw)
            finally:
                spent[_name] += time.process_time() - c

        setattr(target, method, timed)
    return spent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--limit", type=int, default=None, help="only the first N synsets")
    ap.add_argument("--data-dir", type=Path, default=None, help="default: a temporary dir")
    ap.add_argument("--per-record", action="store_true",
                    help="the reference path: schema validation and builder record by record")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    ap.add_argument("--pipelined", action="store_true",
                    help="only the pipelined run (producer + builder worker) and the floor, "
                         "each in a fresh process")
    ap.add_argument("--split", action="store_true",
                    help="also split the builder's CPU: bodies read back, store writes, ops log")
    args = ap.parse_args()
    data_dir = args.data_dir or Path(tempfile.mkdtemp(prefix="robobrain-bench-"))
    if data_dir.exists() and any(data_dir.iterdir()):
        sys.exit(f"{data_dir} is not empty: the benchmark needs a fresh data dir")
    settings = Settings(data_dir=data_dir, starter_knowledge="none")
    r: dict[str, float | int | str] = {"path": "per-record" if args.per_record else "fast"}
    bulk = not args.per_record
    if args.pipelined:
        if args.per_record or args.split:
            sys.exit("--pipelined runs the command's path: without --per-record or --split")
        return pipelined_only(data_dir, args.limit, args.json)

    # CPU seconds of this process next to each wall time: on a loaded machine (other jobs on
    # the cores) they move far less than wall times do.
    cpu = time.process_time
    t0, c0 = time.perf_counter(), cpu()
    with gc_paused():
        feeds = list(wordnet.wordnet_feeds(settings.wordnet_dir, limit=args.limit))
    r["read_s"], r["read_cpu_s"] = time.perf_counter() - t0, cpu() - c0
    n_edges_spec = sum(len(f["edges"]) for f in feeds)
    n_node_specs = sum(len(f["nodes"]) for f in feeds)

    engine = Engine(settings)
    engine.builder.bulk = bulk
    t1, c1 = time.perf_counter(), cpu()
    for i in range(0, len(feeds), 8):
        submit_feeds(engine.kb, feeds[i : i + 8], bulk=bulk)
    r["parse_kb_s"], r["parse_kb_cpu_s"] = time.perf_counter() - t1, cpu() - c1
    t2, c2 = time.perf_counter(), cpu()
    split = _time_builder_parts(engine) if args.split else None
    report = engine.drain(snapshot_when_idle=False)  # applied and recorded: queryable now
    split = dict(split) if split is not None else None  # the drain's (the timers stay on)
    r["build_s"], r["build_cpu_s"] = time.perf_counter() - t2, cpu() - c2
    r["total_s"], r["total_cpu_s"] = time.perf_counter() - t0, cpu() - c0
    t_snap, c_snap = time.perf_counter(), cpu()
    engine.save_snapshot()  # after the batch: a cache for the next start (the KB is the truth)
    r["snapshot_s"], r["snapshot_cpu_s"] = time.perf_counter() - t_snap, cpu() - c_snap
    r["total_with_snapshot_s"] = r["total_s"] + r["snapshot_s"]
    edges = engine.store.count_edges()
    r.update(feeds=len(feeds), nodes=engine.store.count_nodes(), edges=edges,
             edge_specs=n_edges_spec, node_specs=n_node_specs, ops=report.ops,
             rejected=report.rejected)
    r["edges_per_s"] = edges / r["total_s"]
    r["build_edges_per_s"] = edges / r["build_s"]
    r["peak_rss_mib"] = peak_rss_mib()

    # The floor: networkx add_edges_from of the same (src, dst, type, attrs) list.
    edge_list = [(e.src, e.dst, e.type, {"e": e}) for e in engine.store.iter_edges()]
    gc.collect()
    with gc_paused():  # the floor gets the same GC treatment as the pipeline
        t3, c3 = time.perf_counter(), cpu()
        g = nx.MultiDiGraph()
        g.add_edges_from(edge_list)
        r["floor_s"], r["floor_cpu_s"] = time.perf_counter() - t3, cpu() - c3
    r["ratio_total_to_floor"] = r["total_s"] / r["floor_s"]
    r["ratio_total_with_snapshot_to_floor"] = r["total_with_snapshot_s"] / r["floor_s"]
    r["ratio_build_to_floor"] = r["build_s"] / r["floor_s"]
    r["cpu_ratio_total_to_floor"] = r["total_cpu_s"] / r["floor_cpu_s"]
    r["cpu_ratio_total_with_snapshot_to_floor"] = (
        (r["total_cpu_s"] + r["snapshot_cpu_s"]) / r["floor_cpu_s"])
    r["cpu_ratio_build_to_floor"] = r["build_cpu_s"] / r["floor_cpu_s"]
    r["cpu_ratio_snapshot_to_floor"] = r["snapshot_cpu_s"] / r["floor_cpu_s"]
    r["edges_per_cpu_s"] = edges / r["total_cpu_s"]
    del g, edge_list

    t4 = time.perf_counter()
    engine.rebuild()
    r["rebuild_s"] = time.perf_counter() - t4
    engine.close()

    t5 = time.perf_counter()
    warm = Engine(settings)
    r["start_from_snapshot_s"] = time.perf_counter() - t5
    assert warm.loaded["from"] == "snapshot" and warm.store.count_edges() == edges
    reloaded = adjacency_order(warm)
    warm.close()
    warm.snapshot_path.unlink()
    t6 = time.perf_counter()
    cold = Engine(settings)
    r["start_from_replay_s"] = time.perf_counter() - t6
    assert cold.loaded["from"] == "replay" and cold.store.count_edges() == edges
    replayed = adjacency_order(cold)
    r["reload_order_differs_out"], r["reload_order_differs_in"] = (
        sum(a != b for a, b in zip(x, y, strict=True)) for x, y in zip(reloaded, replayed,
                                                                       strict=True))
    cold.close()
    r["kb_mib"] = (data_dir / "kb.sqlite").stat().st_size / 2**20
    r["peak_rss_mib"] = peak_rss_mib()
    del warm, cold, engine
    gc.collect()

    if args.data_dir is None:
        shutil.rmtree(data_dir)

    if args.json:
        print(json.dumps(r))
        return
    print(f"WordNet 3.0 ({r['path']} path): {r['feeds']} feeds, {r['nodes']:,} nodes, "
          f"{r['edges']:,} edges ({r['rejected']} rejected)")
    print(f"  read {r['read_s']:.2f}s | parse+validate+KB {r['parse_kb_s']:.2f}s | "
          f"builder {r['build_s']:.2f}s | total {r['total_s']:.2f}s | then the snapshot "
          f"{r['snapshot_s']:.2f}s")
    print(f"  CPU of this process: read {r['read_cpu_s']:.2f}s | parse+validate+KB "
          f"{r['parse_kb_cpu_s']:.2f}s | builder {r['build_cpu_s']:.2f}s | snapshot "
          f"{r['snapshot_cpu_s']:.2f}s | floor {r['floor_cpu_s']:.2f}s -> end to end "
          f"{r['cpu_ratio_total_to_floor']:.1f}x floor, {edges / r['total_cpu_s']:,.0f} edges "
          "per CPU second")
    print(f"  end to end: {r['edges_per_s']:,.0f} edges/s; builder alone "
          f"{r['build_edges_per_s']:,.0f} edges/s")
    print(f"  floor (networkx add_edges_from, same edges): {r['floor_s']:.2f}s -> "
          f"end-to-end {r['ratio_total_to_floor']:.1f}x floor "
          f"({r['ratio_total_with_snapshot_to_floor']:.1f}x with the snapshot), builder "
          f"{r['ratio_build_to_floor']:.1f}x floor")
    print(f"  CPU ratios to the floor: builder {r['cpu_ratio_build_to_floor']:.2f}x | snapshot "
          f"{r['cpu_ratio_snapshot_to_floor']:.2f}x | end to end "
          f"{r['cpu_ratio_total_to_floor']:.2f}x ({r['cpu_ratio_total_with_snapshot_to_floor']:.2f}x "
          f"with the snapshot)")
    goal = r["cpu_ratio_total_to_floor"] <= GOAL_RATIO and r["edges_per_cpu_s"] >= GOAL_EDGES
    print(f"  goal (end to end <= {GOAL_RATIO:.0f}x the floor and >= {GOAL_EDGES:,} edges per CPU "
          f"second): {'met' if goal else 'missed'} ({r['cpu_ratio_total_to_floor']:.2f}x, "
          f"{r['edges_per_cpu_s']:,.0f}; at 3x the floor end to end may take "
          f"{GOAL_RATIO * r['floor_cpu_s']:.2f}s CPU, it took {r['total_cpu_s']:.2f}s)")
    print(f"  rebuild {r['rebuild_s']:.2f}s | cold start from snapshot "
          f"{r['start_from_snapshot_s']:.2f}s | from replay {r['start_from_replay_s']:.2f}s")
    print(f"  nodes whose out / in edges come in another order from the snapshot than from a "
          f"replay: {r['reload_order_differs_out']:,} / {r['reload_order_differs_in']:,}")
    print(f"  peak RSS {r['peak_rss_mib']:.0f} MiB | KB {r['kb_mib']:.0f} MiB")
    if split is not None:
        rest = r["build_cpu_s"] - sum(split.values())
        parts = " | ".join(f"{name} {cpu:.2f}s" for name, cpu in split.items())
        print(f"  builder CPU split: {parts} | the rest (the feeds' records: nodes, edges, "
              f"merges, beliefs, ops) {rest:.2f}s")
        print(f"  builder records: {r['node_specs']:,} node specs, {r['edge_specs']:,} edge "
              f"specs -> {r['ops']:,} ops ({r['nodes']:,} new nodes, {r['edges']:,} new edges, "
              f"{r['ops'] - r['nodes'] - r['edges']:,} other: stored records changed)")


if __name__ == "__main__":
    main()
