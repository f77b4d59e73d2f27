"""``robobrain types``: the edge-type registry C. ``types`` lists it (built-in and registered
types, and the legacy names that map to them); ``types add NAME --description ...`` registers
a type as an ``edge_type`` KB document (an admin's act; rebuild replays it)."""

from __future__ import annotations

import json
import sys
import time
from typing import Annotated

import typer
from rich.table import Table

from engine.lease import BuilderBusy
from engine.runtime import Engine


def register(app: typer.Typer) -> None:
    from api.cli import EXIT_INVALID, err, open_engine, out

    types_app = typer.Typer(help="The edge-type registry: list it, or register a type.",
                            invoke_without_command=True)
    app.add_typer(types_app, name="types")

    @types_app.callback()
    def types(
        ctx: typer.Context,
        as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
    ) -> None:
        """List the edge types (built-in and registered) and the legacy names mapped to them."""
        if ctx.invoked_subcommand is not None:
            return
        from engine.model import BUILTIN_EDGE_TYPES, LEGACY_EDGE_TYPES

        engine = open_engine(ctx)
        try:
            _apply_queue(engine)
            reg = engine.builder.registry()
            rows = [(n, reg.describe(n) or "", n in BUILTIN_EDGE_TYPES) for n in reg.names()]
        finally:
            engine.close()
        if as_json:
            sys.stdout.write(json.dumps({
                "types": [{"name": n, "description": d, "builtin": b} for n, d, b in rows],
                "legacy": LEGACY_EDGE_TYPES}) + "\n")
            return
        table = Table(title="edge types")
        for col in ("name", "description", "registered"):
            table.add_column(col)
        for n, d, b in rows:
            table.add_row(n, d, "built in" if b else "KB")
        out.print(table)
        legacy = ", ".join(f"{k} -> {v}" for k, v in sorted(LEGACY_EDGE_TYPES.items()))
        out.print(f"legacy names: {legacy}", markup=False, highlight=False)

    @types_app.command("add")
    def add(
        ctx: typer.Context,
        name: Annotated[str, typer.Argument(help="CamelCase type name, e.g. 'HasWeights'")],
        description: Annotated[str, typer.Option(
            "--description", "-d", help="what 'src NAME dst' means, e.g. 'src has the "
            "learned weights dst'")],
        user: Annotated[str, typer.Option(help="who registers it (an admin)")] = "admin",
    ) -> None:
        """Register an edge type (a KB document: every process and every rebuild replays
        it; feeds after it in the KB may use the type)."""
        from engine.edge_types import KIND, EdgeTypeError, registration

        try:
            body = registration(name, description, user=user, nonce=str(time.time_ns()))
        except EdgeTypeError as exc:
            err.print(f"error: {exc}", markup=False, highlight=False)
            raise typer.Exit(EXIT_INVALID) from None
        engine = open_engine(ctx)
        try:
            doc_id = engine.kb.submit(KIND, body, source=user).id
            builder = _apply_queue(engine)
            doc = engine.kb.get(doc_id)
        finally:
            engine.close()
        if doc is None or doc.status == "rejected":
            reason = doc.reason if doc is not None else "not stored"
            err.print(f"error: {reason}", markup=False, highlight=False)
            raise typer.Exit(EXIT_INVALID)
        state = "registered" if doc.status == "applied" else f"queued for {builder}"
        err.print(f"{state}: {name} ({description})", markup=False, highlight=False)


def _apply_queue(engine: Engine) -> str:
    """Apply the queue here if this process may build; else leave it to the KB's builder
    (a running server or worker), and name it."""
    try:
        engine.drain()
    except BuilderBusy as exc:
        return exc.lease.describe()
    return "the builder"
