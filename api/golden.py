"""Marking saved definitions golden (engine.golden), shared by ``/golden`` and ``robobrain
golden``: the program a golden query runs, its default expectation, and how each stands now.

A golden query calls a saved definition with fixed arguments. The program is frozen when it
is marked: the saved definitions it uses as they are then, and the call ``name $golden_p ...``
with the arguments as parameters (never spliced into the text), so a later edit of the
library does not change what the golden query checks; marking it again does.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import rql
from api.definitions import DefinitionLibrary
from engine.golden import Golden, check_expect, check_name, expect_now, golden_body, judge
from engine.store import GraphStore
from rql import ast as A

PARAM_PREFIX = "golden_"
MAX_RUN_MS = 500  # a golden query's run when it is marked (it runs after every builder batch)


class GoldenInputError(ValueError):
    """A request to mark a golden query that cannot be met (the message says how to fix it);
    ``not_found`` when the definition does not exist."""

    def __init__(self, message: str, *, not_found: bool = False) -> None:
        super().__init__(message)
        self.not_found = not_found


def golden_program(library: DefinitionLibrary, definition: str, args: list[Any]
                   ) -> tuple[str, dict[str, Any]]:
    """(program, params) that call the saved ``definition`` with ``args``."""
    library.refresh()
    d = library.get(definition)
    if d is None:
        names = ", ".join(x.name for x in library.list()[:10]) or "none saved yet"
        raise GoldenInputError(f"no saved definition '{definition}' (saved: {names}); save "
                               "it first with PUT /definitions/NAME", not_found=True)
    if len(args) != len(d.params):
        raise GoldenInputError(
            f"'{definition}' takes {len(d.params)} argument(s) ({', '.join(d.params) or '-'}), "
            f"got {len(args)}: pass one --arg (or one 'args' item) per parameter")
    prelude = needed_definitions(library, definition)
    call = definition + "".join(f" ${PARAM_PREFIX}{p}" for p in d.params)
    params = {f"{PARAM_PREFIX}{p}": a for p, a in zip(d.params, args, strict=True)}
    return f"{prelude}\n{call}", params


def needed_definitions(library: DefinitionLibrary, name: str) -> str:
    """The saved definitions ``name`` uses, itself included (transitively, in library
    order): what a golden query freezes, not the whole library."""
    sources = {d.name: d.source.strip() for d in library.list()}
    bodies: dict[str, A.Node] = {}
    for n, src in sources.items():
        try:
            st = rql.parse(src).statements[0]
        except (rql.RQLError, IndexError, RecursionError):
            continue
        if isinstance(st, A.Define):
            bodies[n] = st.body
    need: set[str] = set()
    todo = [name]
    while todo:
        n = todo.pop()
        if n in need or n not in bodies:
            continue
        need.add(n)
        todo.extend(_names(bodies[n]))
    return "\n".join(src for n, src in sources.items() if n in need)


def _names(node: Any) -> list[str]:
    """Every name an AST node refers to (a walk over its dataclass fields)."""
    out: list[str] = []
    stack = [node]
    while stack:
        x = stack.pop()
        if isinstance(x, A.Name):
            out.append(x.id)
        if isinstance(x, tuple | list):
            stack.extend(x)
        elif dataclasses.is_dataclass(x) and not isinstance(x, type):
            stack.extend(getattr(x, f.name) for f in dataclasses.fields(x)
                         if f.name not in ("span",) and not f.name.endswith("_span")
                         and not f.name.endswith("_spans"))
    return out


def prepare_golden(store: GraphStore, library: DefinitionLibrary, name: str, *,
                   definition: str | None, args: list[Any], expect: dict[str, Any] | None,
                   user: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """(golden document body, the answer now). Without ``expect``: the answer as it is now.
    Raises GoldenInputError / GoldenError (bad input) or rql.RQLError (the call fails)."""
    check_name(name)
    program, params = golden_program(library, definition or name, args)
    if expect is not None:
        check_expect(expect)
    t0 = time.perf_counter()
    answer = rql.execute(store, program, params=params)
    ms = (time.perf_counter() - t0) * 1e3
    if answer.get("truncated"):
        raise GoldenInputError(f"the answer is cut ({answer.get('reason')}): a golden query "
                               "must answer in full; narrow the definition or its arguments")
    if ms > MAX_RUN_MS:
        raise GoldenInputError(f"the query took {ms:.0f} ms; a golden query runs after every "
                               f"builder batch, so it may take at most {MAX_RUN_MS} ms: narrow it")
    body = golden_body(name, program, expect if expect is not None else expect_now(answer),
                       params=params, user=user, nonce=str(time.time_ns()))
    body["definition"] = definition or name
    return body, answer


def standing(store: GraphStore, goldens: dict[str, Golden]) -> list[dict[str, Any]]:
    """Each golden query in force with whether it holds on ``store`` now, and why not."""
    out = []
    for g in goldens.values():
        try:
            fails = judge(g.expect, rql.execute(store, g.program, params=g.params))
        except rql.RQLError as exc:
            fails = [f"the query failed: {exc}"]
        out.append({**g.to_dict(), "holds": not fails, "fails": fails})
    return out
