"""Submit throughput of the KB from concurrent clients, and the one builder's apply rate:
PostgreSQL against SQLite, same run.

Each client is a process (as API replicas are) with a KB object of its own; each submits
``--feeds`` small native feeds, one transaction each (a document and its outbox row), as
POST /feeds does. The clients start together; the figure is documents per second over the
wall time of all of them. SQLite serializes writers on the file's lock (WAL,
``synchronous=NORMAL``: no flush per commit); PostgreSQL takes writers concurrently, measured
with a flush per commit (``synchronous_commit=on``, a server's default) and without (``off``:
the durability of SQLite's NORMAL). The PostgreSQL cluster is a local throwaway one
(``engine.pg_local``, fsync on), or ``--url`` a server of yours (an empty database).
Then the builder (``Engine.drain``, memory store) applies what was submitted: documents per
second, each mark one fenced KB transaction.

    .venv/bin/python bench/kb_submit_bench.py [--clients 8] [--feeds 200]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from engine.kb_protocol import open_kb  # noqa: E402


def feed(client: int, i: int) -> dict:
    h = f"k{client}_{i}"
    return {"source": f"client{client}", "source_version": "1",
            "nodes": [{"handle": h, "name": h, "type": "Concept"},
                      {"handle": f"{h}_t", "name": f"{h} type", "type": "Concept"}],
            "edges": [{"src": h, "type": "IsTypeOf", "dst": f"{h}_t"}]}


def client(kb_url: str, data_dir: str, k: int, n: int, sync: str | None,
           ready: mp.Barrier, out: mp.Queue) -> None:
    kb = open_kb(kb_url, Path(data_dir))  # one data dir: SQLite clients share its file
    if sync is not None:  # per session, as ALTER ROLE / postgresql.conf would set it
        kb._db.execute(f"SET synchronous_commit = {sync}")  # noqa: SLF001
    ready.wait()
    t0 = time.perf_counter()
    for i in range(n):
        kb.submit("feed", feed(k, i), source=f"client{k}", meta={"format": "native"})
    out.put(time.perf_counter() - t0)
    kb.close()


def drain(kb_url: str, data_dir: Path) -> float:
    """Documents per second the builder applies from the KB's queue."""
    from api.runtime import open_engine
    from engine.settings import Settings

    engine = open_engine(Settings(data_dir=data_dir, kb=kb_url,
                                  starter_knowledge="none"))
    try:
        t0 = time.perf_counter()
        report = engine.drain(snapshot_when_idle=False)
        return report.applied / (time.perf_counter() - t0)
    finally:
        engine.close()


def run(kb_url: str, data_dir: Path, clients: int, feeds: int, sync: str | None = None
        ) -> float:
    """Documents per second of ``clients`` processes submitting ``feeds`` each."""
    ctx = mp.get_context("spawn")
    ready, out = ctx.Barrier(clients + 1), ctx.Queue()
    procs = [ctx.Process(target=client, args=(kb_url, str(data_dir), k, feeds, sync, ready, out))
             for k in range(clients)]
    for p in procs:
        p.start()
    ready.wait()
    t0 = time.perf_counter()
    for _ in procs:
        out.get(timeout=600)
    wall = time.perf_counter() - t0
    for p in procs:
        p.join()
    check = open_kb(kb_url, data_dir)
    n = check.queue_length()
    check.close()
    assert n == clients * feeds, f"{n} queued, {clients * feeds} submitted"
    return n / wall


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--clients", type=int, default=8)
    ap.add_argument("--feeds", type=int, default=200, help="feeds per client")
    ap.add_argument("--url", help="a PostgreSQL server's empty database instead of a local one")
    args = ap.parse_args(argv)
    from engine.pg_local import start_postgres

    with tempfile.TemporaryDirectory() as tmp:
        tmp_path = Path(tmp)
        rates: dict[str, float] = {}
        applied: dict[str, float] = {}
        rates["sqlite"] = run("sqlite", tmp_path / "sqlite", args.clients, args.feeds)
        applied["sqlite"] = drain("sqlite", tmp_path / "sqlite")
        # its own dir: the server's user must reach it
        server = None if args.url else start_postgres(durable=True)
        try:
            for sync in ("on", "off"):
                url = args.url or server.new_database()
                rates[f"postgresql, synchronous_commit={sync}"] = run(
                    url, tmp_path / f"pg-{sync}", args.clients, args.feeds, sync)
                if sync == "on":
                    applied["postgresql"] = drain(url, tmp_path / "pg-on")
        finally:
            if server is not None:
                server.stop()
    print(f"KB submit throughput, {args.clients} concurrent client processes x {args.feeds} "
          "feeds (one transaction each)")
    for name, rate in rates.items():
        print(f"  {name:<36} {rate:8.0f} docs/s   {rate / rates['sqlite']:5.2f}x SQLite")
    print(f"builder apply rate ({args.clients * args.feeds} queued feeds, memory store)")
    for name, rate in applied.items():
        print(f"  {name:<36} {rate:8.0f} docs/s   {rate / applied['sqlite']:5.2f}x SQLite")


if __name__ == "__main__":
    main()
