"""``robobrain query``: run RQL from the command line (``--explain``: its plan).

    robobrain query "fetch ({name: 'Human'}) -> ['CanUse'] -> (v)"
    robobrain query --json --param who=Human "fetch ({name: \\$who}) -> ['CanUse'] -> (v)"
    robobrain query -f plan.rql --limit 10
    robobrain query --explain -f plan.rql          # the plan (and Cypher), nothing runs
    robobrain query --as-of 2026-12-01T00:00Z -f plan.rql   # as the graph stood then
    robobrain query --as-of 1234 -f plan.rql       # ... at KB position 1234
    robobrain query --graph file:robot.rbk -f plan.rql      # offline, from an export

``--as-of`` answers on the graph rebuilt from the KB up to that position or time (an
interval snapshot plus a bounded replay, engine/asof.py); ``--graph file:PATH`` answers from
an offline export (``robobrain export``), with no data dir. Either notes on stderr which KB
position the answer reflects; with ``--json`` the answer's ``as_of`` says it.

``--json`` prints the answer JSON (rql/answer.py) alone on stdout. A program that is
rejected exits 3 with the positioned message (line:column, caret, expected) on stderr; a
missing file or node exits 4; a failing store exits 1.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer


def parse_params(items: list[str] | None) -> dict[str, Any]:
    """``k=v`` pairs; ``v`` is read as JSON when it is JSON (numbers, true, lists), else
    as a string."""
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, raw = item.partition("=")
        key = key.strip().lstrip("$")
        if not sep or not key.isidentifier():
            raise typer.BadParameter(f"{item!r}: write name=value, e.g. --param who=Human",
                                     param_hint="--param")
        try:
            out[key] = json.loads(raw)
        except ValueError:
            out[key] = raw
    return out


def _program_text(program: str | None, file: Path | None) -> str:
    from api.cli import EXIT_NOT_FOUND
    from api.cli_output import error

    if (program is None) == (file is None):
        error("give a PROGRAM or -f FILE (one of them)")
        raise typer.Exit(2)
    if file is not None:
        if str(file) == "-":
            return sys.stdin.read()
        if not file.exists():
            error(f"no such file: {file}")
            raise typer.Exit(EXIT_NOT_FOUND)
        return file.read_text(encoding="utf-8")
    assert program is not None
    return program


def _fail(exc: Exception) -> typer.Exit:
    """Print an RQL error on stderr; the exit code says what kind it was."""
    from api.cli import EXIT_FAILURE, EXIT_INVALID, EXIT_NOT_FOUND, err
    from rql.errors import RQLNotFoundError, RQLStoreError

    err.print(str(exc), markup=False, highlight=False)
    if isinstance(exc, RQLNotFoundError):
        return typer.Exit(EXIT_NOT_FOUND)
    if isinstance(exc, RQLStoreError):
        return typer.Exit(EXIT_FAILURE)
    return typer.Exit(EXIT_INVALID)


def _print_explain(out_: Any, plan: dict[str, Any]) -> None:
    out_.print("[bold]program[/]")
    out_.print(plan["program"], markup=False, highlight=False)
    out_.print("[bold]plan[/]")
    out_.print(plan["plan"], markup=False, highlight=False)
    if "cypher" in plan:
        out_.print("[bold]cypher[/]")
        cy = plan["cypher"]
        out_.print(cy if isinstance(cy, str) else json.dumps(cy, indent=2, default=str),
                   markup=False, highlight=False)


def _print_answer(answer: dict[str, Any]) -> None:
    """Nodes as a table, anything else as pretty JSON; truncation noted on stderr."""
    from rich.table import Table

    from api.cli import err, out

    result = answer["result"]
    if isinstance(result, list) and result and all(
            isinstance(v, dict) and v.get("kind") == "node" for v in result):
        table = Table()
        for col in ("handle", "name", "type", "belief"):
            table.add_column(col, justify="right" if col == "belief" else "left")
        for v in result:
            table.add_row(v["handle"], v["name"], v["type"], f"{v['belief']:.3f}")
        out.print(table)
    else:
        out.print_json(data=result)
    n = answer["stats"]["values"]
    note = f"{n} value{'s' if n != 1 else ''} in {answer['stats']['elapsed_ms']:.1f} ms"
    if answer["truncated"]:
        note += f"; truncated: {answer['reason']}"
    err.print(note, markup=False, highlight=False)


def register(app: typer.Typer) -> None:
    @app.command()
    def query(
        ctx: typer.Context,
        program: Annotated[str | None, typer.Argument(help="the RQL program")] = None,
        file: Annotated[Path | None, typer.Option("-f", "--file",
                                                  help="read the program from a file "
                                                       "('-': stdin)")] = None,
        param: Annotated[list[str] | None, typer.Option("--param", "-p",
                                                        help="bind $name: --param name=value "
                                                             "(JSON or text); repeatable")] = None,
        as_json: Annotated[bool, typer.Option("--json", help="print the answer JSON alone "
                                              "on stdout")] = False,
        explain: Annotated[bool, typer.Option("--explain", help="print the plan (and the "
                                              "Cypher) instead of running")] = False,
        limit: Annotated[int | None, typer.Option(help="answer size [default: "
                                                  "$ROBOBRAIN_RQL_DEFAULT_LIMIT]")] = None,
        as_of: Annotated[str | None, typer.Option(
            "--as-of", help="answer as the graph stood at this KB position (an integer) or "
            "ISO 8601 time (e.g. 2026-12-01T00:00Z; no zone: UTC)")] = None,
        graph: Annotated[str | None, typer.Option(
            "--graph", help="file:PATH: answer offline from an export (robobrain export) "
            "[default: the global --graph]")] = None,
    ) -> None:
        """Run an RQL program on the graph and print its answer."""
        import rql
        from api.cli import out, settings_of

        settings = settings_of(ctx)
        text = _program_text(program, file)
        params = parse_params(param)
        try:
            limits = rql.limits_from({"limit": limit} if limit is not None else None, settings)
            if explain:
                plan = rql.explain(text, params=params, limits=limits)
                if as_json:
                    sys.stdout.write(json.dumps(plan, default=str) + "\n")
                else:
                    _print_explain(out, plan)
                return
            rql.analyze(text, params=params, max_path_length=limits.max_path_length)
        except rql.RQLError as exc:
            raise _fail(exc) from None
        target = graph if graph is not None else settings.graph
        if target.startswith("file:"):
            if as_of is not None:
                _usage("--as-of and --graph file: together: an export holds one KB position")
            answer = _offline(target[len("file:"):], text, params, limits)
        elif as_of is not None:
            answer = _as_of(settings, text, params, limits, as_of)
        else:
            if graph is not None:
                _usage(f"--graph {graph!r}: give file:PATH (an export); the live graph is "
                       "the global option: robobrain --graph URL query ...")
            answer = _live(settings, text, params, limits)
        if as_json:
            sys.stdout.write(json.dumps(answer, default=str) + "\n")
        else:
            _print_answer(answer)
        if "as_of" in answer and not as_json:
            from api.cli import err

            at = answer["as_of"]
            err.print(f"as of KB position {at['position']}" + (f" ({at['time']})" if
                      at.get("time") else ""), markup=False, highlight=False)


def _usage(message: str) -> None:
    from api.cli_output import error

    error(message)
    raise typer.Exit(2)


def _live(settings: Any, text: str, params: dict[str, Any], limits: Any) -> dict[str, Any]:
    import rql
    from api.cli import err
    from api.runtime import open_graph

    with err.status("loading graph"):
        store = open_graph(settings)
    try:
        return rql.execute(store, text, params=params, limits=limits)
    except rql.RQLError as exc:
        raise _fail(exc) from None
    finally:
        store.close()


def _as_of(settings: Any, text: str, params: dict[str, Any], limits: Any,
           value: str) -> dict[str, Any]:
    """The answer on the graph as it stood at ``value`` (only the KB is opened)."""
    import rql
    from api.cli import EXIT_INVALID, err
    from api.cli_output import error
    from engine.asof import AsOfError, for_settings, resolve
    from engine.kb_protocol import open_kb
    from engine.runtime import SNAPSHOT_FILE

    kb = open_kb(settings.kb, Path(settings.data_dir))  # ROBOBRAIN_KB: sqlite or PostgreSQL
    try:
        try:
            at = resolve(kb, value)
            with err.status(f"rebuilding the graph as of KB position {at.position}"):
                store = for_settings(kb, settings, live_snapshot=Path(settings.data_dir)
                                     / SNAPSHOT_FILE).graph(at.position)
        except AsOfError as exc:
            error(f"--as-of: {exc}")
            raise typer.Exit(EXIT_INVALID) from None
        try:
            answer = rql.execute(store, text, params=params, limits=limits)
        except rql.RQLError as exc:
            raise _fail(exc) from None
    finally:
        kb.close()
    answer["as_of"] = at.to_dict()
    return answer


def _offline(path: str, text: str, params: dict[str, Any], limits: Any) -> dict[str, Any]:
    """The answer from an export file, with no data dir."""
    import rql
    from api.cli import EXIT_INVALID, EXIT_NOT_FOUND
    from api.cli_output import error
    from api.offline import OfflineClient
    from engine.export import ExportError

    if not Path(path).exists():
        error(f"no such export: {path} (write one with: robobrain export --program FILE "
              f"--out {path})")
        raise typer.Exit(EXIT_NOT_FOUND)
    try:
        return OfflineClient(path, limits=limits).query(text, params=params).raw
    except ExportError as exc:
        error(str(exc))
        raise typer.Exit(EXIT_INVALID) from None
    except rql.RQLError as exc:
        raise _fail(exc) from None
