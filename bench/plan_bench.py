"""Planning + ranking the top three for one context vs the sampling alone (issue 10, sec. 7).

Starts a real ``robobrain serve`` on a temporary data dir, submits the world's object
attributes and TPP-layout parameters (seeded random weights for every attribute and
``any_object``, published as docs/learners.md says), then for contexts of the three task
classes times, in the same run:

- sample: ``sample_candidates`` alone (OMPL RRT-Connect + diversity, N candidates);
- plan: ``ManipulationPlanner.plan`` = RQL retrieval through the client + the same sampling +
  features and scores of every candidate + top three;
- cold: the first plan of a context, which also builds its pybullet scene.

    .venv/bin/python bench/plan_bench.py [--candidates 8] [--seeds 3]
"""

from __future__ import annotations

import argparse
import hashlib
import io
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from api.client import RoboBrainClient  # noqa: E402
from planners.manipulation import (  # noqa: E402
    ATTRIBUTES,
    DIM,
    TASK_CLASSES,
    Candidate,
    World,
    attribute_feed,
    make_context,
    sample_candidates,
    world_for,
)
from planners.manipulation.planner import ManipulationPlanner  # noqa: E402

LAYOUT = {"attributes": list(ATTRIBUTES), "phi_O": {"shape": [6, 6, 4]},
          "phi_E": {"dim": 75}, "features": "planners.manipulation"}


def serve(data: Path) -> tuple[subprocess.Popen, str]:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = {**os.environ, "ROBOBRAIN_DATA_DIR": str(data), "ROBOBRAIN_STARTER_KNOWLEDGE": "none",
           "ROBOBRAIN_SYNC_INTERVAL_S": "0.05"}
    proc = subprocess.Popen([sys.executable, "-c", "from api.cli import app; app()", "serve",
                             "--port", str(port), "--log-level", "warning"], env=env, cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    for _ in range(600):
        try:
            if httpx.get(url + "/readyz", timeout=1).status_code == 200:
                return proc, url
        except httpx.HTTPError:
            time.sleep(0.1)
    proc.kill()
    raise SystemExit("robobrain serve did not start")


def publish(rb: RoboBrainClient, rng: np.random.Generator) -> None:
    for doc in rb.submit_feed(attribute_feed()):
        rb.wait_feed(doc)
    for concept in ("any_object", *ATTRIBUTES):
        buf = io.BytesIO()
        w = rng.normal(size=DIM)
        np.savez(buf, w_O=w[:144].reshape(6, 6, 4), w_E=w[144:])
        key = hashlib.sha256(buf.getvalue()).hexdigest()
        rb.upload_media(buf.getvalue(), filename="w.npz", mime="application/x-npz")
        handle = f"tpp.{concept}@{key[:12]}"
        feed = {"source": "learner:tpp", "nodes": [
            {"handle": concept, "name": concept,
             "type": "Concept" if concept == "any_object" else "Attribute"},
            {"handle": handle, "name": f"tpp {concept}", "type": "Parameters",
             "media": [{"key": key}],
             "props": {"concept": concept, "media_key": key, "trained_at": 1.0,
                       "feature_layout": LAYOUT}}],
            "edges": [{"src": concept, "type": "HasTrajectory", "dst": handle}]}
        for doc in rb.submit_feed(feed):
            rb.wait_feed(doc)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--candidates", type=int, default=8)
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        proc, url = serve(Path(tmp) / "data")
        try:
            with RoboBrainClient(url) as rb:
                publish(rb, np.random.default_rng(0))
                planner = ManipulationPlanner(rb, n_candidates=args.candidates, seed=0)
                rows = []
                checks: list[tuple[float, float]] = []
                for cls in TASK_CLASSES:
                    for seed in range(args.seeds):
                        ctx = make_context(cls, seed)
                        t0 = time.perf_counter()
                        planner.plan(ctx)  # cold: builds the scene
                        cold = (time.perf_counter() - t0) * 1e3
                        t0 = time.perf_counter()
                        cands = sample_candidates(world_for(ctx), args.candidates, seed=0)
                        sample = (time.perf_counter() - t0) * 1e3
                        checks.append(check_cost(world_for(ctx), cands))
                        t0 = time.perf_counter()
                        res = planner.plan(ctx)
                        plan = (time.perf_counter() - t0) * 1e3
                        rows.append((cls, seed, ctx.held, cold, sample, plan, res.timings))
        finally:
            proc.terminate()
            proc.wait(20)
    load = os.getloadavg()[0]
    print(f"planning + ranking the top three of {args.candidates} candidates, one context "
          f"(ms; {os.cpu_count()} cpu cores, load average {load:.1f} during the run)")
    print(f"{'task':<13}{'seed':>4}  {'object':<8}{'cold':>8}{'sample':>8}{'plan':>8}"
          f"{'retrieve':>9}{'rank':>7}{'plan/sample':>12}")
    for cls, seed, held, cold, sample, plan, t in rows:
        print(f"{cls:<13}{seed:>4}  {held:<8}{cold:>8.0f}{sample:>8.0f}{plan:>8.0f}"
              f"{t['retrieve']:>9.0f}{t['rank']:>7.0f}{plan / sample:>12.2f}")
    plans = [r[5] for r in rows]
    samples = [r[4] for r in rows]
    print(f"median: sample {statistics.median(samples):.0f} ms, plan "
          f"{statistics.median(plans):.0f} ms; max plan {max(plans):.0f} ms; "
          f"max cold {max(r[3] for r in rows):.0f} ms; "
          f"{sum(p < 1000 for p in plans)}/{len(plans)} plans under a second")
    full = statistics.median(c[0] for c in checks)
    own = statistics.median(c[1] for c in checks)
    print(f"validity check per state (median over the candidates' waypoints): {full * 1e3:.0f}"
          f" µs, of which the arm self-collision part {own * 1e3:.0f} µs "
          f"({100 * own / full:.0f}%)")


def check_cost(world: World, cands: list[Candidate]) -> tuple[float, float]:
    """Mean ms of ``World.is_valid`` and of its self-collision part alone, on the waypoints
    of ``cands`` (the share the self-collision check adds to planning)."""
    states = [q for c in cands for q in c.joints]
    t0 = time.perf_counter()
    for q in states:
        world.is_valid(q)
    full = (time.perf_counter() - t0) * 1e3 / len(states)
    t0 = time.perf_counter()
    for q in states:
        world.set_config(q)
    posing = time.perf_counter() - t0
    t0 = time.perf_counter()
    for q in states:
        world.set_config(q)
        world.self_collision()
    own = (time.perf_counter() - t0 - posing) * 1e3 / len(states)
    return full, max(own, 0.0)


if __name__ == "__main__":
    main()
