"""Benchmark: the producer side of an embedded WordNet ingest (read WordNet -> feeds, then
parse + validate + KB submit), in CPU seconds, best of ``--repeat`` runs, next to the floor
(networkx ``add_edges_from`` of the feeds' edges) measured in the same runs.

Why apart from ``bench/ingest_wordnet.py``: on a shared machine one run's CPU figures move by
10-20 %, more than a producer change; here each figure is the best of several runs, and with
``--baseline DIR`` (another checkout, e.g. ``git archive REV | tar -x -C DIR``) the two trees
run alternately, each run in a fresh process, so both see the same load.

    .venv/bin/python bench/wordnet_producer.py [--limit N] [--repeat 3] [--baseline DIR] [--json]
"""

from __future__ import annotations

import argparse
import gc
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent


def measure(tree: Path, limit: int | None) -> dict[str, float | int]:
    """One run in this process, with the modules of ``tree``: CPU seconds of each stage."""
    sys.path.insert(0, str(tree))
    import networkx as nx

    from engine.kb import KB
    from ingest import wordnet
    from ingest.parser import submit_feeds

    cpu = time.process_time
    gc.collect()
    gc.disable()  # as engine.perf.gc_paused, which older trees may not have
    try:
        c0 = cpu()
        feeds = list(wordnet.wordnet_feeds(limit=limit))
        read = cpu() - c0
        with tempfile.TemporaryDirectory(prefix="robobrain-producer-") as tmp:
            kb = KB(Path(tmp) / "kb.sqlite")
            c1 = cpu()
            for i in range(0, len(feeds), 8):  # as bench/ingest_wordnet.py submits
                submit_feeds(kb, feeds[i : i + 8])
            submit = cpu() - c1
            kb.close()
        edges = [(e["src"], e["dst"], e["type"], {"e": e}) for f in feeds for e in f["edges"]]
        c2 = cpu()
        nx.MultiDiGraph().add_edges_from(edges)
        floor = cpu() - c2
    finally:
        gc.enable()
    return {"read_cpu_s": read, "submit_cpu_s": submit, "floor_cpu_s": floor,
            "feeds": len(feeds), "edges": len(edges)}


def run_tree(tree: Path, limit: int | None) -> dict[str, Any]:
    """``measure`` in a fresh process (so two trees' modules never mix)."""
    cmd = [sys.executable, __file__, "--worker", str(tree)]
    if limit is not None:
        cmd += ["--limit", str(limit)]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return json.loads(out.stdout.splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--limit", type=int, default=None, help="only the first N synsets")
    ap.add_argument("--repeat", type=int, default=3, help="runs per tree (best is kept)")
    ap.add_argument("--baseline", type=Path, default=None,
                    help="another checkout to run alternately with this one")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    ap.add_argument("--worker", type=Path, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker is not None:
        print(json.dumps(measure(args.worker, args.limit)))
        return
    if args.repeat < 1:
        sys.exit("--repeat must be at least 1")
    trees = {"this tree": ROOT}
    if args.baseline is not None:
        if not (args.baseline / "ingest" / "wordnet.py").exists():
            sys.exit(f"{args.baseline} is not a checkout of this project (no ingest/wordnet.py)")
        trees = {"baseline": args.baseline.resolve(), "this tree": ROOT}
    runs: dict[str, list[dict[str, Any]]] = {name: [] for name in trees}
    for _ in range(args.repeat):
        for name, tree in trees.items():
            runs[name].append(run_tree(tree, args.limit))
    result: dict[str, Any] = {}
    for name, rs in runs.items():
        best = {k: min(r[k] for r in rs) for k in ("read_cpu_s", "submit_cpu_s", "floor_cpu_s")}
        best["producer_cpu_s"] = min(r["read_cpu_s"] + r["submit_cpu_s"] for r in rs)
        best.update(feeds=rs[0]["feeds"], edges=rs[0]["edges"], tree=str(trees[name]))
        result[name] = best
    if args.json:
        print(json.dumps(result))
        return
    for name, b in result.items():
        print(f"{name} ({b['tree']}): {b['feeds']} feeds, {b['edges']:,} edges; CPU, best of "
              f"{args.repeat}: read {b['read_cpu_s']:.2f}s | parse+validate+KB "
              f"{b['submit_cpu_s']:.2f}s | producer {b['producer_cpu_s']:.2f}s | floor "
              f"{b['floor_cpu_s']:.2f}s -> producer {b['producer_cpu_s'] / b['floor_cpu_s']:.2f}x "
              "floor")
    if "baseline" in result:
        a, b = result["baseline"], result["this tree"]
        print(f"this tree / baseline: read {b['read_cpu_s'] / a['read_cpu_s']:.2f} | "
              f"parse+validate+KB {b['submit_cpu_s'] / a['submit_cpu_s']:.2f} | producer "
              f"{b['producer_cpu_s'] / a['producer_cpu_s']:.2f}")


if __name__ == "__main__":
    main()
