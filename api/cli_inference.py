"""Inference commands: ``explain HANDLE`` (why a node looks as it does), ``undo OP``
(reverse a merge or split, as a KB document a rebuild replays), ``trust SOURCE [VALUE]``
(an admin's prior trust in a source; beliefs are recomputed)."""

from __future__ import annotations

import json
import sys
import time
from typing import Annotated, Any

import typer
from rich.table import Table

from engine.oplog import TrustOp


def register(app: typer.Typer) -> None:
    from api.cli import EXIT_INVALID, EXIT_NOT_FOUND, apply_or_wait, err, open_engine, out
    from api.cli_output import error

    @app.command()
    def explain(
        ctx: typer.Context,
        handle: Annotated[str, typer.Argument(help="node handle, e.g. 'mug' or 'mug.n.04'")],
        as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
    ) -> None:
        """Why a node looks as it does: belief (sources, trust, feedback), the mentions it
        was built from, and the merges, splits and resolutions that shaped it."""
        from engine.inference.explain import explain as explain_node

        engine = open_engine(ctx)
        try:
            got = explain_node(engine.builder, handle)
        finally:
            engine.close()
        if got is None:
            error(f"no node '{handle}' and no operation on it")
            raise typer.Exit(EXIT_NOT_FOUND)
        if as_json:
            sys.stdout.write(json.dumps(got) + "\n")
            return
        _print_explanation(out, got)

    @app.command()
    def undo(
        ctx: typer.Context,
        op: Annotated[str, typer.Argument(help="operation id (shown by explain)")],
        force: Annotated[bool, typer.Option(help="undo even if later changes touched the "
                                                 "same records (not exact)")] = False,
        user: Annotated[str, typer.Option(help="who asks")] = "admin",
    ) -> None:
        """Reverse a merge or split exactly; the undo is a KB document, so rebuild replays
        it, and the same decision is not taken again."""
        engine = open_engine(ctx)
        try:
            body = {"op": op, "user": user, "nonce": str(time.time_ns()), "force": force}
            doc_id = engine.kb.submit("undo", body, source=user).id
            apply_or_wait(engine, doc_id)
            doc = engine.kb.get(doc_id)
        finally:
            engine.close()
        if doc is None or doc.status != "applied":
            reason = doc.reason if doc is not None else "not applied"
            error(reason)
            raise typer.Exit(EXIT_NOT_FOUND if "no operation" in (reason or "")
                             else EXIT_INVALID)
        err.print(f"undone: {op}")

    @app.command()
    def trust(
        ctx: typer.Context,
        source: Annotated[str | None, typer.Argument(help="source name, e.g. 'wordnet'")] = None,
        value: Annotated[float | None, typer.Argument(help="prior trust in [0, 1]")] = None,
        user: Annotated[str, typer.Option(help="who sets it")] = "admin",
    ) -> None:
        """Show the per-source trust priors, or set one (beliefs are recomputed)."""
        engine = open_engine(ctx)
        try:
            if value is None:
                table = engine.kb.trust()
                if source is not None:
                    table = {source: table.get(source, engine.builder.default_trust)}
                grid = Table(title=f"source trust (default {engine.builder.default_trust})")
                grid.add_column("source")
                grid.add_column("trust", justify="right")
                for s, t in sorted(table.items()):
                    grid.add_row(s, f"{t:g}")
                out.print(grid)
                return
            if not 0.0 <= value <= 1.0:
                error(f"trust must be in [0, 1], got {value}")
                raise typer.Exit(EXIT_INVALID)
            body = {"source": source, "trust": value, "user": user,
                    "nonce": str(time.time_ns())}
            doc_id = engine.kb.submit("trust", body, source=user).id
            apply_or_wait(engine, doc_id)
            doc = engine.kb.get(doc_id)
            if doc is None or doc.status != "applied":
                error(doc.reason if doc else "not applied")
                raise typer.Exit(EXIT_INVALID)
            [op] = [op for _, _, ops in engine.kb.ops(doc_id) for op in ops
                    if isinstance(op, TrustOp)]
            err.print(f"trust of '{source}' is {value:g}; beliefs recomputed: "
                      f"{op.nodes:,} nodes, {op.edges:,} edges changed")
        finally:
            engine.close()


def _print_evidence(out: Any, got: dict[str, Any]) -> None:
    """Each edge and the documents behind it: source, back pointer, keywords."""
    evidence = got.get("evidence", {})
    for e in got.get("edges", []):
        out.print(f"  edge {e['src']} -{e['type']}-> {e['dst']} (belief {e['belief']:.3f})",
                  markup=False)
        for d in e["sources"]:
            ev = evidence.get(d)
            if ev is None:
                continue
            kw = f"; keywords {', '.join(map(str, ev['keywords']))}" if ev["keywords"] else ""
            url = f" <{ev['source_url']}>" if ev["source_url"] else ""
            out.print(f"    from {ev['source']}{url} ({d[:12]}){kw}", markup=False)


def _print_explanation(out: Any, got: dict[str, Any]) -> None:
    if not got["exists"]:
        out.print(f"[bold]{got['handle']}[/] no longer exists; its history:")
    else:
        bm = got["belief_model"]
        out.print(f"[bold]{got['handle']}[/] ({got['type']}) '{got['name']}': belief "
                  f"{got['belief']:.3f}, degree {got['degree']}")
        srcs = ", ".join(f"{s} (trust {t:g})" for s, t in bm["sources"].items()) or "none"
        out.print(f"  sources: {srcs}; noisy-or prior {bm['prior_noisy_or']:.3f}; feedback "
                  f"+{bm['approvals']} / -{bm['disapprovals']} -> Beta posterior "
                  f"{bm['posterior']:.3f}")
        for m in got["mentions"]:
            out.print(f"  mention {m['ref']!r} from {m['source']} ({m['doc'][:12]}): "
                      f"context {', '.join(m['context'][:10]) or '-'}", markup=False)
        _print_evidence(out, got)
    table = Table(title="operations")
    for col in ("doc", "op", "id", "what", "reason / score"):
        table.add_column(col)
    for h in got["history"]:
        kind = h["op"]
        if kind == "resolve":
            what = f"ref {h['ref']}"
            why = f"{h.get('reason', '')} ({h.get('score', 0):.2f})"
        elif kind == "merge":
            what = f"merge({h['src']}, {h['into']}) -> {h['into']}"
            why = f"{h.get('reason', '')} ({h.get('score', 0):.2f})"
        elif kind == "split":
            what = f"split({h['node']} -> {h['node']}, {h['part']})"
            why = f"{h.get('reason', '')}; scores {h.get('scores')}"
        elif kind == "undo":
            what = f"undo {h.get('op')}"
            why = h.get("kind", "")
        else:
            what = " ".join(f"{k}={v}" for k, v in h.items() if k not in ("doc", "op"))
            why = ""
        table.add_row(h["doc"][:12], kind, h.get("id", ""), what, why)
    out.print(table)
    if got["edge_ops"] > 20:
        out.print(f"  ({got['edge_ops'] - 20} more edge operations not shown)")
