"""The RQL interpreter for any GraphStore (native on the memory store).

An analyzed program is compiled once into Python closures (``fn(ctx, env) -> value``),
one per AST node, so running it costs a few calls per node and no tree walking; the
compiled program is cached with its analysis (see ``rql.prepare``). Definitions without
parameters are evaluated lazily, at most once per run; functions and lambdas are
:class:`~rql.values.Closure` values. Fetches mean what rql/fetch.py says; the backend that
runs them (the matcher, natively or through the protocol, or Cypher) is chosen once per
store kind, and the program is compiled once per backend.

Limits (:class:`Limits`): a fetch stops at ``max_limit`` matches (the answer says it was
cut). Time and memory are kept by one :class:`~rql.budget.Budget` per run, which every fetch
backend and built-in loop reports to: when the time budget is spent, fetches stop (the
answer says so), and at the budget plus a small slack the run is aborted with
:class:`~rql.errors.RQLLimitError`; values the run makes (lists, strings, matches) are
charged against the memory budget, and a run over it is aborted the same way.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from engine.memory import MemoryStore
from engine.model import Edge, Node
from rql import ast as A
from rql.analyzer import Analysis
from rql.budget import Budget, check_int
from rql.builtins import BUILTINS, truthy
from rql.cypher_run import CYPHER, runner
from rql.errors import RQLError, RQLLimitError, RQLTypeError
from rql.fetch import FetchBackend, FetchRunner, FetchSpec, stopped_at
from rql.matcher import MEMORY, PROTOCOL
from rql.values import (
    BuiltinFn,
    Closure,
    Function,
    Partial,
    Path,
    Record,
    describe,
    get_attr,
    identity,
)


@dataclass(frozen=True)
class Limits:
    """Bounds on one run; defaults are engine.settings.Settings' ``rql_*`` values."""

    limit: int = 1000
    max_limit: int = 100_000
    max_path_length: int = 6
    time_budget_s: float = 5.0
    memory_budget_bytes: int = 64 * 1024 * 1024

    @classmethod
    def from_settings(cls, settings: Any, **overrides: Any) -> Limits:
        lim = cls(
            limit=settings.rql_default_limit, max_limit=settings.rql_max_limit,
            max_path_length=settings.rql_max_path_length,
            time_budget_s=settings.rql_time_budget_s,
            memory_budget_bytes=settings.rql_memory_budget_bytes,
        )
        return lim.replace(**overrides) if overrides else lim

    def replace(self, **kw: Any) -> Limits:
        d = {**self.__dict__, **{k: v for k, v in kw.items() if v is not None}}
        return Limits(**d)

    def check(self) -> Limits:
        """Refuse an answer size above the maximum (asking for more is a client error)."""
        if self.limit < 0:
            raise RQLLimitError(f"limit must be >= 0, not {self.limit}")
        if self.limit > self.max_limit:
            raise RQLLimitError(
                f"limit {self.limit} exceeds the maximum of {self.max_limit} (rql_max_limit)",
                expected=[f"a limit <= {self.max_limit}"])
        return self


_BUILTIN_FNS = {name: BuiltinFn(name, len(b.params), b.impl) for name, b in BUILTINS.items()}


class Context:
    """State of one run: store access, parameters, limits, memo of definitions, and the
    run's :class:`~rql.budget.Budget` (``tick`` / ``fetch_tick`` / ``charge`` are its
    bound methods, so a loop pays one call per report)."""

    __slots__ = ("store", "access", "params", "limits", "memo", "program", "reasons",
                 "budget", "tick", "fetch_tick", "charge", "charge_list")

    def __init__(self, store: Any, program: Code, params: Mapping[str, Any],
                 limits: Limits, backend: FetchBackend = MEMORY) -> None:
        self.store = store
        self.access = backend.access(store)
        self.params = params
        self.limits = limits
        self.program = program
        self.memo: dict[str, Any] = {}
        self.reasons: list[str] = []
        b = self.budget = Budget(limits.time_budget_s, limits.memory_budget_bytes)
        self.tick = b.tick  # loops: aborts the run past the budget plus slack
        self.fetch_tick = b.fetch_tick  # matching: a spent budget stops the fetch
        self.charge = b.charge  # bytes of a value about to be made
        self.charge_list = b.charge_list

    def truncate(self, reason: str) -> None:
        if reason not in self.reasons:
            self.reasons.append(reason)

    def node(self, handle: str) -> Node | None:
        return self.access.node(handle)

    def value(self, name: str) -> Any:
        try:
            return self.memo[name]
        except KeyError:
            v = self.memo[name] = self.program.values[name](self, {})
            return v

    def call(self, fn: Any, args: tuple | list) -> Any:
        return call(self, fn, args)


def call(ctx: Context, fn: Any, args: tuple | list) -> Any:
    """Apply an RQL function value to arguments (partial and over-application included)."""
    ctx.tick()
    if type(fn) is Closure and len(args) == fn.arity:  # the common case, quickly
        env = dict(fn.env)
        env.update(zip(fn.params, args, strict=True))
        return fn.body(ctx, env)
    if not isinstance(fn, Function):
        raise RQLTypeError(f"{describe(fn)} is not a function; it cannot take arguments")
    while True:
        if isinstance(fn, Partial):
            args = (*fn.args, *args)
            fn = fn.fn
        n = fn.arity
        if len(args) < n:
            return Partial(fn, tuple(args))
        head, rest = args[:n], args[n:]
        if isinstance(fn, BuiltinFn):
            result = fn.impl(ctx, *head)
        else:
            assert isinstance(fn, Closure)
            env = dict(fn.env)
            env.update(zip(fn.params, head, strict=True))
            result = fn.body(ctx, env)
        if not rest:
            return result
        if not isinstance(result, Function):
            raise RQLTypeError(
                f"'{fn.name}' takes {n} argument{'s' if n != 1 else ''} but is given "
                f"{n + len(rest)}")
        fn, args = result, rest


Compiled = Callable[[Context, dict], Any]


def _spanned(span: A.Span, err: RQLError) -> RQLError:
    if not err.span:
        err.span = span
    return err


def backend_for(store: Any) -> FetchBackend:
    """How fetches run on ``store``: natively on the memory store, as Cypher where the store
    offers ``run_cypher`` (Bolt), through the GraphStore protocol elsewhere."""
    if type(store) is MemoryStore:
        return MEMORY
    if runner(store) is not None:
        return CYPHER
    return PROTOCOL


class Code:
    """A program's closures for one fetch backend (compiled once per backend)."""

    def __init__(self, analysis: Analysis, backend: FetchBackend) -> None:
        self.analysis = analysis
        self.backend = backend
        self.values: dict[str, Compiled] = {}
        self.functions: dict[str, Closure] = {}
        self.plans: list[FetchSpec] = []
        self._plan_of: dict[int, FetchRunner] = {}
        self._spec_of: dict[int, FetchSpec] = {}
        c = _Compiler(self)
        for st in analysis.program.statements:
            if isinstance(st, A.Define):
                if st.params:
                    body = c.expr(st.body, frozenset(st.params))
                    self.functions[st.name] = Closure(st.name, st.params, body, {})
                else:
                    self.values[st.name] = c.expr(st.body, frozenset())
        assert analysis.answer is not None
        self.answer_plan: FetchRunner | None = None
        target = analysis.answer
        if isinstance(target, A.Name) and target.id in self.values:
            target = analysis.definitions[target.id].body  # the last line defines the answer
        if isinstance(target, A.Fetch):
            c.expr(target, frozenset())
            self.answer_plan = self._plan_of[id(target)]
        self.answer = c.expr(analysis.answer, frozenset())


class CompiledProgram:
    """An analyzed program turned into closures; reusable across runs and stores. The
    fetch backend is chosen once per run from the store (:func:`backend_for`), and the
    program is compiled once per backend."""

    def __init__(self, analysis: Analysis) -> None:
        self.analysis = analysis
        self._code: dict[str, Code] = {MEMORY.name: Code(analysis, MEMORY)}
        self.plans: list[FetchSpec] = self._code[MEMORY.name].plans  # for explain

    def code(self, backend: FetchBackend) -> Code:
        """The program's closures for ``backend``."""
        code = self._code.get(backend.name)
        if code is None:
            code = self._code[backend.name] = Code(self.analysis, backend)
        return code

    def run(self, store: Any, params: Mapping[str, Any], limits: Limits) -> tuple[Any, Context]:
        """Evaluate the answer; returns it and the run's context (truncation reasons)."""
        backend = backend_for(store)
        code = self.code(backend)
        ctx = Context(store, code, params, limits, backend)
        try:
            if code.answer_plan is not None:  # the answer is a fetch: ask for limit + 1 only
                value = code.answer_plan(ctx, {}, limits.limit + 1)
                ctx.charge_list(value)
            else:
                value = code.answer(ctx, {})
        except RecursionError:
            raise RQLLimitError("the program nests too deeply to evaluate") from None
        return value, ctx


class _Compiler:
    def __init__(self, prog: Code) -> None:
        self.prog = prog
        self.an = prog.analysis
        self.backend = prog.backend

    def expr(self, e: A.Expr, local: frozenset[str]) -> Compiled:
        method = getattr(self, "c_" + type(e).__name__, None)
        if method is None:
            raise RQLTypeError(f"cannot evaluate {type(e).__name__}", span=e.span)
        return method(e, local)

    def c_Literal(self, e: A.Literal, local: frozenset[str]) -> Compiled:
        v = e.value
        try:
            check_int(v)
        except RQLError as err:
            raise _spanned(e.span, err) from None
        return lambda ctx, env: v

    def c_ListExpr(self, e: A.ListExpr, local: frozenset[str]) -> Compiled:
        items = [self.expr(i, local) for i in e.items]
        size = 56 + 8 * len(items)

        def list_expr(ctx: Context, env: dict) -> list:
            ctx.charge(size)
            return [f(ctx, env) for f in items]

        return list_expr

    def c_Name(self, e: A.Name, local: frozenset[str]) -> Compiled:
        name = e.id
        if name in local:
            return lambda ctx, env: env[name]
        if name in self.prog.functions:
            fn = self.prog.functions[name]
            return lambda ctx, env: fn
        if name in self.prog.values:
            return lambda ctx, env: ctx.value(name)
        if name in _BUILTIN_FNS:
            b = _BUILTIN_FNS[name]
            return lambda ctx, env: b
        raise RQLTypeError(f"unknown name '{name}'", span=e.span)

    def c_Param(self, e: A.Param, local: frozenset[str]) -> Compiled:
        name, span = e.name, e.span

        def param(ctx: Context, env: dict) -> Any:
            try:
                return ctx.params[name]
            except KeyError:
                raise _spanned(span, RQLTypeError(f"the parameter ${name} is not bound")) from None

        return param

    def c_Attr(self, e: A.Attr, local: frozenset[str]) -> Compiled:
        obj, name, span = self.expr(e.obj, local), e.name, e.span

        def attr(ctx: Context, env: dict) -> Any:
            try:
                return get_attr(obj(ctx, env), name)
            except RQLError as err:
                raise _spanned(span, err) from None

        return attr

    def c_Lambda(self, e: A.Lambda, local: frozenset[str]) -> Compiled:
        params = e.params
        body = self.expr(e.body, local | frozenset(params))
        return lambda ctx, env: Closure("λ", params, body, env)

    def c_UnaryOp(self, e: A.UnaryOp, local: frozenset[str]) -> Compiled:
        o, span = self.expr(e.operand, local), e.span
        if e.op == "not":
            return lambda ctx, env: not truthy(o(ctx, env))

        def neg(ctx: Context, env: dict) -> Any:
            v = o(ctx, env)
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise RQLTypeError(f"'-' needs a number, not {describe(v)}", span=span)
            try:
                return check_int(-v)
            except RQLError as err:
                raise _spanned(span, err) from None

        return neg

    def c_BinOp(self, e: A.BinOp, local: frozenset[str]) -> Compiled:
        left, right, span, op = self.expr(e.left, local), self.expr(e.right, local), e.span, e.op
        if op == "and":
            return lambda ctx, env: truthy(left(ctx, env)) and truthy(right(ctx, env))
        if op == "or":
            return lambda ctx, env: truthy(left(ctx, env)) or truthy(right(ctx, env))
        if op == "+":  # may make a string or a list: charged before it is made

            def plus(ctx: Context, env: dict) -> Any:
                try:
                    return _add(ctx, left(ctx, env), right(ctx, env))
                except RQLError as err:
                    raise _spanned(span, err) from None

            return plus
        impl = _BINOPS[op]

        def binop(ctx: Context, env: dict) -> Any:
            try:
                return impl(ctx, left(ctx, env), right(ctx, env))
            except RQLError as err:
                raise _spanned(span, err) from None

        return binop

    def c_Fetch(self, e: A.Fetch, local: frozenset[str]) -> Compiled:
        run = self._plan_of_fetch(e, local)

        def fetch(ctx: Context, env: dict) -> list:
            mx = ctx.limits.max_limit
            out = run(ctx, env, mx + 1)
            ctx.charge_list(out)
            if len(out) > mx:
                out.pop()
                ctx.truncate(stopped_at(mx))
            return out

        return fetch

    def _plan_of_fetch(self, e: A.Fetch, local: frozenset[str]) -> FetchRunner:
        """The backend's runner of fetch ``e`` (made once; rql/fetch.py's semantics)."""
        if id(e) in self.prog._plan_of:
            return self.prog._plan_of[id(e)]
        an = self.an
        fresh = an.fresh_vars.get(id(e), ())
        bound = an.bound_vars.get(id(e), ())
        t = e.template
        pred_fns = [[(p.key, self.expr(p.value, local), p.value.span) for p in n.props]
                    for n in t.nodes]
        edge_fns = [[(p.key, self.expr(p.value, local), p.value.span) for p in ep.props]
                    for ep in t.edges]
        bound_fns = {v: self.expr(A.Name(v, span=e.span), local) for v in bound}
        spec = FetchSpec(e, fresh, bound, pred_fns, edge_fns, bound_fns)
        run = self.backend.fetch(spec)
        self.prog._plan_of[id(e)] = run
        self.prog._spec_of[id(e)] = spec
        self.prog.plans.append(spec)
        return run

    def c_Apply(self, e: A.Apply, local: frozenset[str]) -> Compiled:
        # the backend may run a map / filter over a fetch as one operation (Cypher: one query)
        return self.backend.fuse(self, e, local, self._apply(e, local))

    def _apply(self, e: A.Apply, local: frozenset[str]) -> Compiled:
        span = e.span
        fn = e.fn
        args = [self.expr(a, local) for a in e.args]
        if isinstance(fn, A.Name) and fn.id not in local:
            if fn.id == "take" and len(e.args) == 2 and isinstance(e.args[1], A.Fetch) \
                    and fn.id not in self.prog.functions and fn.id not in self.prog.values:
                return self._take_fetch(e, args[0], e.args[1], local)
            b = BUILTINS.get(fn.id)
            if b is not None and fn.id not in self.prog.values and len(args) == len(b.params):
                impl = b.impl
                if len(args) == 1:
                    a0 = args[0]

                    def call1(ctx: Context, env: dict) -> Any:
                        try:
                            return impl(ctx, a0(ctx, env))
                        except RQLError as err:
                            raise _spanned(span, err) from None

                    return call1
                a0, a1 = args

                def call2(ctx: Context, env: dict) -> Any:
                    try:
                        return impl(ctx, a0(ctx, env), a1(ctx, env))
                    except RQLError as err:
                        raise _spanned(span, err) from None

                return call2
            clo = self.prog.functions.get(fn.id)
            if clo is not None and len(args) == clo.arity:
                body, params = clo.body, clo.params

                def call_def(ctx: Context, env: dict) -> Any:
                    ctx.tick()
                    try:
                        return body(ctx, dict(zip(params, [a(ctx, env) for a in args],
                                                  strict=True)))
                    except RQLError as err:
                        raise _spanned(span, err) from None

                return call_def
        f = self.expr(fn, local)

        def apply(ctx: Context, env: dict) -> Any:
            try:
                return call(ctx, f(ctx, env), [a(ctx, env) for a in args])
            except RQLError as err:
                raise _spanned(span, err) from None

        return apply

    def _take_fetch(self, e: A.Apply, n_fn: Compiled, fetch: A.Fetch,
                    local: frozenset[str]) -> Compiled:
        """``take n (fetch ...)``: ask the matcher for n matches only."""
        run = self._plan_of_fetch(fetch, local)
        take = BUILTINS["take"].impl
        span = e.span

        def take_fetch(ctx: Context, env: dict) -> Any:
            try:
                n = n_fn(ctx, env)
                take(ctx, n, [])  # validates n
                mx = ctx.limits.max_limit
                out = run(ctx, env, min(n, mx + 1))
                ctx.charge_list(out)
                if len(out) > mx:
                    out.pop()
                    ctx.truncate(stopped_at(mx))
                return out
            except RQLError as err:
                raise _spanned(span, err) from None

        return take_fetch


# -- operators ---------------------------------------------------------------------------------


def _num(op: str, v: Any) -> Any:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise RQLTypeError(f"'{op}' needs numbers, not {describe(v)}")
    return v


def _add(ctx: Context, a: Any, b: Any) -> Any:
    if isinstance(a, str) and isinstance(b, str):
        ctx.charge(49 + len(a) + len(b))
        return a + b
    if isinstance(a, list) and isinstance(b, list):
        ctx.charge(56 + 8 * (len(a) + len(b)))
        return a + b
    return check_int(_num("+", a) + _num("+", b))


def _div(ctx: Context, a: Any, b: Any) -> Any:
    if _num("/", b) == 0:
        raise RQLTypeError("division by zero")
    try:
        return _num("/", a) / b
    except OverflowError:
        raise RQLLimitError("the quotient is too large for a decimal number") from None


def _mod(ctx: Context, a: Any, b: Any) -> Any:
    if _num("%", b) == 0:
        raise RQLTypeError("division by zero")
    return _num("%", a) % b


def _eq(ctx: Context, a: Any, b: Any) -> bool:
    if isinstance(a, (Node, Edge, Path, Record, list, dict)) or isinstance(
            b, (Node, Edge, Path, Record, list, dict)):
        return identity(a, ctx.budget) == identity(b, ctx.budget)
    if isinstance(a, bool) != isinstance(b, bool):
        return False
    return a == b


def _order(op: str, cmp: Callable[[Any, Any], bool]) -> Callable[[Context, Any, Any], bool]:
    def f(ctx: Context, a: Any, b: Any) -> bool:
        if a is None or b is None:
            return False
        ok = (isinstance(a, str) and isinstance(b, str)) or (
            not isinstance(a, bool) and not isinstance(b, bool)
            and isinstance(a, (int, float)) and isinstance(b, (int, float)))
        if not ok:
            raise RQLTypeError(f"'{op}' compares two numbers or two strings, not "
                               f"{describe(a)} and {describe(b)}")
        return cmp(a, b)

    return f


def _in(ctx: Context, a: Any, b: Any) -> bool:
    if isinstance(b, list):
        budget = ctx.budget
        k = identity(a, budget)
        budget.tick(len(b))
        return any(identity(x, budget) == k for x in b)
    if isinstance(b, str):
        if not isinstance(a, str):
            raise RQLTypeError(f"'in' a string needs a string on the left, not {describe(a)}")
        return a in b
    if isinstance(b, dict):
        return a in b
    if b is None:
        return False
    raise RQLTypeError(f"'in' needs a list, a string or a map on its right, not {describe(b)}")


_BINOPS: dict[str, Callable[[Context, Any, Any], Any]] = {
    "-": lambda ctx, a, b: check_int(_num("-", a) - _num("-", b)),
    "*": lambda ctx, a, b: check_int(_num("*", a) * _num("*", b)),
    "/": _div,
    "%": _mod,
    "==": _eq,
    "!=": lambda ctx, a, b: not _eq(ctx, a, b),
    "<": _order("<", lambda a, b: a < b),
    "<=": _order("<=", lambda a, b: a <= b),
    ">": _order(">", lambda a, b: a > b),
    ">=": _order(">=", lambda a, b: a >= b),
    "in": _in,
    "not in": lambda ctx, a, b: not _in(ctx, a, b),
}
