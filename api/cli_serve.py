"""``robobrain serve``: set up on first start (starter knowledge, with progress), then serve the
API and the visualizer with uvicorn.

First start: when the KB has never loaded its starter knowledge and
``ROBOBRAIN_STARTER_KNOWLEDGE`` is 'wordnet' (the default), WordNet 3.0 is submitted and
applied under progress bars, and the KB remembers it (meta ``starter_knowledge``), so later
starts only load the graph. With 'none' the server starts with what the data dir holds.
Only a process that may build applies it (and any queue left over from an earlier run): with
``builder_mode`` 'external', or while another process holds the KB's builder lease
(``engine.lease``: a worker, another server), the feeds are only queued and the builder's graph
reaches this server through the KB.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer

from engine.lease import BuilderBusy, catch_up, take_builder_role
from engine.runtime import Engine
from engine.settings import Settings

STARTER_META = "starter_knowledge"


def load_starter_knowledge(engine, settings: Settings) -> str | None:
    """Load the starter knowledge once per KB; returns what was loaded now (or None)."""
    from api.cli import _submit_wordnet, build_with_progress, err
    from api.cli_output import error

    choice = settings.starter_knowledge.strip().lower()
    if choice not in ("wordnet", "none"):
        error(f"ROBOBRAIN_STARTER_KNOWLEDGE must be 'wordnet' or 'none', "
              f"not {settings.starter_knowledge!r}")
        raise typer.Exit(2)
    if choice == "none" or engine.kb.get_meta(STARTER_META):
        return None
    err.print("first start: loading the starter knowledge (WordNet 3.0); later starts skip "
              "this")
    _submit_wordnet(engine, settings, names_only=False, limit=settings.starter_wordnet_limit)
    engine.kb.set_meta(STARTER_META, "wordnet")  # in the KB now: nothing accepted is lost
    with builder_role(engine, settings) as builder:
        if not builder:
            err.print("the starter knowledge is queued; the builder (robobrain worker, or the "
                      "server that holds the KB's builder lease) applies it")
            return "wordnet"
        if engine.kb.queue_length():
            build_with_progress(engine, "building the WordNet graph")
        engine.save_snapshot()
    err.print(f"starter knowledge loaded: {engine.store.count_nodes():,} nodes, "
              f"{engine.store.count_edges():,} edges")
    return "wordnet"


@contextmanager
def builder_role(engine: Engine, settings: Settings) -> Iterator[bool]:
    """Whether this process may apply the queue now: builder_mode 'auto' and the KB's builder
    lease is free. The lease stays with the engine after the block (its KB renews it), so a
    server handed this engine goes on as the builder without a gap; ``engine.close()`` gives
    it back."""
    if settings.builder_mode != "auto":
        yield False
        return
    try:
        take_builder_role(engine)
    except BuilderBusy:
        yield False
        return
    yield True


def _export_settings(settings: Settings) -> None:
    """Hand the settings to uvicorn's worker processes (which build their own from env)."""
    for name, field in Settings.model_fields.items():
        value = getattr(settings, name)
        default = field.get_default(call_default_factory=True)
        if value == default:
            continue
        if isinstance(value, dict | list):
            text = json.dumps(value)
        else:
            text = str(value)
        os.environ[f"ROBOBRAIN_{name.upper()}"] = text


def register(app: typer.Typer) -> None:
    @app.command()
    def serve(
        ctx: typer.Context,
        host: Annotated[str | None, typer.Option(help="address to listen on "
                                                 "[default: 127.0.0.1 or $ROBOBRAIN_HOST]")] = None,
        port: Annotated[int | None, typer.Option(help="port [default: 8000 or "
                                                 "$ROBOBRAIN_PORT]")] = None,
        workers: Annotated[int | None, typer.Option(help="server processes (each holds the "
                                                    "graph) [default: 1]")] = None,
        log_level: Annotated[str, typer.Option(help="uvicorn log level")] = "info",
        access_log: Annotated[bool, typer.Option(help="log every request")] = False,
    ) -> None:
        """Serve the HTTP API and the web visualizer (loads WordNet on the first start)."""
        import uvicorn

        from api.app import create_app
        from api.cli import EXIT_FAILURE, open_engine, settings_of
        from api.cli_output import err, error

        base = settings_of(ctx)
        overrides = {k: v for k, v in (("host", host), ("port", port), ("workers", workers))
                     if v is not None}
        settings = base.model_copy(update=overrides)
        try:  # before anything is loaded: one clear error and exit code, however many workers
            probe_port(settings.host, settings.port)
        except OSError as exc:
            error(f"cannot listen on {settings.host}:{settings.port}: {exc.strerror or exc}; "
                  "stop the process that holds it or choose another --port")
            raise typer.Exit(EXIT_FAILURE) from None
        engine = open_engine(ctx)
        try:
            load_starter_knowledge(engine, settings)
            with builder_role(engine, settings) as builder:
                if builder and engine.kb.queue_length():
                    from api.cli import build_with_progress

                    build_with_progress(engine, "applying queued feeds")
            if not builder:  # another process builds: start from all it applied so far
                catch_up(engine)
        except BaseException:
            engine.close()
            raise
        url = f"http://{settings.host}:{settings.port}"
        ui = f", visualizer at {url}/ui/" if (Path(__file__).parent / "static").is_dir() else ""
        err.print(f"RoboBrain: {engine.store.count_nodes():,} nodes, "
                  f"{engine.store.count_edges():,} edges; serving {url} "
                  f"(API docs at {url}/docs{ui})")
        if settings.workers == 1:
            uvicorn.run(create_app(settings, engine), host=settings.host, port=settings.port,
                        log_level=log_level, access_log=access_log, loop="auto", http="auto")
            engine.close()
            return
        if engine.kb.holds_builder:  # only the builder writes snapshots
            engine.save_snapshot()  # the workers start from it instead of replaying the KB
        engine.close()
        _export_settings(settings)
        if not hasattr(socket, "SO_REUSEPORT"):  # not Linux / BSD: uvicorn's own workers
            uvicorn.run("api.app:app_from_env", factory=True, host=settings.host,
                        port=settings.port, workers=settings.workers, log_level=log_level,
                        access_log=access_log)
            return
        code = serve_processes(settings.host, settings.port, settings.workers,
                               log_level=log_level, access_log=access_log)
        if code:
            raise typer.Exit(code)


def probe_port(host: str, port: int) -> None:
    """Bind the address and let it go: OSError if a process listens there. Without
    SO_REUSEPORT, so another server's workers (which set it) count as taking the port too."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((host, port))


def _listen(host: str, port: int) -> socket.socket:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
    sock.bind((host, port))
    sock.listen(2048)
    return sock


def _worker_main(host: str, port: int, log_level: str, access_log: bool) -> None:
    """One server process with its own SO_REUSEPORT socket on the shared port."""
    import uvicorn

    try:
        sock = _listen(host, port)
    except OSError as exc:
        sys.stderr.write(f"cannot listen on {host}:{port}: {exc}\n")
        sys.exit(3)
    config = uvicorn.Config("api.app:app_from_env", factory=True, log_level=log_level,
                            access_log=access_log)
    uvicorn.Server(config).run(sockets=[sock])


def serve_processes(host: str, port: int, workers: int, *, log_level: str = "info",
                    access_log: bool = False) -> int:
    """Run ``workers`` server processes, each with its own socket bound with SO_REUSEPORT.

    Why not uvicorn's ``workers=``: there the processes race to accept on one shared
    socket, and a busy one keeps winning, so 32 keep-alive clients often all land on one
    process (seen: 32/0, 29/3). With SO_REUSEPORT the kernel spreads connections over the
    sockets by hash. A process that dies is restarted; SIGINT / SIGTERM stop them all.
    Returns the exit code.
    """
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    args = (host, port, log_level, access_log)
    procs = [ctx.Process(target=_worker_main, args=args, name=f"robobrain-{i}")
             for i in range(workers)]
    stopping = False

    def stop(signum: int, frame: object) -> None:
        nonlocal stopping
        stopping = True
        for p in procs:
            if p.is_alive():
                p.terminate()  # SIGTERM: uvicorn shuts down gracefully

    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        for p in procs:
            p.start()
        while not stopping:
            time.sleep(0.5)
            for i, p in enumerate(procs):
                if p.is_alive() or stopping:
                    continue
                if p.exitcode == 3:  # could not listen: the port is taken
                    stop(signal.SIGTERM, None)
                    for q in procs:
                        q.join(timeout=30)
                    return 1
                procs[i] = ctx.Process(target=_worker_main, args=args, name=p.name)
                procs[i].start()
        for p in procs:
            p.join(timeout=30)
            if p.is_alive():
                p.kill()
        return 0
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
