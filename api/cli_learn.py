"""``robobrain learners`` and ``robobrain learn NAME``: run a knowledge producer.

    robobrain learners                       # name, version, trust prior, what it learns
    robobrain learn tpp --quick              # train + evaluate a tiny configuration
    robobrain learn tpp --publish            # ... and publish into the KB (a new version)
    robobrain learn tpp --publish --server http://127.0.0.1:8000 --api-key K
    robobrain learn planit --set label_kb=data/kb.sqlite --set labellers=40

``--set KEY=VALUE`` overrides one key of the producer's configuration (the value is read as
JSON where it parses, else as text, and must have the default's type); ``--json`` shows
the keys under ``config``.

Training shows a progress bar; the metrics print as a table (``--json``: one JSON object on
stdout). Publishing goes through the KB (or the server's ``POST /media`` and ``POST
/feeds``), never the graph store. An unknown producer exits 4; a bad configuration or a
rejected feed exits 3.
"""

from __future__ import annotations

import json
import sys
from typing import Annotated, Any

import typer
from rich.table import Table

from api.client import RoboBrainError
from ingest.publish import PublishError
from learners.registry import UnknownProducer, default_registry


def register(app: typer.Typer) -> None:
    from api.cli import (
        EXIT_FAILURE,
        EXIT_INVALID,
        EXIT_NOT_FOUND,
        err,
        open_engine,
        out,
        progress_bar,
        settings_of,
    )
    from api.cli_output import error

    @app.command()
    def learners(
        as_json: Annotated[bool, typer.Option("--json", help="print one JSON list")] = False,
    ) -> None:
        """List the registered knowledge producers (learners)."""
        rows = [{"name": p.name, "version": p.version, "trust_prior": p.trust_prior,
                 "description": p.description} for p in default_registry()]
        if as_json:
            sys.stdout.write(json.dumps(rows) + "\n")
            return
        table = Table(title="knowledge producers")
        for col in ("name", "version", "trust prior", "learns"):
            table.add_column(col)
        for r in rows:
            table.add_row(r["name"], r["version"], f"{r['trust_prior']:g}", r["description"])
        out.print(table)

    @app.command()
    def learn(
        ctx: typer.Context,
        name: Annotated[str, typer.Argument(help="a producer from 'robobrain learners'")],
        publish: Annotated[bool, typer.Option("--publish", help="publish the parameters "
                                              "(a new version; older ones stay)")] = False,
        quick: Annotated[bool, typer.Option("--quick", help="the tiny configuration "
                                            "(seconds)")] = False,
        seed: Annotated[int, typer.Option(help="seed of the run's data and users")] = 0,
        server: Annotated[str | None, typer.Option(help="publish to this RoboBrain server "
                                                   "instead of the local KB")] = None,
        api_key: Annotated[str | None, typer.Option(help="API key for --server "
                                                    "(contribute role)")] = None,
        overrides: Annotated[list[str] | None, typer.Option(
            "--set", help="override a configuration key: KEY=VALUE (repeatable)")] = None,
        as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
    ) -> None:
        """Train and evaluate a producer; with --publish, publish its parameters."""
        try:
            producer = default_registry().get(name)
        except UnknownProducer as exc:
            error(exc)
            raise typer.Exit(EXIT_NOT_FOUND) from None
        try:
            config = producer.config(quick=quick, seed=seed)
            config = with_overrides(name, config, overrides or [])
        except ValueError as exc:
            error(exc)
            raise typer.Exit(EXIT_INVALID) from None
        try:
            with progress_bar() as bar:
                task = bar.add_task(f"training {name}", total=None, info="")

                def tick(stage: str, done: int, total: int) -> None:
                    bar.update(task, completed=done, total=total, info=stage)

                model = producer.train(config, tick)
            with err.status(f"evaluating {name}"):
                model = model.with_metrics(producer.evaluate(model))
            result: dict[str, Any] = {"producer": name, "version": producer.version,
                                      "config": dict(model.config), "data": dict(model.data),
                                      "metrics": dict(model.metrics)}
            if publish:
                result["published"] = _publish(ctx, producer, model, server, api_key)
        except PublishError as exc:  # a ProducerError, or the KB / media store refused
            error(exc)
            raise typer.Exit(EXIT_INVALID) from None
        except RoboBrainError as exc:
            status = f" (HTTP {exc.status})" if exc.status else ""
            error(f"publishing to {server} failed{status}: {exc.message}")
            raise typer.Exit(EXIT_FAILURE) from None
        if as_json:
            sys.stdout.write(json.dumps(result) + "\n")
            return
        table = Table(title=f"{name} {producer.version}: metrics")
        table.add_column("metric")
        table.add_column("value", justify="right")
        for key, value in model.metrics.items():
            table.add_row(key, f"{value:.4f}")
        out.print(table)
        if publish:
            pub = result["published"]
            err.print(f"published feed {pub['feed_id']} ({pub['status']}"
                      f"{'' if pub['created'] else ', already in the KB'}):")
            for handle in pub["handles"]:
                out.print(f"  {handle}")

    def _publish(ctx: typer.Context, producer: Any, model: Any, server: str | None,
                 api_key: str | None) -> dict[str, Any]:
        from learners.publish import ClientSink, KBSink
        from learners.publish import publish as send

        publication = producer.publish(model)
        if server:
            from api.client import RoboBrainClient

            client = RoboBrainClient(server, api_key=api_key)
            sink = ClientSink(client)  # sets the trust prior when the key is an admin's
            with client, err.status(f"publishing to {server}"):
                done = send(publication, sink)
            if sink.trust_note:
                err.print(sink.trust_note)
        else:
            from engine.media import open_media

            engine = open_engine(ctx)
            try:
                with err.status("publishing into the KB"):
                    done = send(publication, KBSink(engine, open_media(settings_of(ctx))))
            finally:
                engine.close()
        return {"feed_id": done.feed_id, "created": done.created, "status": done.status,
                "handles": list(done.handles)}


def with_overrides(name: str, config: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """``config`` with each ``KEY=VALUE`` applied; a typo in a key or a value of the wrong
    type is refused before any training starts (a long run must not begin on a bad config)."""
    out = dict(config)
    for item in overrides:
        key, eq, text = item.partition("=")
        key = key.strip()
        if not eq or not key:
            raise ValueError(f"--set {item!r}: expected KEY=VALUE, e.g. --set seed=3")
        if key not in config:
            raise ValueError(f"--set {key}: {name} has no configuration key {key!r}; its keys: "
                             f"{', '.join(sorted(config))}")
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            value = text
        default = config[key]
        if isinstance(default, float) and type(value) is int:
            value = float(value)
        if default is not None and value is not None and type(value) is not type(default):
            raise ValueError(f"--set {key}={text}: {name}'s {key} takes a "
                             f"{type(default).__name__} (default {default!r}), and {text!r} "
                             f"reads as a {type(value).__name__}")
        out[key] = value
    return out
