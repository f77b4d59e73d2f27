"""Eight well-behaved robots beside one hostile client, against a real server on loopback.

Issue 16, section 2: one client must not stall the others. The bench builds a small graph
(a hub with HUB spokes, a kitchen), starts ``robobrain serve`` on a free loopback port with
nine read keys, and runs the robots twice, the same way each time: 8 clients (one key each,
one keep-alive connection each) sending a one-hop query by handle in a loop, bounded by
``--requests`` per client and ``--seconds``. In the second run a hostile client (its own
key, ``--hostile-conns`` connections) sends, round robin: slow programs salted with a
comment (each text new, so no cache knows it), the issue's hub-map program, and parse floods
(96 KB programs that fail analysis, new and repeated). The bench prints the robots' p50 /
p99 / max latency and /healthz latency for both runs, and what the hostile client got
(answers, limit errors, 429s), and the robots' server's own garbage collections during
each run (bench/gc_trace.py: passes, total and longest pause in ms, full ones): a collection
stops every thread of the server, its event loop included; and the server's CPU ms and
context switches per robot request (/proc; with the hostile client they include its
requests). Goal: robots' p99 under 50 ms with the hostile client.

Before measuring, the bench sends a few long programs until one is answered by the RQL slow
lane (api/rql_lane.py: long programs run in a separate process, started on the first need),
as a server that has been up a while has it; ``--no-lane`` runs the server without it
(``ROBOBRAIN_RQL_SLOW_LANE=false``: long runs take turns in the server) for comparison.

``--control`` adds a third run with the hostile client against a second server process on
the same data: what the hostile client costs the robots through the machine's CPU alone.

    .venv/bin/python bench/hostile_bench.py [--requests 400] [--seconds 20] [--no-lane]
                                            [--control]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import multiprocessing as mp
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
ROBOTS = 8
HUB = 3000
GOOD = {"program": "fetch ({handle: $h}) -> ['IsTypeOf'] -> (v)"}
SLOW = "t f x := f (f x)\n" + "t (" * 26 + "\\y -> y + 1" + ")" * 26 + " 0"
HUB_MAP = "map (\\x -> fetch (x) <- (h) -> (y)) (fetch ({handle: 'hub'}) -> (s))"
FLOOD = "\n".join(f"x{i} := {i}" for i in range(7000)) + "\nnope"  # 96 KB, fails analysis


def keys() -> dict[str, str]:
    return {**{f"robot-{i}": "read" for i in range(ROBOTS)}, "hostile": "read"}


def build_graph(data_dir: Path) -> list[str]:
    """The graph the robots query; returns the handles they ask about."""
    sys.path.insert(0, str(ROOT))
    from engine.runtime import Engine
    from engine.settings import Settings
    from ingest.parser import submit_feeds

    eng = Engine(Settings(data_dir=data_dir, starter_knowledge="none"))
    objects = [f"obj{i}" for i in range(200)]
    feeds = [{"source": "hub-lab", "nodes": [{"handle": "hub", "name": "hub"}]
              + [{"handle": f"s{i}", "name": f"spoke {i}"} for i in range(HUB)],
              "edges": [{"src": "hub", "type": "HasPart", "dst": f"s{i}"} for i in range(HUB)]},
             {"source": "kitchen", "nodes": [{"handle": "vessel", "name": "vessel"}]
              + [{"handle": h, "name": h} for h in objects],
              "edges": [{"src": h, "type": "IsTypeOf", "dst": "vessel"} for h in objects]}]
    submit_feeds(eng.kb, feeds)
    eng.drain()
    eng.close()
    return objects


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(data_dir: Path, port: int, lane: bool = True, builder: bool = True
                 ) -> subprocess.Popen:
    env = {**os.environ, "ROBOBRAIN_DATA_DIR": str(data_dir), "ROBOBRAIN_STARTER_KNOWLEDGE":
           "none", "ROBOBRAIN_API_KEYS": json.dumps(keys()), "ROBOBRAIN_ANONYMOUS_ROLE": "read",
           "ROBOBRAIN_RQL_SLOW_LANE": "true" if lane else "false",
           "ROBOBRAIN_BUILDER_MODE": "auto" if builder else "external"}
    if builder:  # the robots' server: its collector's passes are traced (bench/gc_trace.py)
        env["ROBOBRAIN_BENCH_GC_OUT"] = str(data_dir.parent / "gc.json")
    else:
        env.pop("ROBOBRAIN_BENCH_GC_OUT", None)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT / "bench"), str(ROOT),
                                                    env.get("PYTHONPATH")) if p)
    cmd = [sys.executable, "-c", "import gc_trace; from api.cli import app; "
           "app(prog_name='robobrain')", "serve",
           "--port", str(port), "--workers", "1", "--log-level", "warning"]
    return subprocess.Popen(cmd, env=env, cwd=ROOT)


def wait_ready(url: str, proc: subprocess.Popen, timeout: float = 60) -> None:
    import httpx

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise SystemExit(f"the server exited with {proc.returncode}")
        try:
            if httpx.get(url + "/readyz", timeout=2).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    raise SystemExit(f"{url} not ready after {timeout:.0f} s")


def warm_lane(url: str, timeout: float = 120) -> None:
    """Send a program of about 0.1 s until the slow lane answers one (it starts on the first
    long run)."""
    import httpx

    program = "t f x := f (f x)\n" + "t (" * 13 + "\\y -> y + 1" + ")" * 13 + " 0"
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        r = httpx.post(url + "/rql", json={"program": program},
                       headers={"X-API-Key": "hostile"}, timeout=30)
        if r.status_code == 200 and r.json()["stats"].get("lane"):
            return
        time.sleep(0.5)
    raise SystemExit(f"the slow lane did not answer within {timeout:.0f} s")


# -- the well-behaved robots (one process, asyncio) ------------------------------------------
async def _robot(url: str, key: str, handles: list[str], n: int, stop_at: float,
                 lat: list[float], codes: Counter) -> None:
    import httpx

    async with httpx.AsyncClient(base_url=url, headers={"X-API-Key": key}, timeout=10) as c:
        for i in range(n):
            if time.monotonic() > stop_at:
                break
            body = {**GOOD, "params": {"h": handles[i % len(handles)]}}
            t0 = time.perf_counter()
            try:
                codes[(await c.post("/rql", json=body)).status_code] += 1
            except httpx.HTTPError as exc:  # a stalled server: counted, not fatal
                codes[type(exc).__name__] += 1
            lat.append(time.perf_counter() - t0)


async def _prober(url: str, stop: asyncio.Event, lat: list[float]) -> None:
    import httpx

    async with httpx.AsyncClient(base_url=url, timeout=10) as c:
        while not stop.is_set():
            t0 = time.perf_counter()
            try:
                await c.get("/healthz")
            except httpx.HTTPError:
                pass
            lat.append(time.perf_counter() - t0)
            await asyncio.sleep(0.02)


async def _robots(url: str, handles: list[str], n: int, seconds: float) -> dict[str, Any]:
    lat: list[float] = []
    health: list[float] = []
    codes: Counter = Counter()
    stop = asyncio.Event()
    stop_at = time.monotonic() + seconds
    probe = asyncio.create_task(_prober(url, stop, health))
    await asyncio.gather(*(_robot(url, f"robot-{i}", handles, n, stop_at, lat, codes)
                           for i in range(ROBOTS)))
    stop.set()
    await probe
    return {"lat": lat, "health": health, "codes": dict(codes)}


def robots_process(url: str, handles: list[str], n: int, seconds: float, out: Any) -> None:
    out.put(asyncio.run(_robots(url, handles, n, seconds)))


# -- the hostile client (another process, threads) --------------------------------------------
KINDS = ("salted slow", "hub map", "new parse flood", "same parse flood")


def hostile_process(url: str, conns: int, stop_at: float, kinds: tuple[str, ...],
                    out: Any) -> None:
    import httpx

    outcomes: Counter = Counter()
    lock = threading.Lock()

    def worker(w: int) -> None:
        with httpx.Client(base_url=url, headers={"X-API-Key": "hostile"}, timeout=60) as c:
            i = 0
            while time.monotonic() < stop_at:
                kind = kinds[i % len(kinds)]
                program = {"salted slow": f"# {w}.{i}\n{SLOW}", "hub map": HUB_MAP,
                           "new parse flood": f"# {w}.{i}\n{FLOOD}",
                           "same parse flood": FLOOD}[kind]
                i += 1
                try:
                    r = c.post("/rql", json={"program": program})
                    what = f"{kind}: {r.status_code}"
                except httpx.HTTPError as exc:
                    what = f"{kind}: {type(exc).__name__}"
                with lock:
                    outcomes[what] += 1

    threads = [threading.Thread(target=worker, args=(w,)) for w in range(conns)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    out.put(dict(outcomes))


def pct(xs: list[float], p: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(p * len(xs)))] * 1000 if xs else float("nan")


def run(url: str, handles: list[str], n: int, seconds: float, hostile_conns: int,
        kinds: tuple[str, ...] = KINDS, hostile_url: str | None = None) -> dict:
    q: Any = mp.Queue()
    hq: Any = mp.Queue()
    hostile = None
    if hostile_conns:
        hostile = mp.Process(target=hostile_process,
                             args=(hostile_url or url, hostile_conns,
                                   time.monotonic() + seconds, kinds, hq))
        hostile.start()
        time.sleep(1.0)  # let it get going: the robots start into a hostile server
    robots = mp.Process(target=robots_process, args=(url, handles, n, seconds, q))
    t0 = time.perf_counter()
    robots.start()
    res = q.get()
    res["window"] = (t0, time.perf_counter())
    robots.join()
    if hostile is not None:
        res["hostile"] = hq.get()
        hostile.join()
    return res


def server_usage(pid: int) -> tuple[float, int]:
    """CPU seconds and context switches of a process so far (Linux /proc; zeros elsewhere)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        status = Path(f"/proc/{pid}/status").read_text().splitlines()
    except OSError:
        return 0.0, 0
    cpu = (int(stat[11]) + int(stat[12])) / os.sysconf("SC_CLK_TCK")
    switches = sum(int(line.split()[1]) for line in status if "ctxt_switches" in line)
    return cpu, switches


def measured(pid: int, *args: Any) -> dict:
    """``run(*args)`` with the robots' server's CPU time and context switches during it."""
    cpu0, sw0 = server_usage(pid)
    res = run(*args)
    cpu1, sw1 = server_usage(pid)
    res["server"] = (cpu1 - cpu0, sw1 - sw0)
    return res


def gc_pauses(res: dict, events: list) -> str:
    """The robots' server's collections during a run: passes, their total and the longest,
    and the number of full (generation 2) ones."""
    lo, hi = res["window"]
    mine = [(d, g) for t, d, g in events if lo <= t <= hi]
    full = sum(1 for _, g in mine if g == 2)
    return (f"{len(mine):5d} {sum(d for d, _ in mine) * 1000:8.0f} "
            f"{max([d for d, _ in mine] or [0]) * 1000:7.0f} {full:5d}")


def report(name: str, res: dict, events: list) -> None:
    lat, health = res["lat"], res["health"]
    print(f"{name:26s} {len(lat):6d} {pct(lat, 0.5):8.2f} {pct(lat, 0.99):8.2f} "
          f"{max(lat) * 1000:8.1f} {pct(health, 0.5):8.2f} {pct(health, 0.99):8.2f} "
          f"{gc_pauses(res, events)} {res['server'][0] * 1000 / max(len(lat), 1):7.2f} "
          f"{res['server'][1] / max(len(lat), 1):6.1f}   {res['codes']}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--requests", type=int, default=400, help="per robot and run")
    ap.add_argument("--seconds", type=float, default=20.0, help="at most, per run")
    ap.add_argument("--hostile-conns", type=int, default=6)
    ap.add_argument("--no-lane", action="store_true",
                    help="serve without the RQL slow lane (long runs take turns in the server)")
    ap.add_argument("--control", action="store_true",
                    help="a third run: the hostile client against a second server process on "
                    "the same data (what the machine's shared CPU alone costs the robots)")
    ap.add_argument("--kinds", default=",".join(KINDS),
                    help="what the hostile client sends, comma-separated: " + ", ".join(KINDS))
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "data"
        handles = build_graph(data)
        port = free_port()
        url = f"http://127.0.0.1:{port}"
        proc = start_server(data, port, lane=not args.no_lane)
        procs = [proc]
        try:
            wait_ready(url, proc)
            import httpx

            if not args.no_lane:
                warm_lane(url)
            for h in handles[:20]:  # warm the caches the robots rely on
                httpx.post(url + "/rql", json={**GOOD, "params": {"h": h}},
                           headers={"X-API-Key": "robot-0"})
            other = None
            if args.control:
                other = f"http://127.0.0.1:{free_port()}"
                procs.append(start_server(data, int(other.rsplit(":", 1)[1]),
                                          lane=not args.no_lane, builder=False))
                wait_ready(other, procs[-1])
                if not args.no_lane:
                    warm_lane(other)
            base = measured(proc.pid, url, handles, args.requests, args.seconds, 0)
            kinds = tuple(k.strip() for k in args.kinds.split(","))
            hostile = measured(proc.pid, url, handles, args.requests, args.seconds,
                               args.hostile_conns, kinds)
            control = None if other is None else measured(
                proc.pid, url, handles, args.requests, args.seconds, args.hostile_conns, kinds,
                other)
        finally:
            for p in procs:
                p.terminate()
            for p in procs:
                try:
                    p.wait(30)
                except subprocess.TimeoutExpired:  # a server whose event loop is stuck
                    p.kill()
                    p.wait(30)
        gc_file = Path(tmp) / "gc.json"
        events = json.loads(gc_file.read_text()) if gc_file.exists() else []
    print(f"{ROBOTS} robots x <= {args.requests} one-hop queries, <= {args.seconds:g} s per "
          f"run; hostile client: {args.hostile_conns} connections; slow lane: "
          f"{'off' if args.no_lane else 'on'}; load average of the "
          f"machine at the end: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"{'run':26s} {'reqs':>6s} {'p50 ms':>8s} {'p99 ms':>8s} {'max ms':>8s} "
          f"{'hz p50':>8s} {'hz p99':>8s} {'gc n':>5s} {'gc ms':>8s} {'gc max':>7s} "
          f"{'full':>5s} {'cpu/rq':>7s} {'cs/rq':>6s}   robots' status codes")
    report("robots alone", base, events)
    report("robots + hostile client", hostile, events)
    if control is not None:
        report("hostile on another server", control, events)
    ratio = pct(hostile["lat"], 0.99) / pct(base["lat"], 0.99)
    print(f"p99 with the hostile client / alone: {ratio:.2f}x; goal p99 < 50 ms: "
          f"{'met' if pct(hostile['lat'], 0.99) < 50 else 'NOT met'}")
    print("hostile client got:", ", ".join(f"{k} x{v}" for k, v in
                                          sorted(hostile.get("hostile", {}).items())))
    if control is not None:
        ratio = pct(control["lat"], 0.99) / pct(base["lat"], 0.99)
        print(f"control, the hostile client on another server process: p99 / alone {ratio:.2f}x "
              "(the machine's CPU, shared by every process, is all it has in common with the "
              "robots' server)")


if __name__ == "__main__":
    main()
