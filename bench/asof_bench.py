"""As-of answer latency at several depths, beside a live query, in one run (docs/asof.md).

    nice -n 10 .venv/bin/python bench/asof_bench.py [--feeds 2000] [--every 200] [--repeat 5]

Builds a KB of ``--feeds`` synthetic feeds (10 nodes and 10 edges each, all of them tied to
one hub), then times one program on the live graph and as of positions at several depths
(10, 100, 1000 positions back, and the first) in three states of the as-of machinery:
*no snapshots* (the first question ever: a replay from position 0, writing the interval
snapshots as it passes them), *snapshots* (a new process: one snapshot load plus at most
``--every`` documents replayed) and *cached* (the LRU holds that graph). Medians of
``--repeat`` runs; ratios are to the live query measured in the same run.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import rql  # noqa: E402
from engine.asof import PastGraphs  # noqa: E402
from engine.runtime import Engine  # noqa: E402
from engine.settings import Settings  # noqa: E402

PROGRAM = "count (fetch ({name: 'hub'}) <- ['IsTypeOf'] - (v))"


def feed(i: int) -> dict:
    nodes = [{"handle": "hub", "name": "hub"}] + [
        {"handle": f"n{i}_{k}", "name": f"thing {i} {k}", "props": {"i": i}} for k in range(10)]
    edges = [{"src": f"n{i}_{k}", "type": "IsTypeOf", "dst": "hub"} for k in range(10)]
    return {"source": f"lab{i % 3}", "nodes": nodes, "edges": edges}


def timed(fn, repeat: int) -> float:
    """Median milliseconds of ``fn()`` over ``repeat`` runs (after one untimed warm-up run:
    the program's parse is cached by its text)."""
    fn()
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) * 1000)
    return statistics.median(out)


def row(eng: Engine, snapdir: Path, p: int, depth: int, every: int, repeat: int,
        live: float) -> str:
    """One line of the table: position ``p`` in the three states of the as-of machinery."""

    def cold() -> None:
        for f in snapdir.glob("*.snapshot"):
            f.unlink()
        rql.execute(PastGraphs(eng.kb, snapdir, every=every).graph(p), PROGRAM)

    t_cold = timed(cold, max(1, repeat // 2))
    PastGraphs(eng.kb, snapdir, every=every).prepare()
    replayed: list[int] = []

    def warm() -> None:
        past = PastGraphs(eng.kb, snapdir, every=every, cache_size=0)
        rql.execute(past.graph(p), PROGRAM)
        replayed.append(past.stats["replayed"])

    t_warm = timed(warm, repeat)
    cached = PastGraphs(eng.kb, snapdir, every=every)
    cached.graph(p)
    t_hit = timed(lambda: rql.execute(cached.graph(p), PROGRAM), repeat)
    return (f"{depth:>6} {p:>8} {t_cold:>16.1f} {t_warm:>13.1f} {max(replayed):>8} "
            f"{t_hit:>10.2f} {t_warm / live:>14.0f} {t_hit / live:>15.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--feeds", type=int, default=2000)
    ap.add_argument("--every", type=int, default=200, help="asof_snapshot_every")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        eng = Engine(Settings(data_dir=Path(tmp), starter_knowledge="none",
                              asof_snapshot_every=args.every))
        t0 = time.perf_counter()
        for start in range(0, args.feeds, 200):
            for i in range(start, min(start + 200, args.feeds)):
                eng.kb.submit("feed", feed(i), source=f"lab{i % 3}")
            eng.drain()
        last = eng.kb.last_applied_order()
        print(f"KB: {last} positions, graph {eng.store.count_nodes():,} nodes, "
              f"{eng.store.count_edges():,} edges (built in {time.perf_counter() - t0:.1f} s); "
              f"snapshot every {args.every}; program: {PROGRAM}")
        live = timed(lambda: rql.execute(eng.store, PROGRAM), args.repeat)
        print(f"live query: {live:.2f} ms\n")
        depths = [d for d in (10, 100, 1000) if d < last] + [last - 1]
        snapdir = Path(tmp) / "asof"
        print(f"{'depth':>6} {'position':>8} {'no snapshots ms':>16} {'snapshots ms':>13} "
              f"{'replayed':>8} {'cached ms':>10} {'x live (snap)':>14} {'x live (cache)':>15}")
        for depth in depths:
            print(row(eng, snapdir, last - depth, depth, args.every, args.repeat, live))
        eng.close()


if __name__ == "__main__":
    main()
