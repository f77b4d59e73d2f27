"""Marking saved definitions golden (engine.golden), shared by ``/golden`` and ``robobrain
golden``: the program a golden query runs, its default expectation, and how each stands now.

A golden query calls a saved definition with fixed arguments. The program is frozen when it
is marked: the library's prelude as it is then, and the call ``name $golden_p ...`` with the
arguments as parameters (never spliced into the text), so a later edit of the library does
not change what the golden query checks; marking it again does.
"""

from __future__ import annotations

import time
from typing import Any

import rql
from api.definitions import DefinitionLibrary
from engine.golden import Golden, check_expect, check_name, expect_now, golden_body, judge
from engine.store import GraphStore

PARAM_PREFIX = "golden_"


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
    prelude, _, _ = library.prelude()
    call = definition + "".join(f" ${PARAM_PREFIX}{p}" for p in d.params)
    params = {f"{PARAM_PREFIX}{p}": a for p, a in zip(d.params, args, strict=True)}
    return f"{prelude}\n{call}", params


def prepare_golden(store: GraphStore, library: DefinitionLibrary, name: str, *,
                   definition: str | None, args: list[Any], expect: dict[str, Any] | None,
                   user: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """(golden document body, the answer now). Without ``expect``: the answer as it is now.
    Raises GoldenInputError / GoldenError (bad input) or rql.RQLError (the call fails)."""
    check_name(name)
    program, params = golden_program(library, definition or name, args)
    if expect is not None:
        check_expect(expect)
    answer = rql.execute(store, program, params=params)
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
