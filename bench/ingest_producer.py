"""Benchmark: the producer of ``robobrain ingest wordnet`` as the command runs it, in CPU
seconds by stage (read WordNet / validate / KB submit / the rest), this tree next to another
checkout, alternately, each run in a fresh process.

Why apart from ``bench/wordnet_producer.py`` (all feeds read first, then submitted 8 at a
time): the command reads the feeds lazily and submits them one by one while its builder
worker runs (``engine.pipeline.ingest_pipelined``), so each feed is freed after its submit
and the reader runs with the collector on between submits; that is the CPU the wall time of
the pipelined ingest waits for. Here ``ingest_pipelined`` runs with the KB's builder lease
held by another KB object of this process, so no worker is spawned (it would share the two
cores) and the producer's CPU is measured alone. The stages are timed by wrapping the feed
iterator, ``ingest.parser.fast_encoded`` (the bulk check, with the canonical JSON) and
``KB.submit_many`` (ids, seals, SQLite); "rest" is everything else of the call (freeing
each feed, the pipeline's own work). ``--count`` first counts the progress total as the
command does ("count": on the reader's ``WordNet`` where ``count_synsets`` takes one).

    .venv/bin/python bench/ingest_producer.py [--limit N] [--repeat 2] [--baseline DIR]
        [--count] [--json]

``DIR``: another checkout, e.g. ``git worktree add --detach /tmp/base REV``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
STAGES = ("count_cpu_s", "read_cpu_s", "validate_cpu_s", "kb_cpu_s", "rest_cpu_s",
          "producer_cpu_s")


def feeds_with_total(wordnet: Any, wordnet_dir: Path, limit: int | None) -> tuple[int, Any]:
    """The progress total and the feeds, as the command gets them: counted on the reader's
    own ``WordNet`` where the tree's ``count_synsets`` takes one (the files split once), else
    on a WordNet of its own (an older tree, as its command did)."""
    wn = wordnet.WordNet(wordnet_dir)
    try:
        total = wordnet.count_synsets(wn, limit=limit)
    except TypeError:  # count_synsets(dir) only
        return wordnet.count_synsets(wordnet_dir, limit=limit), wordnet.wordnet_feeds(
            wordnet_dir, limit=limit)
    return total, wordnet.iter_feeds(wn, limit=limit)


def measure(tree: Path, limit: int | None, count: bool) -> dict[str, float | int]:
    """One run in this process with the modules of ``tree``: CPU seconds of each stage
    (``count``: the progress total first, as the command counts it)."""
    sys.path.insert(0, str(tree))
    from api.runtime import open_engine
    from engine import kb as kb_module
    from engine.kb_protocol import open_kb
    from engine.pipeline import ingest_pipelined
    from engine.settings import Settings
    from ingest import parser, wordnet

    cpu = time.process_time
    spent = {"read": 0.0, "validate": 0.0, "kb": 0.0}

    def timed(name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def run(*args: Any, **kw: Any) -> Any:
            c = cpu()
            try:
                return fn(*args, **kw)
            finally:
                spent[name] += cpu() - c
        return run

    def read(feeds: Iterable[Any]) -> Iterator[Any]:
        it = iter(feeds)
        while True:
            c = cpu()
            try:
                feed = next(it)
            except StopIteration:
                spent["read"] += cpu() - c
                return
            spent["read"] += cpu() - c
            yield feed

    parser.fast_encoded = timed("validate", parser.fast_encoded)
    kb_module.KB.submit_many = timed("kb", kb_module.KB.submit_many)
    with tempfile.TemporaryDirectory(prefix="robobrain-producer-") as tmp:
        settings = Settings(data_dir=Path(tmp), starter_knowledge="none")
        builder = open_kb(settings.kb, Path(tmp))  # holds the lease: no worker is spawned
        builder.acquire_builder()
        c0 = cpu()
        if count:
            _, feeds = feeds_with_total(wordnet, settings.wordnet_dir, limit)
        else:
            feeds = wordnet.wordnet_feeds(settings.wordnet_dir, limit=limit)
        counted = cpu() - c0
        result = ingest_pipelined(settings, read(feeds), submit=parser.submit_feeds,
                                  open_engine=open_engine)
        total = cpu() - c0
        builder.close()
    if result.builder is None or not result.submitted:
        raise SystemExit("the producer did not run alone (a worker was started?)")
    return {"count_cpu_s": counted, "read_cpu_s": spent["read"],
            "validate_cpu_s": spent["validate"], "kb_cpu_s": spent["kb"],
            "rest_cpu_s": total - counted - spent["read"] - spent["validate"] - spent["kb"],
            "producer_cpu_s": total, "feeds": len(result.submitted)}


def run_tree(tree: Path, limit: int | None, count: bool) -> dict[str, Any]:
    """``measure`` in a fresh process (two trees' modules never mix)."""
    cmd = [sys.executable, __file__, "--worker", str(tree)]
    if limit is not None:
        cmd += ["--limit", str(limit)]
    if count:
        cmd.append("--count")
    out = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return json.loads(out.stdout.splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--limit", type=int, default=None, help="only the first N synsets")
    ap.add_argument("--repeat", type=int, default=2, help="runs per tree (best is kept)")
    ap.add_argument("--baseline", type=Path, default=None,
                    help="another checkout to run alternately with this one")
    ap.add_argument("--count", action="store_true",
                    help="also count the synsets first (the command's progress total)")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    ap.add_argument("--worker", type=Path, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker is not None:
        print(json.dumps(measure(args.worker, args.limit, args.count)))
        return
    if args.repeat < 1:
        sys.exit("--repeat must be at least 1")
    trees = {"this tree": ROOT}
    if args.baseline is not None:
        if not (args.baseline / "engine" / "pipeline.py").exists():
            sys.exit(f"{args.baseline} is not a checkout of this project with the pipelined "
                     "ingest (no engine/pipeline.py)")
        trees = {"baseline": args.baseline.resolve(), "this tree": ROOT}
    runs: dict[str, list[dict[str, Any]]] = {name: [] for name in trees}
    for _ in range(args.repeat):
        for name, tree in trees.items():
            runs[name].append(run_tree(tree, args.limit, args.count))
    result: dict[str, Any] = {}
    for name, rs in runs.items():
        best = min(rs, key=lambda r: r["producer_cpu_s"])
        result[name] = {**best, "tree": str(trees[name]), "runs": rs}
    if args.json:
        print(json.dumps(result))
        return
    for name, b in result.items():
        each = " / ".join(f"{r['producer_cpu_s']:.2f}" for r in b["runs"])
        print(f"{name} ({b['tree']}): {b['feeds']} feeds; producer CPU {each} s; best: count "
              f"{b['count_cpu_s']:.2f} | read {b['read_cpu_s']:.2f} | validate {b['validate_cpu_s']:.2f} | KB "
              f"{b['kb_cpu_s']:.2f} | rest {b['rest_cpu_s']:.2f} | producer "
              f"{b['producer_cpu_s']:.2f} s")
    if "baseline" in result:
        a, b = result["baseline"], result["this tree"]
        print("this tree / baseline (best runs): " + " | ".join(
            f"{k.removesuffix('_cpu_s')} {b[k] / a[k]:.2f}" for k in STAGES if a[k] > 0))


if __name__ == "__main__":
    main()
