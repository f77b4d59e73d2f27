"""Benchmark: the builder worker of ``robobrain ingest wordnet`` (engine/pipeline.py) in
parts, as CPU seconds of the worker process: its start-up (a spawned interpreter, the
engine's imports, the engine opened), the build, and the snapshot it writes at the end (with
its wall time and size), then the snapshot's load at the next start. Why CPU: this 2-core
machine is shared, so wall times are noise; CPU of one process compares, and ``--baseline
DIR`` runs another tree (e.g. ``git worktree add DIR COMMIT``) alternately with this one in
the same session, each run in fresh processes.

    .venv/bin/python bench/worker_parts.py [--limit N] [--runs 2] [--baseline DIR] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent

if __name__ in ("__main__", "__mp_main__"):  # as the command's main script (api.cli) is,
    import api.cli  # noqa: F401  which spawn runs again in the worker unless it is left out


def timed_open(settings: Any) -> Any:
    """The command's engine opener (``api.runtime.open_engine``), with its ``save_snapshot``
    timed: CPU and wall seconds of each save go to ``snapshot_times.json`` in the data dir."""
    from api.runtime import open_engine

    engine = open_engine(settings)
    inner = engine.save_snapshot
    out = Path(settings.data_dir) / "snapshot_times.json"

    def save() -> None:
        cpu, wall = time.process_time(), time.perf_counter()
        inner()
        cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
        times = json.loads(out.read_text()) if out.exists() else []
        times.append([cpu, wall])
        out.write_text(json.dumps(times))

    engine.save_snapshot = save  # type: ignore[method-assign]
    return engine


def one_run(data_dir: Path, limit: int | None) -> dict[str, float]:
    """One pipelined ingest into the empty ``data_dir`` (the command's function, its submit,
    this module's timed opener), then one load of the snapshot it wrote."""
    from engine.memory import MemoryStore
    from engine.perf import gc_paused
    from engine.pipeline import ingest_pipelined
    from engine.settings import Settings
    from ingest import wordnet
    from ingest.parser import submit_feeds

    me = __import__(Path(__file__).stem)  # the opener by this module's name, not __main__'s
    settings = Settings(data_dir=data_dir, starter_knowledge="none")
    cpu, wall = time.process_time(), time.monotonic()
    result = ingest_pipelined(settings, wordnet.wordnet_feeds(settings.wordnet_dir, limit=limit),
                              submit=submit_feeds, open_engine=me.timed_open)
    end = time.monotonic() - wall
    producer = time.process_time() - cpu
    assert result.report is not None and result.report.rejected == 0, result
    snaps = json.loads((data_dir / "snapshot_times.json").read_text())
    snap_cpu, snap_wall = snaps[-1]
    path = data_dir / "graph.snapshot"
    with gc_paused():
        store = MemoryStore()
        cpu = time.process_time()
        store.load_snapshot(path)
        load_cpu = time.process_time() - cpu
    assert store.count_edges() == result.edges
    return {"edges": result.edges, "end_s": end, "producer_cpu_s": producer,
            "worker_cpu_s": result.worker_cpu_s, "start_cpu_s": result.worker_start_cpu_s,
            "build_cpu_s": result.worker_cpu_s - result.worker_start_cpu_s - sum(
                c for c, _ in snaps),
            "snapshot_cpu_s": snap_cpu, "snapshot_wall_s": snap_wall, "snapshots": len(snaps),
            "snapshot_mb": path.stat().st_size / 1e6, "load_cpu_s": load_cpu}


def _child(tree: Path, limit: int | None) -> dict[str, float]:
    """``one_run`` in a fresh interpreter that imports the engine from ``tree``."""
    with tempfile.TemporaryDirectory(prefix="worker_parts_") as tmp:
        env = dict(os.environ, PYTHONPATH=str(tree))
        args = [sys.executable, __file__, "--one", str(Path(tmp) / "data")]
        if limit is not None:
            args += ["--limit", str(limit)]
        done = subprocess.run(args, env=env, capture_output=True, text=True, check=False)
        if done.returncode != 0:
            raise SystemExit(f"run under {tree} failed:\n{done.stderr}")
        return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--limit", type=int, default=None, help="synsets (default: all)")
    ap.add_argument("--runs", type=int, default=2, help="runs per tree, alternately")
    ap.add_argument("--baseline", type=Path, default=None, help="another tree to compare")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--one", type=Path, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one is not None:
        print(json.dumps(one_run(args.one, args.limit)))
        return
    trees = [("this code", ROOT)] + ([("baseline", args.baseline)] if args.baseline else [])
    rows: list[dict[str, Any]] = []
    for run in range(args.runs):
        for name, tree in trees:
            row = {"tree": name, "run": run + 1, **_child(tree, args.limit)}
            rows.append(row)
            if not args.json:
                print(f"{name:9s} run {run + 1}: start {row['start_cpu_s']:.2f} s, build "
                      f"{row['build_cpu_s']:.2f} s, snapshot {row['snapshot_cpu_s']:.2f} s CPU "
                      f"({row['snapshot_wall_s']:.2f} s wall, {row['snapshot_mb']:.1f} MB), "
                      f"worker {row['worker_cpu_s']:.2f} s; load {row['load_cpu_s']:.2f} s; "
                      f"producer {row['producer_cpu_s']:.2f} s; end {row['end_s']:.2f} s wall; "
                      f"{row['edges']:,} edges", flush=True)
    if args.json:
        print(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
