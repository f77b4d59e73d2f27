"""POST /rql: run an RQL program (saved definitions in scope); POST /rql/explain: its plan.

The program runs after the library's prelude (api.definitions); positions in errors are the
caller's own (the prelude's lines are taken off). Definitions the program makes itself
replace saved ones of the same name for that request.

Why this endpoint is lean: it is the one robots call in a loop. Programs are prepared
(parsed, analyzed, compiled) once per (library version, text) and cached; the answer is
serialized with orjson straight from the compiler's JSON shape; a query runs on the event
loop when the graph's read lock is free (no thread hop) unless the program once took more
than ``SLOW_S`` (then in the thread pool, so slow programs do not hold up fast ones), and
every run is bounded by ``rql_time_budget_s``. ``FastRQL`` answers well-formed requests as plain
ASGI, before FastAPI's routing, dependency and validation layers; anything it does not
recognize (a bad body, a missing key, another content type) goes on to the route below,
which gives the full answers and errors. Both call the same ``prepare`` and ``_run``.
"""

from __future__ import annotations

import dataclasses
import re
import time
from collections import OrderedDict
from typing import Any

import orjson
from fastapi import APIRouter, Body
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse, Response
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from api.deps import Reader, ServiceDep, principal_of
from api.errors import (
    APIError,
    Unavailable,
    error_response,
    error_responses,
    rql_error_response,
)
from api.schemas import RQLRequest
from api.service import Service
from engine import input_policy

router = APIRouter(tags=["rql"])

_DEFINES = re.compile(r"(?:^|[;\n])[ \t]*([A-Za-z_][A-Za-z0-9_]*)(?:[ \t]+[A-Za-z_][A-Za-z0-9_]*)*"
                      r"[ \t]*:=")
CACHE_SIZE = 1024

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


SLOW_S = 0.005  # a program that once ran longer than this runs off the event loop


class _Prepared:
    __slots__ = ("prepared", "offset", "slow")

    def __init__(self, prepared: Any, offset: int) -> None:
        self.prepared = prepared
        self.offset = offset  # lines of prelude ahead of the caller's program
        self.slow = False  # set once a run took more than SLOW_S


def _prelude_for(service: Service, program: str) -> tuple[str, int]:
    text, _, _ = service.definitions.prelude()
    if not text:
        return "", 0
    own = set(_DEFINES.findall(program))
    if own:
        text = "\n".join(d.source.strip() for d in service.definitions.list()
                         if d.name not in own)
    return (text + "\n", text.count("\n") + 1) if text else ("", 0)


def prepare(service: Service, program: str) -> _Prepared:
    """The prepared program (cached per library version and text); RQLErrors positioned in
    the caller's text."""
    rql = rql_module()
    cache: OrderedDict[tuple[int, str], _Prepared] = service.cache.setdefault(
        "rql", OrderedDict())
    key = (service.definitions.version, program)
    hit = cache.get(key)
    if hit is not None:
        return hit
    prelude, offset = _prelude_for(service, program)
    try:
        prep = rql.prepare(prelude + program,
                           max_path_length=service.settings.rql_max_path_length)
    except rql.RQLError as exc:
        raise _shifted(exc, offset, program) from None
    except RecursionError:  # the input policy: nesting is bounded, never a 500
        raise rql.RQLLimitError(input_policy.NESTED_PROGRAM) from None
    out = _Prepared(prep, offset)
    cache[key] = out
    if len(cache) > CACHE_SIZE:
        cache.popitem(last=False)
    return out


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


def _run(service: Service, prepared: _Prepared, params: dict[str, Any], limit: int | None,
         program: str) -> bytes:
    rql = rql_module()
    settings = service.settings
    limits = rql.limits_from({"limit": limit} if limit is not None else None, settings)
    t0 = time.perf_counter()
    try:
        answer = rql.execute(service.engine.store, prepared.prepared, params=params,
                             limits=limits)
    except rql.RQLError as exc:
        raise _shifted(exc, prepared.offset, program) from None
    except RecursionError:
        raise rql.RQLLimitError(input_policy.NESTED_PROGRAM) from None
    finally:
        if time.perf_counter() - t0 > SLOW_S:
            prepared.slow = True
    try:
        return orjson.dumps(answer, option=orjson.OPT_NON_STR_KEYS)
    except TypeError as exc:  # too deep, or a number JSON cannot hold: a limit, not a 500
        raise rql.RQLLimitError(input_policy.answer_problem(exc)) from None


def _locked_run(service: Service, prepared: _Prepared, params: dict[str, Any],
                limit: int | None, program: str) -> bytes:
    with service.lock.read():
        return _run(service, prepared, params, limit, program)


@router.post(
    "/rql", summary="Run an RQL program",
    description="The last expression of `program` is the answer, in the JSON shape of "
    "rql/answer.py: `{result, truncated, reason, stats}`; every object value has a `kind` "
    "(node, edge, path, record, map). `params` binds `$names`. Saved definitions "
    "(GET /definitions) are in scope. Errors are positioned: `details` has line, column, "
    "excerpt (with a caret), expected and hint.",
    responses=error_responses(400, 401, 404, 413, 422, 503)
    | {200: {"content": {"application/json": {"example": ANSWER_EXAMPLE}},
             "description": "the answer"}})
async def run_query(service: ServiceDep, _: Reader,
                    request: RQLRequest = Body(openapi_examples=EXAMPLES)) -> Response:
    try:
        prepared = prepare(service, request.program)
        if not prepared.slow and service.lock.acquire_read(blocking=False):
            try:
                body = _run(service, prepared, request.params, request.limit, request.program)
            finally:
                service.lock.release_read()
        else:  # a slow program, or the builder is writing: off the event loop
            body = await run_in_threadpool(_locked_run, service, prepared, request.params,
                                           request.limit, request.program)
    except Exception as exc:
        rql = rql_module()
        if isinstance(exc, rql.RQLError):
            return rql_error_response(exc)
        raise
    return Response(body, media_type="application/json")


@router.post("/rql/explain", summary="How a program would run: plan and Cypher (nothing runs)",
             responses=error_responses(400, 401, 413, 422, 503)
             | {200: {"content": {"application/json": {"example": {
                 "program": "fetch ({handle: $h}) -[IsTypeOf]-> (v)",
                 "plan": "fetch by handle $h, then out IsTypeOf",
                 "cypher": "MATCH (u {handle: $h})-[:IsTypeOf]->(v) RETURN v"}}}}})
async def explain(service: ServiceDep, _: Reader,
                  request: RQLRequest = Body(openapi_examples=EXAMPLES)) -> JSONResponse:
    rql = rql_module()
    try:
        prepared = prepare(service, request.program)
        limits = rql.limits_from({"limit": request.limit} if request.limit else None,
                                 service.settings)
        out = rql.explain(prepared.prepared.analysis.program, params=request.params,
                          limits=limits)
    except rql.RQLError as exc:
        return rql_error_response(_shifted(exc, 0, request.program))
    out["definitions"] = [d.name for d in service.definitions.list()]
    return JSONResponse(out)


class FastRQL:
    """ASGI middleware: the happy path of ``POST /rql`` without the framework's per-request
    layers (about 3x the requests per second); everything else falls through unchanged."""

    FIELDS = frozenset(("program", "params", "limit"))

    def __init__(self, app: ASGIApp, *, owner: Any) -> None:
        self.app = app
        self.owner = owner  # the FastAPI app, whose state holds the service

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if (scope["type"] != "http" or scope["path"] != "/rql" or scope["method"] != "POST"
                or self.owner.state.service is None):
            await self.app(scope, receive, send)
            return
        service: Service = self.owner.state.service
        key = None
        json_body = False
        for name, value in scope["headers"]:
            if name == b"x-api-key":
                key = value.decode("latin-1")
            elif name == b"authorization" and value[:7].lower() == b"bearer ":
                key = key or value[7:].decode("latin-1").strip()
            elif name == b"content-type":
                json_body = value.split(b";")[0].strip().lower() == b"application/json"
        chunks: list[bytes] = []
        more = True
        try:
            while more:
                message = await receive()
                if message["type"] != "http.request":
                    break
                chunks.append(message.get("body", b""))
                more = message.get("more_body", False)
        except StarletteHTTPException as exc:  # the body limit, while streaming
            await error_response(exc.status_code, "payload_too_large", str(exc.detail),
                                 None)(scope, receive, send)
            return
        body = b"".join(chunks)
        answer = self._answer(service, key, json_body, body)
        if answer is None:  # not ours: replay the body to the full route

            async def replay() -> Message:
                nonlocal body
                if body is None:
                    return await receive()
                out, body = body, None
                return {"type": "http.request", "body": out, "more_body": False}

            await self.app(scope, replay, send)
            return
        status, payload = answer
        await send({"type": "http.response.start", "status": status, "headers": [
            (b"content-type", b"application/json"),
            (b"content-length", str(len(payload)).encode())]})
        await send({"type": "http.response.body", "body": payload})

    def _answer(self, service: Service, key: str | None, json_body: bool, body: bytes
                ) -> tuple[int, bytes] | None:
        if not json_body or len(body) > service.settings.max_request_bytes:
            return None
        try:
            if not principal_of(service.settings, key).can("read"):
                return None
            data = orjson.loads(body)
        except Exception:  # an unknown key or bad JSON: the route explains
            return None
        if type(data) is not dict or not data.keys() <= self.FIELDS:
            return None
        program, params, limit = data.get("program"), data.get("params", {}), data.get("limit")
        if (type(program) is not str or len(program) > 100_000 or type(params) is not dict
                or not (limit is None or (type(limit) is int and limit >= 1))
                or (params and input_policy.json_issues(params))):
            return None
        try:
            rql = rql_module()
        except Unavailable:
            return None
        try:
            prepared = prepare(service, program)
            if prepared.slow or not service.lock.acquire_read(blocking=False):
                return None  # the route runs it in a thread
            try:
                return 200, _run(service, prepared, params, limit, program)
            finally:
                service.lock.release_read()
        except rql.RQLError as exc:
            resp = rql_error_response(exc)
            return resp.status_code, bytes(resp.body)
