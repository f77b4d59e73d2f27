"""What media links cost an RQL answer (api/media_links.py): POST /rql for one hop to N Image
nodes, each with its own medium, with ``media_links: false`` (the baseline, same run), with
links on a cold server cache (each key looked up in the store) and warm (looked up before),
on the file store and on S3 (a moto_server on loopback, started here).

    .venv/bin/python bench/media_links_bench.py [--nodes 500] [--rounds 5] [--no-s3]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

PROGRAM = "fetch ({handle: 'bench.hub'}) -> ['HasAppearance'] -> (v)"


def _moto() -> tuple[subprocess.Popen, str]:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    exe = Path(sys.executable).with_name("moto_server")
    proc = subprocess.Popen([str(exe), "-H", "127.0.0.1", "-p", str(port)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    for _ in range(300):
        try:
            urllib.request.urlopen(f"{url}/moto-api/", timeout=1)
            return proc, url
        except urllib.error.HTTPError:
            return proc, url
        except OSError:
            time.sleep(0.1)
    proc.kill()
    raise SystemExit(f"moto_server did not start at {url}")


def _ms(client: Any, media_links: bool) -> tuple[float, dict[str, Any]]:
    t0 = time.perf_counter()
    resp = client.post("/rql", json={"program": PROGRAM, "limit": 100_000,
                                     "media_links": media_links})
    ms = (time.perf_counter() - t0) * 1000
    assert resp.status_code == 200, resp.text
    return ms, resp.json()


def run(store: str, nodes: int, rounds: int, tmp: Path, s3: dict[str, str] | None) -> dict:
    from fastapi.testclient import TestClient

    from api.app import create_app
    from engine.media import open_media
    from engine.settings import Settings

    extra = s3 or {}
    settings = Settings(data_dir=tmp / store, starter_knowledge="none", anonymous_role="contribute",
                        media="file" if s3 is None else f"s3://bench/{store}", **extra)
    media = open_media(settings)
    keys = [media.put(b"\x89PNG\r\n\x1a\n" + i.to_bytes(4, "big") * 256, mime="image/png").key
            for i in range(nodes)]
    feed = {"source": "media_links_bench", "nodes": [{"handle": "bench.hub"}] + [
        {"handle": f"bench.view{i}", "type": "Image", "media": [{"key": k}]} for i, k in enumerate(keys)],
        "edges": [{"src": "bench.hub", "type": "HasAppearance", "dst": f"bench.view{i}"}
                  for i in range(nodes)]}
    with TestClient(create_app(settings)) as client:
        resp = client.post("/feeds", json=feed)
        assert resp.status_code == 202, resp.text
        fid = resp.json()["id"]
        for _ in range(600):
            if client.get(f"/feeds/{fid}").json()["status"] == "applied":
                break
            time.sleep(0.05)
        _ms(client, False)  # the program prepared once, for every variant alike
        cold, body = _ms(client, True)
        assert len(body["result"]) == nodes and all(v["media_links"] for v in body["result"])
        off, warm = [], []
        for _ in range(rounds):  # interleaved: both see the same machine load
            off.append(_ms(client, False)[0])
            warm.append(_ms(client, True)[0])
    return {"store": store, "nodes": nodes, "off_ms": statistics.median(off),
            "cold_ms": cold, "warm_ms": statistics.median(warm)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=500)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--no-s3", action="store_true")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        rows.append(run("file", args.nodes, args.rounds, tmp, None))
        if not args.no_s3:
            proc, url = _moto()
            try:
                s3 = {"s3_endpoint_url": url, "s3_access_key_id": "bench",
                      "s3_secret_access_key": "bench-secret"}
                from engine.media_s3 import make_s3_client

                make_s3_client(endpoint_url=url, access_key_id="bench",
                               secret_access_key="bench-secret",
                               region="us-east-1").create_bucket(Bucket="bench")
                rows.append(run("s3", args.nodes, args.rounds, tmp, s3))
            finally:
                proc.terminate()
                proc.wait(10)
    print(f"POST /rql, one hop to {args.nodes} Image nodes with one medium each "
          f"(median of {args.rounds}; cold: one run)")
    print(f"{'store':6} {'links off ms':>13} {'cold ms':>9} {'warm ms':>9} {'warm / off':>10}")
    for r in rows:
        print(f"{r['store']:6} {r['off_ms']:13.1f} {r['cold_ms']:9.1f} {r['warm_ms']:9.1f} "
              f"{r['warm_ms'] / r['off_ms']:10.2f}x")
    out = ROOT / "bench" / "out"
    out.mkdir(exist_ok=True)
    (out / "media_links_bench.json").write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
