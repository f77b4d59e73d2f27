"""``robobrain golden`` (golden queries that guard every ingest), ``robobrain feeds approve ID``
(an admin releases a held feed) and ``robobrain gaps`` (the most-asked unanswered questions);
docs/golden.md."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.table import Table

import rql
from api.definitions import DefinitionLibrary
from api.golden import GoldenInputError, prepare_golden, standing
from engine.books import open_book_db
from engine.gaps import GAPS_FILE, GapBook
from engine.golden import KIND, GoldenError, retire_body
from engine.golden_guard import NotHeld
from engine.lease import BuilderBusy
from engine.runtime import Engine


def _arg(text: str) -> Any:
    """A ``--arg``: JSON when it parses as JSON (3, true, ["a"]), else the text itself."""
    try:
        return json.loads(text)
    except ValueError:
        return text


def _apply_queue(engine: Engine) -> str | None:
    """Apply the queue here if this process may build; else name the builder that will."""
    try:
        engine.drain()
    except BuilderBusy as exc:
        return exc.lease.describe()
    return None


def register(app: typer.Typer) -> None:
    from api.cli import (  # the group's helpers (api.cli imports this module to register it)
        EXIT_INVALID,
        EXIT_NOT_FOUND,
        err,
        feeds_app,
        open_engine,
        out,
        settings_of,
    )

    golden_app = typer.Typer(help="Golden queries: saved definitions whose answer every feed "
                             "must keep (a feed that changes one is held for review).",
                             invoke_without_command=True)
    app.add_typer(golden_app, name="golden")

    def say(text: str) -> None:
        err.print(text, markup=False, highlight=False)

    @golden_app.callback()
    def golden(ctx: typer.Context, as_json: Annotated[bool, typer.Option("--json")] = False
               ) -> None:
        """List the golden queries in force, whether each holds now, and the held feeds."""
        if ctx.invoked_subcommand is not None:
            return
        engine = open_engine(ctx)
        try:
            rows = standing(engine.store, engine.guard.goldens())
            held = engine.kb.counts().get("held", 0)
        finally:
            engine.close()
        if as_json:
            sys.stdout.write(json.dumps({"golden": rows, "held": held}) + "\n")
            return
        table = Table(title=f"golden queries ({held} feed(s) held)")
        for col in ("name", "expect", "holds", "program"):
            table.add_column(col)
        for g in rows:
            call = g["program"].rsplit("\n", 1)[-1]
            table.add_row(g["name"], json.dumps(g["expect"]),
                          "yes" if g["holds"] else "no: " + "; ".join(g["fails"]),
                          f"{call} {json.dumps(g['params'])}")
        out.print(table)

    @golden_app.command("mark")
    def mark(
        ctx: typer.Context,
        name: Annotated[str, typer.Argument(help="the golden query's name")],
        definition: Annotated[str | None, typer.Option(
            help="the saved definition it calls [default: NAME]")] = None,
        arg: Annotated[list[str] | None, typer.Option(
            "--arg", help="an argument of the definition, one per parameter (JSON, or text)")
        ] = None,
        equals: Annotated[str | None, typer.Option(
            help="expected values by identity, as a JSON list [default: the answer now]")
        ] = None,
        contains: Annotated[str | None, typer.Option(help="a node handle or name the "
                                                     "answer must contain")] = None,
        at_least: Annotated[int | None, typer.Option(help="the answer has at least N "
                                                     "values")] = None,
        belief_above: Annotated[float | None, typer.Option(
            help="every value (the --contains one) believed above B")] = None,
        user: Annotated[str, typer.Option(help="who marks it")] = "operator",
    ) -> None:
        """Mark a saved definition golden (a KB document; rebuild replays it). Marking a
        name again replaces it and releases the feeds it held, to be checked again."""
        expect: dict[str, Any] = {}
        if equals is not None:
            try:
                expect["equals"] = json.loads(equals)
            except ValueError:
                say(f"error: --equals must be a JSON list, e.g. '[\"cup\"]', got {equals!r}")
                raise typer.Exit(EXIT_INVALID) from None
        for key, value in (("contains", contains), ("at_least", at_least),
                           ("belief_above", belief_above)):
            if value is not None:
                expect[key] = value
        engine = open_engine(ctx)
        library = DefinitionLibrary(engine.kb)
        try:
            try:
                body, _ = prepare_golden(engine.store, library, name, definition=definition,
                                         args=[_arg(a) for a in arg or []],
                                         expect=expect or None, user=user)
            except GoldenInputError as exc:
                say(f"error: {exc}")
                raise typer.Exit(EXIT_NOT_FOUND if exc.not_found else EXIT_INVALID) from None
            except (GoldenError, rql.RQLError) as exc:
                say(f"error: {exc}")
                raise typer.Exit(EXIT_INVALID) from None
            doc_id = engine.kb.submit(KIND, body, source=user).id
            builder = _apply_queue(engine)
            doc = engine.kb.get(doc_id)
        finally:
            library.close()
            engine.close()
        if doc is not None and doc.status == "rejected":
            say(f"error: {doc.reason}")
            raise typer.Exit(EXIT_INVALID)
        state = "golden" if builder is None else f"queued for {builder}"
        say(f"{state}: {name} expects {json.dumps(body['expect'])}")

    @golden_app.command("remove")
    def remove(ctx: typer.Context, name: str,
               user: Annotated[str, typer.Option(help="who retires it (an admin)")] = "admin"
               ) -> None:
        """Retire a golden query (its held feeds are checked again without it)."""
        engine = open_engine(ctx)
        try:
            if name not in engine.guard.goldens():
                say(f"error: no golden query '{name}' (robobrain golden lists them)")
                raise typer.Exit(EXIT_NOT_FOUND)
            engine.kb.submit(KIND, retire_body(name, user=user, nonce=str(time.time_ns())),
                             source=user)
            builder = _apply_queue(engine)
        finally:
            engine.close()
        say(f"retired: {name}" if builder is None else f"queued for {builder}: retire {name}")

    @golden_app.command("holds")
    def holds(ctx: typer.Context,
              all_: Annotated[bool, typer.Option("--all", help="released ones too")] = False,
              as_json: Annotated[bool, typer.Option("--json")] = False) -> None:
        """The feeds held for review: which golden query each broke and how."""
        engine = open_engine(ctx)
        try:
            rows = []
            for h in engine.guard.holds.list(open_only=not all_, limit=10**6):
                doc = engine.kb.get(h.doc_id)
                rows.append({**h.to_dict(), "status": doc.status if doc else "missing"})
        finally:
            engine.close()
        if as_json:
            sys.stdout.write(json.dumps(rows) + "\n")
            return
        table = Table(title="held feeds")
        for col in ("id", "status", "reason", "released"):
            table.add_column(col)
        for r in rows:
            table.add_row(r["doc_id"], r["status"], r["reason"],
                          f"{r['released']} by {r['released_by']}" if r["released"] else "")
        out.print(table)

    @feeds_app.command("approve")
    def approve(ctx: typer.Context, doc_id: str,
                user: Annotated[str, typer.Option(help="who approves it (an admin)")] = "admin"
                ) -> None:
        """Approve a held feed: queued again, applied without the golden check, after what
        is queued now."""
        engine = open_engine(ctx)
        try:
            try:
                engine.guard.holds.approve(doc_id, user=user)
            except KeyError:
                say(f"error: no feed with id {doc_id} (robobrain feeds --status held)")
                raise typer.Exit(EXIT_NOT_FOUND) from None
            except NotHeld as exc:
                say(f"error: {exc}")
                raise typer.Exit(EXIT_INVALID) from None
            builder = _apply_queue(engine)
            doc = engine.kb.get(doc_id)
        finally:
            engine.close()
        where = f"queued for {builder}" if builder is not None else doc.status
        say(f"approved: {doc_id} ({where})")

    @app.command("gaps")
    def gaps(ctx: typer.Context,
             limit: Annotated[int, typer.Option(help="how many")] = 20,
             as_json: Annotated[bool, typer.Option("--json")] = False) -> None:
        """The most-asked RQL questions answered empty, most asked first (GET /gaps also
        asks each again and drops the ones answered since)."""
        settings = settings_of(ctx)
        book = GapBook(open_book_db(settings.kb, Path(settings.data_dir), GAPS_FILE))
        try:
            rows = [g.to_dict() for g in book.top(limit)]
        finally:
            book.close()
        if as_json:
            sys.stdout.write(json.dumps(rows) + "\n")
            return
        table = Table(title="unanswered questions")
        for col in ("asked", "why", "program", "params"):
            table.add_column(col)
        for g in rows:
            table.add_row(str(g["asked"]), g["why"], g["program"], json.dumps(g["params"]))
        out.print(table)
