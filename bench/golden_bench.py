"""What the golden guard and the gap count cost (docs/golden.md), each beside its baseline in
the same run:

1. the builder's feeds/s with 0 golden queries (baseline), 5 and 20 in force, on the same
   seeded graph and the same feeds (each run in a fresh data dir);
2. a held feed: its apply + check + undo, beside applying it with no golden query;
3. POST /rql's gap count: ``api.gaps.observe`` per answer, beside the ``rql.execute`` it
   follows (an answered program and an empty one).

    .venv/bin/python bench/golden_bench.py [--feeds 600] [--goldens 5,20]
"""

from __future__ import annotations

import argparse
import random
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import rql  # noqa: E402
from api.gaps import observe  # noqa: E402
from api.runtime import open_engine  # noqa: E402
from engine.golden import KIND, golden_body  # noqa: E402
from engine.runtime import Engine  # noqa: E402
from engine.settings import Settings  # noqa: E402
from ingest.parser import submit_feeds  # noqa: E402

SEED_NODES = 2000
PROGRAM = "fetch ({handle: $h}) -['CanUse']-> (v)"


def seed_feeds() -> list[dict[str, Any]]:
    """2,000 objects in 100 feeds, each of 40 CanUse / IsTypeOf edges."""
    rng = random.Random(0)
    out = []
    for f in range(100):
        nodes = [{"handle": f"obj{k}"} for k in rng.sample(range(SEED_NODES), 40)]
        nodes += [{"handle": f"agent{f % 20}"}]
        edges = [{"src": f"agent{f % 20}", "type": "CanUse", "dst": n["handle"]}
                 for n in nodes[:20]]
        edges += [{"src": n["handle"], "type": "IsTypeOf", "dst": nodes[(i + 1) % 40]["handle"]}
                  for i, n in enumerate(nodes[20:40])]
        out.append({"source": f"seed{f % 5}", "nodes": nodes, "edges": edges})
    return out


def new_feeds(n: int) -> list[dict[str, Any]]:
    """Feeds that add IsTypeOf edges among objects and new parts: no golden answer moves."""
    rng = random.Random(1)
    out = []
    for i in range(n):
        a, b = (f"obj{k}" for k in rng.sample(range(SEED_NODES), 2))
        part = f"part{i}"
        out.append({"source": f"partner{i % 7}", "nodes": [{"handle": a}, {"handle": b},
                                                            {"handle": part}],
                    "edges": [{"src": a, "type": "IsTypeOf", "dst": b},
                              {"src": a, "type": "HasPart", "dst": part}]})
    return out


def fresh(root: Path, name: str, goldens: int) -> Engine:
    eng = open_engine(Settings(data_dir=root / name, starter_knowledge="none"))
    submit_feeds(eng.kb, seed_feeds())
    eng.drain()
    for g in range(goldens):
        agent = f"agent{g % 20}"
        answer = rql.execute(eng.store, PROGRAM, params={"h": agent})
        first = answer["result"][0]["handle"]
        body = golden_body(f"g{g}", PROGRAM, {"contains": first, "at_least": 5},
                           params={"h": agent}, user="bench", nonce=str(g))
        eng.kb.submit(KIND, body, source="bench")
    eng.drain()
    return eng


def ingest_rate(root: Path, goldens: int, feeds: list[dict[str, Any]], repeat: int = 3
                ) -> tuple[float, int]:
    """Best feeds/s of ``repeat`` fresh runs (the machine is shared), and the golden runs."""
    best, checked = 0.0, 0
    for r in range(repeat):
        eng = fresh(root, f"g{goldens}-{r}", goldens)
        try:
            submit_feeds(eng.kb, feeds)
            eng.guard.checked = 0
            t0 = time.perf_counter()
            report = eng.drain(snapshot_when_idle=False)
            dt = time.perf_counter() - t0
            assert report.held == 0 and report.applied == len(feeds), report
            best, checked = max(best, len(feeds) / dt), eng.guard.checked
        finally:
            eng.close()
    return best, checked


def held_cost(root: Path) -> tuple[float, float]:
    """Median ms to apply a golden-breaking feed with no golden (plain) and with one (held)."""
    plain, held = [], []
    for i in range(5):
        for guarded, out in ((False, plain), (True, held)):
            eng = fresh(root, f"h{i}{guarded}", 1 if guarded else 0)
            try:
                first = rql.execute(eng.store, PROGRAM, params={"h": "agent0"})["result"][0]
                bad = {"source": "painter", "nodes": [{"handle": "agent0"},
                                                      {"handle": f"new{i}"}],
                       "edges": [{"src": "agent0", "type": "CanUse", "dst": f"new{i}"}]}
                if guarded:  # a golden equal to the answer now: the new CanUse breaks it
                    ans = rql.execute(eng.store, PROGRAM, params={"h": "agent0"})
                    body = golden_body("eq", PROGRAM, {"equals": sorted(
                        v["handle"] for v in ans["result"])}, params={"h": "agent0"},
                        user="b", nonce="x")
                    eng.kb.submit(KIND, body, source="b")
                    eng.drain()
                assert first
                submit_feeds(eng.kb, [bad])
                t0 = time.perf_counter()
                report = eng.drain(snapshot_when_idle=False)
                out.append((time.perf_counter() - t0) * 1e3)
                assert report.held == (1 if guarded else 0), report
            finally:
                eng.close()
    return statistics.median(plain), statistics.median(held)


class _Service:
    """What api.gaps needs of the service: its settings and a cache (no server here)."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.cache: dict[str, Any] = {}


def gap_overhead(root: Path, n: int = 2000) -> dict[str, float]:
    """Microseconds per call: rql.execute (answered, empty) and observe after it."""
    eng = open_engine(Settings(data_dir=root / "gaps", starter_knowledge="none"))
    try:
        submit_feeds(eng.kb, seed_feeds())
        eng.drain()
        service = _Service(eng.settings)
        out: dict[str, float] = {}
        for label, h in (("answered", "agent3"), ("empty", "obj1")):
            params = {"h": h}
            answer = rql.execute(eng.store, PROGRAM, params=params)
            t0 = time.perf_counter()
            for _ in range(n):
                rql.execute(eng.store, PROGRAM, params=params)
            out[f"execute {label}"] = (time.perf_counter() - t0) / n * 1e6
            t0 = time.perf_counter()
            for _ in range(n):
                observe(service, PROGRAM, params, answer)
            out[f"observe {label}"] = (time.perf_counter() - t0) / n * 1e6
        service.cache["gaps"].close()
        return out
    finally:
        eng.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--feeds", type=int, default=600)
    ap.add_argument("--goldens", default="5,20")
    args = ap.parse_args()
    feeds = new_feeds(args.feeds)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        base, _ = ingest_rate(root, 0, feeds)
        print(f"builder, {args.feeds} feeds on a {SEED_NODES}-object graph:")
        print(f"  0 golden queries (baseline): {base:8.0f} feeds/s  (best of 3 runs each)")
        for g in (int(x) for x in args.goldens.split(",")):
            rate, checked = ingest_rate(root, g, feeds)
            print(f"  {g:2d} golden queries:            {rate:8.0f} feeds/s  "
                  f"({rate / base:.2f}x the baseline; {checked} golden runs)")
        plain, held = held_cost(root)
        print(f"a golden-breaking feed: applied with no golden query {plain:.2f} ms, "
              f"held (apply + check + undo) {held:.2f} ms ({held / plain:.1f}x), median of 5")
        gaps = gap_overhead(root)
        for label in ("answered", "empty"):
            ex, ob = gaps[f"execute {label}"], gaps[f"observe {label}"]
            print(f"POST /rql gap count, {label} answer: rql.execute {ex:.1f} us, then "
                  f"observe {ob:.1f} us ({ob / ex:.2f}x the execute)")


if __name__ == "__main__":
    main()
