"""Load benchmark of the HTTP API: RQL requests/s and p50/p99 latency at 1, 8 and 32 concurrent
clients on loopback, against a real ``robobrain serve`` process on the WordNet graph, next to
the in-process latency of the same query (``rql.execute`` on the same graph) in the same run.

Each level runs ``--repeat`` times, in rounds, and the median run by requests/s is shown with
the spread of p99 (other jobs on a shared machine move the tail). The query is a 1-hop fetch
by handle, ``fetch ({handle: $h}) -> ['IsTypeOf'] -> (v)``, over
a rotating set of WordNet synsets. The load generator is a separate process: asyncio (uvloop
when installed) with one keep-alive HTTP/1.1 connection per client and pre-built requests, so
it costs the two cores as little as a Python client can. Each level is bounded in requests and
seconds.

    .venv/bin/python bench/load_bench.py                  # data/ (loads WordNet if needed)
    .venv/bin/python bench/load_bench.py --workers 1 --seconds 5
"""

from __future__ import annotations

import argparse
import asyncio
import json
import multiprocessing as mp
import os
import random
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

PROGRAM = "fetch ({handle: $h}) -> ['IsTypeOf'] -> (v)"


# -- the load generator (runs in its own process) ---------------------------------------------
def _request(host: str, port: int, handle: str) -> bytes:
    body = json.dumps({"program": PROGRAM, "params": {"h": handle}}).encode()
    head = (f"POST /rql HTTP/1.1\r\nHost: {host}:{port}\r\nContent-Type: application/json\r\n"
            f"Content-Length: {len(body)}\r\n\r\n").encode()
    return head + body


async def _client(host: str, port: int, requests: list[bytes], stop_at: float, budget: list[int],
                  lat: list[float], errors: list[Any]) -> None:
    try:
        await _session(host, port, requests, stop_at, budget, lat, errors)
    except (OSError, asyncio.IncompleteReadError, ValueError) as exc:
        errors[0] += 1
        errors.append(f"{type(exc).__name__}: {exc}")


async def _session(host: str, port: int, requests: list[bytes], stop_at: float,
                   budget: list[int], lat: list[float], errors: list[Any]) -> None:
    reader, writer = await asyncio.open_connection(host, port)
    sock = writer.get_extra_info("socket")
    if sock is not None:
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    i = random.randrange(len(requests))
    perf = time.perf_counter
    try:
        while budget[0] > 0 and perf() < stop_at:
            budget[0] -= 1
            req = requests[i % len(requests)]
            i += 1
            t0 = perf()
            writer.write(req)
            head = await reader.readuntil(b"\r\n\r\n")
            status = int(head[9:12])
            length = 0
            for line in head.split(b"\r\n"):
                if line[:15].lower() == b"content-length:":
                    length = int(line[15:])
                    break
            await reader.readexactly(length)
            lat.append(perf() - t0)
            if status != 200:
                errors[0] += 1
    finally:
        writer.close()


def _load(host: str, port: int, clients: int, max_requests: int, seconds: float,
          handles: list[str], out: Any) -> None:
    try:
        import uvloop

        uvloop.install()
    except ImportError:
        pass
    requests = [_request(host, port, h) for h in handles]

    async def main() -> dict[str, Any]:
        lat: list[float] = []
        errors = [0]
        # warm-up: every connection is opened and used once before timing
        await asyncio.gather(*(_client(host, port, requests, time.perf_counter() + 5,
                                       [1], [], errors) for _ in range(clients)))
        errors = [0]
        budget = [max_requests]
        t0 = time.perf_counter()
        await asyncio.gather(*(_client(host, port, requests, t0 + seconds, budget, lat,
                                       errors) for _ in range(clients)))
        wall = time.perf_counter() - t0
        return {"requests": len(lat), "errors": errors[0], "seconds": wall, "lat": lat,
                "failures": sorted(set(errors[1:]))[:5]}

    out.put(asyncio.run(main()))


def _cpu_seconds(procs: list[Any]) -> float:
    total = 0.0
    for p in procs:
        try:
            t = p.cpu_times()
            total += t.user + t.system
        except Exception:  # a process that ended
            pass
    return total


def _busy_seconds() -> float:
    import psutil

    t = psutil.cpu_times()
    return sum(t) - t.idle - getattr(t, "iowait", 0.0)


def run_level(host: str, port: int, clients: int, max_requests: int, seconds: float,
              handles: list[str], server: list[Any]) -> dict[str, Any]:
    """One level; also where the CPU went meanwhile (server, load generator, other jobs),
    so a figure measured on a shared machine says how much of it the server had."""
    import psutil

    q: mp.Queue = mp.Queue()
    p = mp.Process(target=_load, args=(host, port, clients, max_requests, seconds, handles, q))
    t0, busy0, srv0 = time.perf_counter(), _busy_seconds(), _cpu_seconds(server)
    p.start()
    gen = psutil.Process(p.pid)
    gen_cpu = 0.0
    res = None
    while res is None:
        try:
            gen_cpu = max(gen_cpu, _cpu_seconds([gen]))
            res = q.get(timeout=0.2)
        except Exception:
            if not p.is_alive() and q.empty():
                raise SystemExit("the load generator died") from None
            if time.perf_counter() - t0 > seconds + 120:
                raise SystemExit("the load generator is stuck") from None
    gen_cpu = max(gen_cpu, _cpu_seconds([gen]))
    p.join()
    wall = time.perf_counter() - t0
    srv = _cpu_seconds(server) - srv0
    busy = _busy_seconds() - busy0
    lat = sorted(res.pop("lat"))
    n = len(lat)
    res.update(clients=clients, rps=n / res["seconds"] if res["seconds"] else 0.0,
               p50_ms=lat[n // 2] * 1e3 if n else None,
               p99_ms=lat[min(n - 1, int(n * 0.99))] * 1e3 if n else None,
               mean_ms=statistics.fmean(lat) * 1e3 if n else None,
               server_cores=srv / wall, loadgen_cores=gen_cpu / wall,
               other_cores=max(busy - srv - gen_cpu, 0.0) / wall)
    return res


# -- the server and the in-process baseline ----------------------------------------------------
def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(data_dir: Path, port: int, workers: int) -> subprocess.Popen:
    # all clients come from one loopback address without a key: lift the per-client limits
    # (api/limits.py), which would otherwise count the 32 clients as one
    env = {**os.environ, "ROBOBRAIN_DATA_DIR": str(data_dir), "ROBOBRAIN_RATE_LIMIT_PER_S": "0",
           "ROBOBRAIN_RQL_MAX_CONCURRENT_PER_KEY": "64"}
    cmd = [sys.executable, "-c", "from api.cli import app; app(prog_name='robobrain')", "serve",
           "--port", str(port), "--workers", str(workers), "--log-level", "warning"]
    return subprocess.Popen(cmd, env=env, cwd=ROOT)


def wait_ready(url: str, proc: subprocess.Popen, timeout: float) -> None:
    import httpx

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise SystemExit(f"the server exited with {proc.returncode}")
        try:
            if httpx.get(url + "/readyz", timeout=2).status_code == 200:
                # every worker process must be ready, not just the first to answer
                if all(httpx.get(url + "/readyz", timeout=2).status_code == 200
                       for _ in range(8)):
                    return
        except httpx.HTTPError:
            pass
        time.sleep(0.5)
    raise SystemExit(f"{url} not ready after {timeout:.0f} s")


def in_process(data_dir: Path, n_handles: int, n: int) -> tuple[list[str], dict[str, Any]]:
    """Pick synsets with an IsTypeOf edge, then time the same query through rql.execute on
    the same graph, in this process."""
    import rql
    from engine.runtime import Engine
    from engine.settings import Settings

    eng = Engine(Settings(data_dir=data_dir, starter_knowledge="none"))
    try:
        store = eng.store
        handles = sorted(node.handle for node in store.iter_nodes()
                         if node.type == "Concept" and store.neighbors(node.handle,
                                                                       types=["IsTypeOf"]))
        random.Random(0).shuffle(handles)
        handles = handles[:n_handles]
        prepared = rql.prepare(PROGRAM)
        for h in handles:
            assert rql.execute(store, prepared, params={"h": h})["result"]
        lat = []
        perf = time.perf_counter
        for i in range(n):
            t0 = perf()
            rql.execute(store, prepared, params={"h": handles[i % len(handles)]})
            lat.append(perf() - t0)
        lat.sort()
        return handles, {"requests": n, "p50_ms": lat[n // 2] * 1e3,
                         "p99_ms": lat[min(n - 1, int(n * 0.99))] * 1e3,
                         "mean_ms": statistics.fmean(lat) * 1e3,
                         "nodes": store.count_nodes(), "edges": store.count_edges()}
    finally:
        eng.close()


def ensure_graph(data_dir: Path) -> None:
    """Load WordNet into ``data_dir`` once (what `robobrain serve` does on a first start)."""
    from api.cli_serve import load_starter_knowledge
    from engine.runtime import Engine
    from engine.settings import Settings

    settings = Settings(data_dir=data_dir, starter_knowledge="wordnet")
    eng = Engine(settings)
    try:
        load_starter_knowledge(eng, settings)
        if eng.store.count_nodes() < 100_000:
            raise SystemExit(f"{data_dir} holds {eng.store.count_nodes()} nodes; the benchmark "
                             "wants the WordNet graph (a fresh --data-dir loads it)")
    finally:
        eng.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data-dir", type=Path, default=ROOT / "data")
    ap.add_argument("--workers", type=int, default=2, help="server processes")
    ap.add_argument("--clients", default="1,8,32", help="concurrency levels")
    ap.add_argument("--requests", type=int, default=100_000, help="most requests per level")
    ap.add_argument("--seconds", type=float, default=5.0, help="most seconds per level")
    ap.add_argument("--repeat", type=int, default=3,
                    help="rounds over the levels; the median round by req/s is reported")
    ap.add_argument("--in-process", type=int, default=20_000, help="in-process runs")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "out" / "load_bench.json")
    args = ap.parse_args()

    import psutil

    ensure_graph(args.data_dir)
    handles, base = in_process(args.data_dir, 1000, args.in_process)
    print(f"graph: {base['nodes']:,} nodes, {base['edges']:,} edges; query: {PROGRAM!r} over "
          f"{len(handles)} synsets")
    print(f"in-process rql.execute: p50 {base['p50_ms']:.3f} ms, p99 {base['p99_ms']:.3f} ms")

    port = free_port()
    url = f"http://127.0.0.1:{port}"
    proc = start_server(args.data_dir, port, args.workers)
    levels = []
    try:
        wait_ready(url, proc, timeout=600)
        print(f"server: {url}, {args.workers} worker process(es), {os.cpu_count()} CPU(s); "
              f"each level at most {args.requests} requests or {args.seconds:g} s, "
              f"{args.repeat} round(s), the median by req/s shown")
        print(f"{'clients':>7} {'req/s':>9} {'p50 ms':>8} {'p99 ms':>8} {'mean ms':>8} "
              f"{'errors':>6} {'p50 / in-process':>17} {'cores: server':>14} {'load gen':>8} "
              f"{'others':>6}")
        counts = [int(c) for c in args.clients.split(",")]
        runs: dict[int, list[dict[str, Any]]] = {c: [] for c in counts}
        for _ in range(args.repeat):  # rounds spread each level over time (other load)
            for clients in counts:
                server = [psutil.Process(proc.pid)]
                server += server[0].children(recursive=True)
                runs[clients].append(run_level("127.0.0.1", port, clients, args.requests,
                                               args.seconds, handles, server))
        for clients in counts:
            by_rps = sorted(runs[clients], key=lambda r: r["rps"])
            r = {**by_rps[len(by_rps) // 2], "runs": [
                {k: x[k] for k in ("rps", "p50_ms", "p99_ms", "errors", "server_cores",
                                   "other_cores")} for x in runs[clients]]}
            levels.append(r)
            ratio = r["p50_ms"] / base["p50_ms"] if r["p50_ms"] else float("nan")
            p99s = sorted(x["p99_ms"] for x in runs[clients])
            print(f"{clients:>7} {r['rps']:>9.0f} {r['p50_ms']:>8.2f} {r['p99_ms']:>8.2f} "
                  f"{r['mean_ms']:>8.2f} {sum(x['errors'] for x in runs[clients]):>6} "
                  f"{ratio:>16.1f}x {r['server_cores']:>14.2f} {r['loadgen_cores']:>8.2f} "
                  f"{r['other_cores']:>6.2f}   p99 over {len(p99s)} runs: {p99s[0]:.1f} .. "
                  f"{p99s[-1]:.1f} ms")
            for failure in r.get("failures", []):
                print(f"        failure: {failure}")
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
    goal = next((r for r in levels if r["clients"] == 32), None)
    if goal is not None:
        ok = goal["rps"] >= 1000 and goal["p99_ms"] < 20
        print(f"goal (>= 1000 req/s, p99 < 20 ms at 32 clients): "
              f"{'met' if ok else 'not met'} ({goal['rps']:.0f} req/s, p99 "
              f"{goal['p99_ms']:.1f} ms)")
    try:
        load = os.getloadavg()
    except OSError:
        load = None
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"program": PROGRAM, "workers": args.workers,
                                    "cpus": os.cpu_count(), "loadavg_after": load,
                                    "in_process": base, "levels": levels}, indent=2))
    print(f"wrote {args.out.relative_to(ROOT) if args.out.is_relative_to(ROOT) else args.out}")


if __name__ == "__main__":
    main()
