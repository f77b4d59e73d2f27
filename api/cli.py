"""The ``robobrain`` command: one group, settings from options or ROBOBRAIN_* variables.

Exit codes: 0 success, 1 failure, 2 usage error, 3 invalid input (feed or program
rejected), 4 not found.
"""

from __future__ import annotations

import importlib
import json
import os
import sys
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from api.cli_output import err, error, out
from engine.runtime import Engine
from engine.settings import Settings

EXIT_FAILURE, EXIT_INVALID, EXIT_NOT_FOUND = 1, 3, 4

app = typer.Typer(help="RoboBrain: a knowledge engine for robots.", no_args_is_help=True,
                  pretty_exceptions_enable=False)
feeds_app = typer.Typer(help="List feeds and their status.", invoke_without_command=True)
app.add_typer(feeds_app, name="feeds")

# Modules that add their own commands with ``register(app)``.
COMMAND_MODULES: list[str] = ["api.cli_serve", "api.cli_inference", "api.cli_query",
                               "api.cli_learn", "api.cli_plan", "api.cli_navigation",
                               "api.cli_types", "api.cli_anticipate", "api.cli_golden",
                               "api.cli_export"]


@app.callback()
def main(
    ctx: typer.Context,
    data_dir: Annotated[Path | None, typer.Option(help="KB and snapshot directory "
                                                  "[default: ./data or $ROBOBRAIN_DATA_DIR]")] = None,
    graph: Annotated[str | None, typer.Option(help="'memory' or bolt://user:pass@host:port/db")] = None,
    media: Annotated[str | None, typer.Option(help="'file' or s3://bucket/prefix")] = None,
) -> None:
    overrides: dict[str, Any] = {}
    if data_dir is not None:
        overrides["data_dir"] = data_dir
    if graph is not None:
        overrides["graph"] = graph
    if media is not None:
        overrides["media"] = media
    ctx.obj = Settings(**overrides)


def settings_of(ctx: typer.Context) -> Settings:
    return ctx.obj if isinstance(ctx.obj, Settings) else ctx.find_root().obj


def progress_bar() -> Progress:
    return Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TextColumn("{task.fields[info]}"), TimeElapsedColumn(), console=err,
                    transient=False)


def build_with_progress(engine: Engine, description: str = "building graph", *,
                        snapshot_when_idle: bool = True) -> Any:
    """Drain the queue under a progress bar."""
    total = engine.kb.queue_length()
    with progress_bar() as bar:
        task = bar.add_task(description, total=total, info="")

        def tick(doc: Any, n_ops: int) -> None:
            bar.update(task, advance=1, info=f"{engine.store.count_edges():,} edges")

        report = engine.drain(progress=tick, snapshot_when_idle=snapshot_when_idle)
    return report


def open_engine(ctx: typer.Context) -> Engine:
    from api.runtime import open_engine as _open

    with err.status("loading graph from the KB"):
        return _open(settings_of(ctx))


# -- ingest ---------------------------------------------------------------------------------
@app.command()
def ingest(
    ctx: typer.Context,
    what: Annotated[str, typer.Argument(help="'wordnet', 'pybullet' (pybullet_data's object "
                                        "and robot models), 'imagenet' or 'coco' (category "
                                        "lists), or a feed file (.json / .jsonl)")],
    names_only: Annotated[bool, typer.Option("--names-only", help="WordNet: name nodes by "
                                             "lemma only (ambiguous), for the inference")] = False,
    apply: Annotated[bool, typer.Option(help="apply to the graph now (else only queue)")] = True,
    limit: Annotated[int | None, typer.Option(help="WordNet: only the first N synsets; "
                                              "imagenet / coco: the first N classes")] = None,
    media_dir: Annotated[Path | None, typer.Option(help="upload the media files the feeds "
                                                   "name from this directory")] = None,
    model: Annotated[list[str] | None, typer.Option(help="pybullet: only this model of "
                                                    "ingest/data/pybullet_synsets.toml (repeat)")] = None,
    sequential: Annotated[bool, typer.Option("--sequential", help="WordNet: submit every "
                                             "feed, then build in this one process, instead "
                                             "of a builder worker process beside the "
                                             "reader")] = False,
) -> None:
    """Submit feeds to the KB (queued atomically) and apply them to the graph.

    WordNet is read and submitted here while a builder worker process applies the queue
    (``engine.pipeline``), unless --sequential, --no-apply, this process may run on one core
    only, or another process is the KB's builder."""
    from ingest.errors import FeedError
    from ingest.parser import parse_file, submit_feeds

    settings = settings_of(ctx)
    if what == "wordnet" and apply and not sequential and len(os.sched_getaffinity(0)) > 1:
        # two processes only where two cores can run them: on one, the worker adds CPU
        _ingest_wordnet_pipelined(settings, names_only=names_only, limit=limit)
        return
    engine = open_engine(ctx)
    try:
        if what == "wordnet":
            submitted = _submit_wordnet(engine, settings, names_only=names_only, limit=limit)
        elif what == "pybullet":
            submitted = _submit_pybullet(engine, settings, model)
        elif what in ("imagenet", "coco"):
            submitted = _submit_categories(engine, settings, what, limit)
        else:
            path = Path(what)
            if not path.exists():
                error(f"no such file: {path} (give 'wordnet' or a feed file)")
                raise typer.Exit(EXIT_NOT_FOUND)
            try:
                feeds = parse_file(path)
                feeds = _with_media(settings, feeds, media_dir)
            except FeedError as exc:
                error(exc)
                raise typer.Exit(EXIT_INVALID) from None
            submitted = submit_feeds(engine.kb, feeds)
        _say_submitted(submitted)
        if apply and engine.kb.queue_length() and _builder_or_say(engine):
            report = build_with_progress(engine)
            _say_applied(report, engine.store.count_nodes(), engine.store.count_edges())
        if what not in ("wordnet", "pybullet", "imagenet", "coco") and len(submitted) == 1:
            out.print(submitted[0].id)
    finally:
        engine.close()


def _say_submitted(submitted: list[Any]) -> None:
    new = sum(1 for s in submitted if s.created)
    err.print(f"{len(submitted)} feed(s) in the KB, {new} new, "
              f"{len(submitted) - new} already there")


def _say_applied(report: Any, nodes: int, edges: int) -> None:
    err.print(f"applied {report.applied} feed(s), rejected {report.rejected}; "
              f"graph: {nodes:,} nodes, {edges:,} edges")
    for doc_id, reason in report.rejections[:10]:
        err.print(f"  rejected {doc_id}: {reason}", markup=False)


def _ingest_wordnet_pipelined(settings: Settings, *, names_only: bool,
                              limit: int | None) -> None:
    """WordNet read and submitted here while a spawned builder worker applies the queue
    (``engine.pipeline``): the two halves of the CPU overlap on two cores. The same lines
    as the sequential path; the worker's report comes back through its pipe."""
    from api.runtime import open_engine as open_full_engine
    from engine.pipeline import WorkerFailed, ingest_pipelined
    from ingest import wordnet
    from ingest.parser import submit_feeds

    _require_wordnet(settings)
    total, feeds = wordnet.counted_feeds(settings.wordnet_dir, names_only=names_only,
                                         limit=limit)
    with progress_bar() as bar:
        read = bar.add_task("reading WordNet 3.0", total=total, info="")
        build = bar.add_task("building graph (worker)", total=None, info="")
        count = [0]

        def submitted(feed: dict[str, Any], got: list[Any]) -> None:
            count[0] += len(got)
            bar.update(read, advance=feed.get("props", {}).get("synsets", 0),
                       info=f"{count[0]} feeds")

        def applied(done: int, to_apply: int, edges: int) -> None:
            bar.update(build, completed=done, total=to_apply, info=f"{edges:,} edges")

        try:
            result = ingest_pipelined(settings, feeds, submit=submit_feeds,
                                      open_engine=open_full_engine, on_submitted=submitted,
                                      on_applied=applied)
        except WorkerFailed as exc:
            bar.stop()
            _say_submitted(exc.submitted)
            error(exc)
            raise typer.Exit(EXIT_FAILURE) from None
        bar.update(read, completed=total)
        if result.report is None:
            bar.update(build, visible=False)
    _say_submitted(result.submitted)
    if result.builder is not None:
        err.print(f"queued: {result.builder} is the builder and applies them",
                  markup=False, highlight=False)
    elif result.report is not None and (result.report.applied + result.report.rejected
                                        + result.report.held):
        _say_applied(result.report, result.nodes, result.edges)


def _require_wordnet(settings: Settings) -> None:
    if not Path(settings.wordnet_dir, "data.noun").exists():
        error(f"WordNet 3.0 not found in {settings.wordnet_dir}: install the Debian package "
              "wordnet-base (make setup does) or set ROBOBRAIN_WORDNET_DIR")
        raise typer.Exit(EXIT_NOT_FOUND)


def _with_media(settings: Settings, feeds: list[Any], media_dir: Path | None) -> list[Any]:
    """Upload and key the media the feeds reference (only when some feed has media)."""
    if not any(p.has_media() for p in feeds):  # a bulk-checked feed has none
        return feeds
    from engine.media import open_media
    from ingest.media import attach_media

    store = open_media(settings)
    return [attach_media(p, store, media_dir=media_dir) for p in feeds]


def _submit_pybullet(engine: Engine, settings: Settings, names: list[str] | None) -> list[Any]:
    """Render and measure the mapped pybullet_data models (ingest/pybullet_objects.py)."""
    from engine.kb import Submitted
    from engine.media import open_media
    from ingest.pybullet_objects import MappingError, ingest_pybullet, load_mapping

    try:
        total = len(names) if names else len(load_mapping())
        with progress_bar() as bar:
            task = bar.add_task("rendering pybullet_data models", total=total, info="")
            pub = ingest_pybullet(engine, open_media(settings), names=names, progress=lambda e:
                                  bar.update(task, advance=1, info=e.name))
    except MappingError as exc:
        error(exc)
        raise typer.Exit(EXIT_INVALID) from None
    return [Submitted(pub.feed_id, pub.created)]


def _submit_categories(engine: Engine, settings: Settings, which: str,
                       limit: int | None) -> list[Any]:
    """ImageNet-1k's synsets (by WordNet offset) or COCO's categories (by name through the
    resolver) as one feed, after the list's trust prior (ingest/categories.py)."""
    from ingest.categories import CategoryError, ingest_categories

    try:
        return [ingest_categories(engine.kb, which, wordnet_dir=settings.wordnet_dir,
                                  limit=limit)]
    except CategoryError as exc:
        error(exc)
        raise typer.Exit(EXIT_INVALID) from None


def _submit_wordnet(engine: Engine, settings: Settings, *, names_only: bool,
                    limit: int | None) -> list[Any]:
    from ingest import wordnet
    from ingest.parser import submit_feeds

    _require_wordnet(settings)
    total, feeds = wordnet.counted_feeds(settings.wordnet_dir, names_only=names_only,
                                         limit=limit)
    submitted: list[Any] = []
    with progress_bar() as bar:
        task = bar.add_task("reading WordNet 3.0", total=total, info="")
        for feed in feeds:
            submitted.extend(submit_feeds(engine.kb, [feed]))
            bar.update(task, advance=feed.get("props", {}).get("synsets", 0),
                       info=f"{len(submitted)} feeds")
        bar.update(task, completed=total)
    return submitted


# -- stats ----------------------------------------------------------------------------------
def graph_stats(engine: Engine) -> dict[str, Any]:
    """Counts of the graph by type and by source, and a degree summary."""
    store = engine.store
    nodes_by_type, edges_by_type = store.counts_by_type()
    by_source: dict[str, int] = {}
    doc_source: dict[str, str] = {}
    degrees: list[int] = []
    bulk = getattr(store, "degrees", None)  # Bolt: one query instead of one per node
    degree_of: dict[str, int] = bulk() if callable(bulk) else {}
    for node in store.iter_nodes():
        missing = [s for s in node.sources if s not in doc_source]
        if missing:
            doc_source.update(engine.kb.sources_of(missing))
        for src in {doc_source.get(s, "?") for s in node.sources}:
            by_source[src] = by_source.get(src, 0) + 1
        d = degree_of.get(node.handle)
        degrees.append(d if d is not None else store.degree(node.handle))
    degrees.sort()
    n = len(degrees)
    summary = {
        "min": degrees[0] if n else 0, "median": degrees[n // 2] if n else 0,
        "mean": round(sum(degrees) / n, 3) if n else 0.0, "max": degrees[-1] if n else 0,
        "p99": degrees[min(n - 1, int(n * 0.99))] if n else 0,
    }
    return {
        "nodes": store.count_nodes(), "edges": store.count_edges(),
        "nodes_by_type": nodes_by_type, "edges_by_type": edges_by_type,
        "nodes_by_source": dict(sorted(by_source.items())), "degree": summary,
        "feeds": engine.kb.counts(), "queued": engine.kb.queue_length(),
        "store": store.kind,
    }


@app.command()
def stats(ctx: typer.Context,
          as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False
          ) -> None:
    """Nodes and edges by type and by source, degree summary, feed counts."""
    engine = open_engine(ctx)
    try:
        s = graph_stats(engine)
    finally:
        engine.close()
    if as_json:
        sys.stdout.write(json.dumps(s) + "\n")
        return
    out.print(f"[bold]{s['nodes']:,}[/] nodes, [bold]{s['edges']:,}[/] edges "
              f"({s['store']} store); feeds: {s['feeds']}, queued: {s['queued']}")
    for title, counts in (("nodes by type", s["nodes_by_type"]),
                          ("edges by type", s["edges_by_type"]),
                          ("nodes by source", s["nodes_by_source"])):
        table = Table(title=title)
        table.add_column("type" if "type" in title else "source")
        table.add_column("count", justify="right")
        for k, v in sorted(counts.items(), key=lambda kv: -kv[1]):
            table.add_row(k, f"{v:,}")
        out.print(table)
    out.print("degree: " + ", ".join(f"{k} {v}" for k, v in s["degree"].items()))


# -- rebuild / worker -----------------------------------------------------------------------
def _builder_or_say(engine: Engine) -> bool:
    """Take the KB's builder lease for this command, or say who builds (the feeds stay
    queued for that process) and return False."""
    from engine.lease import BuilderBusy, take_builder_role

    try:
        take_builder_role(engine)
    except BuilderBusy as exc:
        err.print(f"queued: {exc.lease.describe()} is the builder and applies them",
                  markup=False, highlight=False)
        return False
    return True


def apply_or_wait(engine: Engine, doc_id: str, *, timeout: float | None = None) -> None:
    """Apply the queue here; while another process is the KB's builder, wait for it to apply
    ``doc_id`` instead (at most ``apply_wait_s``), and if it has not, say so and exit 0: the
    document is in the KB and will be applied."""
    import time

    from engine.lease import BuilderBusy

    try:
        engine.drain()
        return
    except BuilderBusy as exc:
        builder = exc.lease.describe()
    deadline = time.monotonic() + (engine.settings.apply_wait_s if timeout is None
                                   else timeout)
    while time.monotonic() < deadline:
        doc = engine.kb.get(doc_id)
        if doc is None or doc.status != "queued":
            return
        time.sleep(0.05)
    err.print(f"queued: {builder} is the builder and applies it (document {doc_id})",
              markup=False, highlight=False)
    raise typer.Exit(0)


@app.command()
def rebuild(ctx: typer.Context) -> None:
    """Drop the graph and rebuild it from the KB (the single source of truth)."""
    from engine.lease import BuilderBusy, take_builder_role

    engine = open_engine(ctx)
    try:
        try:
            take_builder_role(engine)
        except BuilderBusy as exc:
            err.print(f"error: cannot rebuild while another process builds: {exc}",
                      markup=False, highlight=False)
            raise typer.Exit(EXIT_FAILURE) from None
        total = engine.kb.counts().get("applied", 0)
        with progress_bar() as bar:
            task = bar.add_task("rebuilding", total=total, info="")
            n_ops = engine.rebuild(progress=lambda d, n: bar.update(task, advance=1))
        err.print(f"rebuilt: {engine.store.count_nodes():,} nodes, "
                  f"{engine.store.count_edges():,} edges, {n_ops:,} operations")
    finally:
        engine.close()


@app.command()
def worker(
    ctx: typer.Context,
    forever: Annotated[bool, typer.Option("--forever", help="keep polling for new feeds")] = False,
    poll: Annotated[float, typer.Option(help="seconds between polls with --forever")] = 1.0,
    wait: Annotated[bool, typer.Option("--wait", help="if another process is the KB's "
                                       "builder, wait for it instead of exiting")] = False,
) -> None:
    """Apply queued feeds to the graph; exits when the queue is empty unless --forever.

    Only one process builds a KB (its builder lease): a second worker exits with status 1
    and says who builds, or with --wait waits until that process stops."""
    import time

    from engine.lease import BuilderBusy, LeaseError, take_builder_role

    engine = open_engine(ctx)
    try:
        try:
            take_builder_role(engine, wait=wait, on_wait=lambda lease: err.print(
                f"waiting: {lease.describe()} is the builder of this KB", markup=False,
                highlight=False))
        except BuilderBusy as exc:
            err.print(f"error: {exc}", markup=False, highlight=False)
            raise typer.Exit(EXIT_FAILURE) from None
        while True:
            if engine.kb.queue_length():
                # A polling worker snapshots by the ops threshold and on exit, not per poll.
                report = build_with_progress(engine, "applying feeds",
                                             snapshot_when_idle=not forever)
                err.print(f"applied {report.applied}, rejected {report.rejected}")
            if not forever:
                break
            time.sleep(poll)
        engine.save_snapshot()
    except LeaseError as exc:  # lost the lease mid-build: the new builder goes on
        err.print(f"error: {exc}", markup=False, highlight=False)
        raise typer.Exit(EXIT_FAILURE) from None
    finally:
        engine.close()


# -- feeds ----------------------------------------------------------------------------------
@feeds_app.callback()
def feeds_list(
    ctx: typer.Context,
    status: Annotated[str | None, typer.Option(help="queued, applied, rejected or held")] = None,
    limit: Annotated[int, typer.Option(help="how many")] = 50,
    as_json: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """List feeds with their status (``feeds show ID`` for one)."""
    if ctx.invoked_subcommand:
        return
    from engine.kb_protocol import open_kb

    settings = settings_of(ctx)
    kb = open_kb(settings.kb, Path(settings.data_dir))
    try:
        docs = kb.list_documents(status=status, limit=limit)
    finally:
        kb.close()
    rows = [_doc_summary(d) for d in docs]
    if as_json:
        sys.stdout.write(json.dumps(rows) + "\n")
        return
    table = Table()
    for col in ("id", "kind", "source", "status", "reason"):
        table.add_column(col)
    for r in rows:
        table.add_row(r["id"], r["kind"], r["source"], r["status"], r["reason"] or "")
    out.print(table)


@feeds_app.command("show")
def feeds_show(ctx: typer.Context, doc_id: str,
               as_json: Annotated[bool, typer.Option("--json")] = False) -> None:
    """One feed: status, rejection reason, metadata and body."""
    from engine.kb_protocol import open_kb

    settings = settings_of(ctx)
    kb = open_kb(settings.kb, Path(settings.data_dir))
    try:
        doc = kb.get(doc_id)
    finally:
        kb.close()
    if doc is None:
        error(f"no feed with id {doc_id} (list them with: robobrain feeds)")
        raise typer.Exit(EXIT_NOT_FOUND)
    full = {**_doc_summary(doc), "meta": doc.meta, "body": doc.body}
    if as_json:
        sys.stdout.write(json.dumps(full) + "\n")
    else:
        out.print_json(data=full)


def _doc_summary(doc: Any) -> dict[str, Any]:
    return {"id": doc.id, "kind": doc.kind, "source": doc.source, "status": doc.status,
            "reason": doc.reason, "received_at": doc.received_at,
            "applied_order": doc.applied_order}


for _module in COMMAND_MODULES:
    importlib.import_module(_module).register(app)
