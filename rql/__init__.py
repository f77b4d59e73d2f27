"""RQL, the Robot Query Library (dissertation section 6.6).

A small public face::

    parse(text)                   -> Program (resolved AST, rql/ast.py)
    analyze(text | Program)       -> Analysis (positioned RQLError if the program is wrong)
    execute(store, text, params=, limits=)  -> answer JSON (rql/answer.py)
    evaluate(store, text, params=, limits=) -> Result (raw Python values)
    explain(text)                 -> {"program", "plan", "cypher"?}
    print_program(Program)        -> text that parses back to the same AST

Example::

    >>> execute(store, "fetch ({name: 'Human'}) -> ['CanUse'] -> (v)")["result"]
    [{"kind": "node", "handle": "cup", ...}, ...]
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

from engine import model
from rql import ast
from rql.analyzer import Analysis, check_params
from rql.analyzer import analyze as _analyze
from rql.answer import make_answer, to_json
from rql.budget import end_run
from rql.errors import (
    RQLAnalysisError,
    RQLError,
    RQLLimitError,
    RQLNotFoundError,
    RQLStoreError,
    RQLSyntaxError,
    RQLTypeError,
)
from rql.interpreter import CompiledProgram, Limits
from rql.parser import parse
from rql.printer import print_expr, print_program

__all__ = [
    "Analysis", "Limits", "Prepared", "RQLAnalysisError", "RQLError", "RQLLimitError",
    "RQLNotFoundError", "RQLStoreError", "RQLSyntaxError", "RQLTypeError", "Result", "analyze",
    "ast", "evaluate", "execute", "explain", "limits_from", "parse", "prepare", "print_expr",
    "print_program", "to_json",
]


@dataclass(frozen=True)
class Prepared:
    """A parsed, analyzed and compiled program, ready to run any number of times."""

    source: str | None
    analysis: Analysis
    compiled: CompiledProgram


class Result:
    """A run's raw value (nodes, edges, paths, records, lists, scalars) and its cuts."""

    __slots__ = ("value", "reasons", "elapsed_s")

    def __init__(self, value: Any, reasons: list[str] | None = None,
                 elapsed_s: float = 0.0) -> None:
        self.value = value
        self.reasons = reasons if reasons is not None else []
        self.elapsed_s = elapsed_s

    @property
    def truncated(self) -> bool:
        return bool(self.reasons)

    def __repr__(self) -> str:
        return f"Result({self.value!r}, reasons={self.reasons!r})"


@lru_cache(maxsize=512)
def _prepare_text(source: str, max_path_length: int, registry: int) -> Prepared:
    prog = parse(source)
    an = _analyze(prog, source=source, max_path_length=max_path_length)
    return Prepared(source, an, CompiledProgram(an))


def prepare(program: str | ast.Program, *, max_path_length: int | None = None) -> Prepared:
    """Parse, analyze and compile (cached by program text); raises positioned RQLErrors."""
    mpl = max_path_length if max_path_length is not None else limits_from(None).max_path_length
    if isinstance(program, ast.Program):
        an = _analyze(program, max_path_length=mpl)
        return Prepared(None, an, CompiledProgram(an))
    return _prepare_text(program, mpl, len(model.EDGE_TYPES))


def analyze(
    program: str | ast.Program,
    *,
    params: Mapping[str, Any] | None = None,
    max_path_length: int | None = None,
) -> Analysis:
    """The analysis of a program (parse first if given text)."""
    prep = prepare(program, max_path_length=max_path_length)
    if params is not None:
        check_params(prep.analysis, params)
    return prep.analysis


@lru_cache(maxsize=1)
def _default_limits() -> Limits:
    from engine.settings import get_settings

    return Limits.from_settings(get_settings())


def limits_from(limits: Limits | Mapping[str, Any] | None, settings: Any = None) -> Limits:
    """Limits from a Limits, a dict of overrides (``{"limit": 10}``) or the settings."""
    if isinstance(limits, Limits):
        return limits
    base = Limits.from_settings(settings) if settings is not None else _default_limits()
    if limits:
        unknown = set(limits) - set(Limits.__dataclass_fields__)
        if unknown:
            raise RQLLimitError(f"unknown limit {sorted(unknown)[0]!r}",
                                expected=[repr(k) for k in Limits.__dataclass_fields__])
        base = base.replace(**dict(limits))
    return base


def evaluate(
    store: Any,
    program: str | ast.Program | Prepared,
    *,
    params: Mapping[str, Any] | None = None,
    limits: Limits | Mapping[str, Any] | None = None,
    settings: Any = None,
) -> Result:
    """Run a program on ``store`` and return its raw value (no JSON conversion)."""
    t0 = time.perf_counter()
    lim = limits if type(limits) is Limits and settings is None else limits_from(limits,
                                                                                settings)
    if not 0 <= lim.limit <= lim.max_limit:
        lim.check()
    prep = program if type(program) is Prepared else prepare(
        program, max_path_length=lim.max_path_length)
    if params is None:
        params = {}
    try:
        wanted = prep.analysis.params
        if wanted and not wanted <= params.keys():
            check_params(prep.analysis, params)
        value, ctx = prep.compiled.run(store, params, lim)
    except RQLError as err:
        if prep.source is not None:
            err.attach_source(prep.source)
        raise
    finally:
        end_run()  # a long-run turn (rql/budget.py) goes to the next program
    return Result(value, ctx.reasons, time.perf_counter() - t0)


def execute(
    store: Any,
    program: str | ast.Program | Prepared,
    *,
    params: Mapping[str, Any] | None = None,
    limits: Limits | Mapping[str, Any] | None = None,
    settings: Any = None,
) -> dict[str, Any]:
    """Run a program on ``store``; the answer JSON of rql/answer.py.

    ``params`` binds ``$name``s; ``limits`` overrides the settings' ``rql_*`` bounds.
    Raises RQLError subclasses (syntax 400, analysis / type / limit 422, not found 404,
    store 503). Cost: one cached parse per distinct text, then index lookups and the
    traversal itself.
    """
    t0 = time.perf_counter()
    lim = limits_from(limits, settings).check()
    res = evaluate(store, program, params=params, limits=lim)
    return make_answer(res.value, limit=lim.limit, reasons=res.reasons,
                       elapsed_s=time.perf_counter() - t0)


def explain(
    program: str | ast.Program,
    *,
    params: Mapping[str, Any] | None = None,
    limits: Limits | Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """How a program would run: its normalized text, the fetch plans, and (when the
    Cypher generator is installed) the Cypher it compiles to."""
    lim = limits_from(limits)
    prep = prepare(program, max_path_length=lim.max_path_length)
    an = prep.analysis
    lines = []
    for st in an.program.statements:
        if isinstance(st, ast.Define):
            kind = f"function of {', '.join(st.params)}" if st.params else "value (lazy)"
            lines.append(f"define {st.name}: {kind}")
    lines += [p.describe() for p in prep.compiled.plans]
    if an.params:
        lines.append("parameters: " + ", ".join("$" + p for p in sorted(an.params)))
    lines.append(f"limits: answer {lim.limit} values (max {lim.max_limit}), paths up to "
                 f"{lim.max_path_length} hops, {lim.time_budget_s:g} s")
    out: dict[str, Any] = {"program": print_program(an.program), "plan": "\n".join(lines)}
    try:
        from rql import cypher  # written separately; optional here
    except ImportError:
        return out
    try:
        out["cypher"] = cypher.explain(an, params=params) if hasattr(cypher, "explain") \
            else str(cypher.to_cypher(an))
    except RQLError as err:
        out["cypher"] = f"(not expressible in Cypher: {err.message})"
    return out
