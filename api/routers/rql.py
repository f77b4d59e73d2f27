"""POST /rql: run an RQL program (saved definitions in scope); POST /rql/explain: its plan.

The program runs after the library's prelude (api.definitions); positions in errors are the
caller's own (the prelude's lines are taken off). Definitions the program makes itself
replace saved ones of the same name for that request.

Why it never blocks the event loop: parsing, analysis and evaluation all run in the thread
pool, whatever the program (a salted text or a first run cannot slip onto the loop), so
``/healthz`` and other clients' requests are answered while programs run. Prepared programs
are cached per (library version, edge-type registry, text), and so are rejected ones: a
program that fails to parse or analyze is answered from the cache the next time, without
parsing it again.

Long programs leave the server's process (api/rql_lane.py): a run that has used
``LONG_RUN_S`` of CPU time here is handed over (rql/budget.py ``Handover``) and runs again in
the slow lane, a separate, lower-priority process with its own copy of the graph; a program
that did is sent there directly the next time, and so is a new text over ``LONG_PROGRAM``
characters (its parse too). Until the lane is up, long runs take turns here.

Each client (API key, or address without one) may run
``rql_max_concurrent_per_key`` programs at once (api/limits.py checks it before the body is
read; 429 with Retry-After beyond that), and every run is bounded by ``rql_time_budget_s``
and ``rql_memory_budget_bytes``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import re
import time
from collections import OrderedDict
from contextlib import nullcontext
from typing import Any

import orjson
from fastapi import APIRouter, Body
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse, Response

from api.asof import as_of_graph
from api.deps import Reader, ServiceDep
from api.errors import (
    APIError,
    Unavailable,
    error_responses,
    rql_error_response,
)
from api.gaps import observe as observe_gap
from api.gaps import observe_kind as observe_gap_kind
from api.media_links import with_media_links
from api.rql_lane import LaneUnavailable
from api.schemas import RQLRequest
from api.service import Service
from engine import input_policy, model
from rql.budget import (
    LONG_RUN_S,
    Handover,
    end_run,
    hand_over_after,
    long_turn,
    run_from,
    slack_s,
)

router = APIRouter(tags=["rql"])

_DEFINES = re.compile(r"(?:^|[;\n])[ \t]*([A-Za-z_][A-Za-z0-9_]*)(?:[ \t]+[A-Za-z_][A-Za-z0-9_]*)*"
                      r"[ \t]*:=")
CACHE_SIZE = 1024
LONG_PROGRAM = 4096  # characters: a program this long is parsed in a long-run turn

ANSWER_EXAMPLE = {
    "result": [{"kind": "node", "id": "n1c9d2e3f4a5b6c7d", "handle": "drinking_vessel.n.01",
                "name": "drinking vessel", "type": "Concept", "belief": 0.6, "props": {},
                "media": []}],
    "truncated": False, "reason": None, "stats": {"values": 1, "elapsed_ms": 0.05},
}
EXAMPLES = {
    "one hop": {"value": {"program": "fetch ({handle: $h}) -> ['IsTypeOf'] -> (v)",
                          "params": {"h": "mug.n.04"}}},
    "the paper's CanUse": {"value": {"program": "fetch(({name: 'Human'}) -> ['CanUse'] -> (v))"}},
    "a function and map": {"value": {"program":
                                     "affordances n := fetch({name: n}) -> ['HasAffordance'] -> (v)\n"
                                     "objects := fetch({name: 'Human'}) -> ['CanUse'] -> (v)\n"
                                     "map(\\u -> affordances u.name) objects"}},
    "ranked paths": {"value": {"program": "rank (fetch ({name: 'Human'}) -[*1..3]-> ({name: 'cup'}))",
                               "limit": 10}},
}


def rql_module() -> Any:
    try:
        import rql
    except ImportError:
        rql = None
    if rql is None or not hasattr(rql, "execute"):
        raise Unavailable("the RQL compiler is not installed in this build")
    return rql


class _Prepared:
    __slots__ = ("prepared", "offset", "slow")

    def __init__(self, prepared: Any, offset: int) -> None:
        self.prepared = prepared
        self.offset = offset  # lines of prelude ahead of the caller's program
        self.slow = False  # a run of it was handed over: the next ones go to the lane


class _Rejected:
    """A program that failed to parse or analyze: its error answer, kept so that sending
    the same text again costs a dictionary lookup, not another parse."""

    __slots__ = ("status", "body")

    def __init__(self, status: int, body: bytes) -> None:
        self.status = status
        self.body = body

    @classmethod
    def of(cls, exc: Any) -> _Rejected:
        resp = rql_error_response(exc)
        return cls(resp.status_code, bytes(resp.body))


class Rejected(Exception):
    """Raised by ``prepare`` for a program rejected before (answered from the cache), and
    for an error answer of the slow lane."""

    def __init__(self, entry: _Rejected) -> None:
        super().__init__("rejected")
        self.entry = entry

    def response(self) -> Response:
        return Response(self.entry.body, status_code=self.entry.status,
                        media_type="application/json")


def _prelude_for(service: Service, program: str) -> tuple[str, int]:
    text, _, _ = service.definitions.prelude()
    if not text:
        return "", 0
    own = set(_DEFINES.findall(program))
    if own:
        text = "\n".join(d.source.strip() for d in service.definitions.list()
                         if d.name not in own)
    return (text + "\n", text.count("\n") + 1) if text else ("", 0)


def _cache_key(service: Service, program: str) -> tuple[int, int, bytes]:
    # a digest, not the text: a flood of distinct 100 KB programs must not pin 100 MB of keys
    return (service.definitions.version, len(model.EDGE_TYPES),
            hashlib.blake2b(program.encode("utf-8", "surrogatepass"), digest_size=16).digest())


def _cache(service: Service) -> OrderedDict[tuple[int, int, bytes], _Prepared | _Rejected]:
    return service.cache.setdefault("rql", OrderedDict())


def prepare(service: Service, program: str) -> _Prepared:
    """The prepared program (cached per library version, registry and text); RQLErrors
    positioned in the caller's text; a program rejected before raises :class:`Rejected`.
    Parses: call it off the event loop."""
    rql = rql_module()
    cache = _cache(service)
    key = _cache_key(service, program)
    hit = cache.get(key)
    if hit is not None:
        if isinstance(hit, _Rejected):
            raise Rejected(hit)
        return hit
    prelude, offset = _prelude_for(service, program)
    # a large text takes a long-run turn to be parsed (a flood of them queues up)
    turn = long_turn(service.settings.rql_time_budget_s) if len(program) > LONG_PROGRAM \
        else nullcontext()
    try:
        with turn:
            prep = rql.prepare(prelude + program,
                               max_path_length=service.settings.rql_max_path_length)
    except rql.RQLError as exc:
        err = _shifted(exc, offset, program)
        _remember(cache, key, _Rejected.of(err))
        raise err from None
    except RecursionError:  # the input policy: nesting is bounded, never a 500
        err = rql.RQLLimitError(input_policy.NESTED_PROGRAM)
        _remember(cache, key, _Rejected.of(err))
        raise err from None
    out = _Prepared(prep, offset)
    _remember(cache, key, out)
    return out


def _remember(cache: OrderedDict, key: tuple, entry: Any) -> None:
    cache[key] = entry
    if len(cache) > CACHE_SIZE:
        cache.popitem(last=False)


def _shifted(exc: Any, offset: int, program: str) -> Any:
    """The error as the caller sees it: lines counted in their own program."""
    if not offset or not exc.span:
        return exc
    span = exc.span
    if span.line <= offset:
        exc.message = f"in the saved definitions (GET /definitions): {exc.message}"
        return exc
    exc.span = dataclasses.replace(span, line=span.line - offset,
                                   end_line=max(span.end_line - offset, 0))
    exc.source = None
    exc.attach_source(program)
    return exc


# Public for api.offline, which answers programs on an exported library the same way.
DEFINES = _DEFINES
shift_error = _shifted


def check_library(prelude: str, name: str) -> None:
    """Refuse a library that does not parse and analyze as a whole."""
    if not prelude.strip():
        return
    rql = rql_module()
    try:
        rql.analyze(prelude + "\n0")
    except rql.RQLError as exc:
        raise APIError(f"definition '{name}' does not fit the library: {exc}", status=422,
                       type=f"rql_{exc.kind}", details=exc.to_dict()) from None


def _run(service: Service, program: str, params: dict[str, Any], limit: int | None,
         as_of: int | str | None = None) -> bytes:
    """Prepare (or find) and run a program under the graph's read lock, here or in the slow
    lane (``as_of``: here, on the graph as it stood then, api/asof.py, which no one writes);
    the answer's JSON. Runs in a worker thread."""
    lane = service.lane if as_of is None else None
    t0 = time.perf_counter()
    if lane is not None and lane.ready:
        hit = _cache(service).get(_cache_key(service, program))
        if isinstance(hit, _Rejected):
            raise Rejected(hit)
        if (hit is None and len(program) > LONG_PROGRAM) or (hit is not None and hit.slow):
            try:
                return _in_lane(service, program, params, limit, t0)
            except LaneUnavailable:
                pass  # gone meanwhile: run it here
    prepared = prepare(service, program)
    handover = LONG_RUN_S if lane is not None and lane.ready else None
    cpu0 = time.thread_time()
    try:
        with hand_over_after(handover):
            out = _run_here(service, prepared, program, params, limit, as_of)
    except Handover:
        prepared.slow = True
        try:
            return _in_lane(service, program, params, limit, t0)
        except LaneUnavailable:  # gone meanwhile: the run starts over here, with turns
            with run_from(t0):
                return _run_here(service, prepared, program, params, limit, as_of)
    if lane is not None and (time.thread_time() - cpu0 > LONG_RUN_S
                             or len(program) > LONG_PROGRAM):
        lane.want()  # a long one ran here (CPU time, not waits): the next ones need not
    return out


def _run_here(service: Service, prepared: _Prepared, program: str, params: dict[str, Any],
              limit: int | None, as_of: int | str | None) -> bytes:
    rql = rql_module()
    limits = rql.limits_from({"limit": limit} if limit is not None else None, service.settings)
    store, lock, at = service.engine.store, service.lock.read(), None
    if as_of is not None:
        store, at = as_of_graph(service, as_of)
        lock = nullcontext()
    with lock:
        try:
            answer = rql.execute(store, prepared.prepared, params=params, limits=limits)
        except rql.RQLError as exc:
            raise _shifted(exc, prepared.offset, program) from None
        except RecursionError:
            raise rql.RQLLimitError(input_policy.NESTED_PROGRAM) from None
        finally:
            end_run()  # a long-run turn goes to the next program now
    if at is not None:
        answer["as_of"] = at.to_dict()  # which KB position the answer reflects
    else:  # a past answer is no gap of the graph now (and does not close one)
        observe_gap(service, program, params, answer)  # empty answers: the contributors' work list
    try:
        return orjson.dumps(answer, option=orjson.OPT_NON_STR_KEYS)
    except TypeError as exc:  # too deep, or a number JSON cannot hold: a limit, not a 500
        raise rql.RQLLimitError(input_policy.answer_problem(exc)) from None


def _in_lane(service: Service, program: str, params: dict[str, Any], limit: int | None,
             t0: float, *, check: bool = False) -> bytes:
    """Run the program in the slow lane (the budget counts from ``t0``; ``check``: only
    parse and analyze it there); raises :class:`Rejected` with the lane's error answer,
    caching a rejected program."""
    assert service.lane is not None
    prelude, offset = _prelude_for(service, program)
    key = _cache_key(service, program)
    job = {"kind": "check" if check else "run", "source": prelude + program,
           "offset": offset, "program": program, "params": params, "limit": limit,
           "position": service.position, "t0": t0}
    settings = service.settings
    budget_s = settings.rql_time_budget_s
    reply = service.lane.run(job, max(t0 + budget_s - time.perf_counter(), 0.0)
                             + slack_s(budget_s))
    if reply.kind == "answer":
        if not check:
            observe_gap_kind(service, program, params, reply.gap)
        return reply.body
    entry = _Rejected(reply.status, reply.body)
    if reply.kind == "rejected":
        _remember(_cache(service), key, entry)
    raise Rejected(entry)


def _answer(service: Service, body: RQLRequest) -> bytes:
    """The answer's JSON, with media links unless the request opts out (api/media_links.py:
    here at the API edge, after the interpreter or the slow lane answered)."""
    out = _run(service, body.program, body.params, body.limit, body.as_of)
    return with_media_links(out, service) if body.media_links else out


@router.post(
    "/rql", summary="Run an RQL program",
    description="The last expression of `program` is the answer, in the JSON shape of "
    "rql/answer.py: `{result, truncated, reason, stats}`; every object value has a `kind` "
    "(node, edge, path, record, map). `params` binds `$names`. Saved definitions "
    "(GET /definitions) are in scope. Errors are positioned: `details` has line, column, "
    "excerpt (with a caret), expected and hint. `as_of` (a KB position or an ISO 8601 time) "
    "answers on the graph as it stood then, and the answer's `as_of` says which position "
    "that is (docs/asof.md). Each node with media gets `media_links` (MIME type, size, "
    "URLs; presigned on S3), unless `media_links` is false (docs/multimodal.md).",
    responses=error_responses(400, 401, 404, 413, 422, 429, 503)
    | {200: {"content": {"application/json": {"example": ANSWER_EXAMPLE}},
             "description": "the answer"}})
async def run_query(service: ServiceDep, _: Reader,
                    body: RQLRequest = Body(openapi_examples=EXAMPLES)) -> Response:
    rql = rql_module()  # (the client's RQL slot is held by api.limits.RateLimit)
    try:
        out = await run_in_threadpool(_answer, service, body)
    except Rejected as rej:
        return rej.response()
    except rql.RQLError as exc:
        return rql_error_response(exc)
    return Response(out, media_type="application/json")


@router.post("/rql/explain", summary="How a program would run: plan and Cypher (nothing runs)",
             responses=error_responses(400, 401, 413, 422, 429, 503)
             | {200: {"content": {"application/json": {"example": {
                 "program": "fetch ({handle: $h}) -[IsTypeOf]-> (v)",
                 "plan": "fetch by handle $h, then out IsTypeOf",
                 "cypher": "MATCH (u {handle: $h})-[:IsTypeOf]->(v) RETURN v"}}}}})
async def explain(service: ServiceDep, _: Reader,
                  body: RQLRequest = Body(openapi_examples=EXAMPLES)) -> Response:
    rql = rql_module()
    try:
        out = await run_in_threadpool(_explain, service, body)
    except Rejected as rej:
        return rej.response()
    except rql.RQLError as exc:
        return rql_error_response(_shifted(exc, 0, body.program))
    return JSONResponse(out)


def _explain(service: Service, request: RQLRequest) -> dict[str, Any]:
    rql = rql_module()
    lane = service.lane
    if lane is not None and lane.ready and len(request.program) > LONG_PROGRAM \
            and _cache(service).get(_cache_key(service, request.program)) is None:
        try:  # a large new text is checked in the lane first: a parse flood stays there
            _in_lane(service, request.program, {}, None, time.perf_counter(), check=True)
        except LaneUnavailable:
            pass
    prepared = prepare(service, request.program)
    limits = rql.limits_from({"limit": request.limit} if request.limit else None,
                             service.settings)
    out = rql.explain(prepared.prepared.analysis.program, params=request.params, limits=limits)
    out["definitions"] = [d.name for d in service.definitions.list()]
    return out
