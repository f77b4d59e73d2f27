"""The API's one error envelope: every error answer is

    {"error": {"type": "<snake_case kind>", "message": "<what and how to fix>",
               "details": <structured, or null>}}

``APIError`` subclasses carry the HTTP status; handlers turn framework errors (validation,
unknown route, media and RQL errors) into the same shape. A 500 never shows internals: the
traceback goes to the log under an id that the answer names, and (``CatchAll``) the
connection stays open: an error escaping to the server would make it drop the keep-alive
connection. Input the policy refuses (``engine.input_policy``) answers 422, a builder-lease
conflict 409.
"""

from __future__ import annotations

import json
import logging
import re
import uuid
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from engine.input_policy import InputRejected, max_depth
from engine.lease import LeaseError

log = logging.getLogger("robobrain.api")
_SURROGATE = re.compile("[\ud800-\udfff]")

_STATUS_TYPES = {
    400: "bad_request", 401: "unauthorized", 403: "forbidden", 404: "not_found",
    405: "method_not_allowed", 406: "not_acceptable", 409: "conflict",
    413: "payload_too_large", 415: "unsupported_media_type", 422: "validation_error",
    429: "too_many_requests", 500: "internal_error", 502: "bad_gateway",
    503: "unavailable", 504: "timeout",
}
_DESCRIPTIONS = {
    400: "bad request: the body is not JSON / UTF-8, or an RQL syntax error",
    401: "no API key, or an unknown one", 403: "the key's role is not enough",
    404: "not found", 409: "conflicts with the current state",
    413: "the body is over the size limit", 422: "invalid input: details name each field",
    429: "over this client's request rate or RQL slots; retry after Retry-After seconds",
    500: "internal error (the envelope names an incident id; no internals)",
    502: "a backend (media store) failed", 503: "not available (starting, or not installed)",
}


class ErrorBody(BaseModel):
    type: str = Field(description="machine-readable kind, e.g. not_found, invalid_feed, rql_syntax")
    message: str = Field(description="what went wrong and how to fix it")
    details: Any = Field(None, description="structured details (field paths, line/column, ...)")


class ErrorEnvelope(BaseModel):
    """The shape of every error answer."""

    error: ErrorBody

    model_config = {"json_schema_extra": {"examples": [{"error": {
        "type": "not_found", "message": "no node with handle 'mug.n.99'",
        "details": {"handle": "mug.n.99"}}}]}}


def error_responses(*statuses: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI ``responses=`` entries for the given error statuses (all the same envelope)."""
    return {s: {"model": ErrorEnvelope, "description": _DESCRIPTIONS.get(
        s, _STATUS_TYPES.get(s, "error").replace("_", " "))} for s in statuses}


class APIError(Exception):
    """An error the API answers on purpose, with a status, a type and details."""

    status = 400
    type = "bad_request"

    def __init__(self, message: str, *, details: Any = None, status: int | None = None,
                 type: str | None = None, headers: dict[str, str] | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.details = details
        if status is not None:
            self.status = status
        if type is not None:
            self.type = type
        self.headers = headers


class NotFound(APIError):
    status, type = 404, "not_found"


class Unauthorized(APIError):
    status, type = 401, "unauthorized"


class Forbidden(APIError):
    status, type = 403, "forbidden"


class InvalidInput(APIError):
    status, type = 422, "validation_error"


class PayloadTooLarge(APIError):
    status, type = 413, "payload_too_large"


class Unavailable(APIError):
    status, type = 503, "unavailable"


def envelope(type: str, message: str, details: Any = None) -> dict[str, Any]:
    return {"error": {"type": type, "message": message, "details": details}}


class EnvelopeResponse(JSONResponse):
    """JSON that can always be written: a message echoing hostile input (a lone surrogate)
    gets U+FFFD there instead of failing as a second, unexplained error."""

    def render(self, content: Any) -> bytes:
        text = json.dumps(content, ensure_ascii=False, allow_nan=False, separators=(",", ":"),
                          default=str)
        try:
            return text.encode("utf-8")
        except UnicodeEncodeError:
            return _SURROGATE.sub("\ufffd", text).encode("utf-8")


def error_response(status: int, type: str, message: str, details: Any = None,
                   headers: dict[str, str] | None = None) -> JSONResponse:
    return EnvelopeResponse(envelope(type, message, details), status_code=status,
                            headers=headers)


def _validation_details(errors: list[Any]) -> list[dict[str, Any]]:
    out = []
    for err in errors:
        loc = [str(p) for p in err.get("loc", ())]
        if loc and loc[0] in ("body", "query", "path", "header"):
            where, loc = loc[0], loc[1:]
        else:
            where = "body"
        out.append({"in": where, "path": ".".join(loc),
                    "message": str(err.get("msg", "")).removeprefix("Value error, "),
                    "type": err.get("type")})
    return out


def install_error_handlers(app: FastAPI) -> None:
    """Route every error through the envelope."""

    @app.exception_handler(APIError)
    async def _api_error(request: Request, exc: APIError) -> JSONResponse:
        return error_response(exc.status, exc.type, exc.message, exc.details, exc.headers)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
        details = _validation_details(list(exc.errors()))
        first = details[0] if details else {"in": "body", "path": "", "message": "invalid"}
        where = f"{first['in']}.{first['path']}".rstrip(".")
        return error_response(422, "validation_error",
                              f"invalid request: {where}: {first['message']}", details)

    @app.exception_handler(InputRejected)
    async def _input(request: Request, exc: InputRejected) -> JSONResponse:
        issues = [{"path": i.path, "message": i.message} for i in exc.issues]
        return error_response(422, "invalid_input", f"invalid input: {exc}", {"issues": issues})

    @app.exception_handler(LeaseError)
    async def _lease(request: Request, exc: LeaseError) -> JSONResponse:
        return error_response(409, "conflict", str(exc), None)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        type_ = _STATUS_TYPES.get(exc.status_code, "error")
        message = exc.detail if isinstance(exc.detail, str) else type_.replace("_", " ")
        if exc.status_code == 404 and message == "Not Found":
            message = f"no such endpoint: {request.method} {request.url.path} (see /docs)"
        elif exc.status_code == 405:
            message = f"method {request.method} is not allowed on {request.url.path}"
        elif exc.status_code == 400 and message == "There was an error parsing the body":
            message = (f"the body could not be read as JSON: nested deeper than the parser "
                       f"allows (at most {max_depth()} levels are accepted: the "
                       "input_max_depth setting), or an integer of over 4300 digits")
        return error_response(exc.status_code, type_, message, None,
                              getattr(exc, "headers", None))

    from engine.media import MediaError

    @app.exception_handler(MediaError)
    async def _media(request: Request, exc: MediaError) -> JSONResponse:
        status = getattr(exc, "http_status", 500)
        if status >= 500:
            return _internal(request, exc, status=status, type_="media_backend_error",
                             message="the media store is unavailable; try again later")
        type_ = {404: "not_found", 413: "payload_too_large"}.get(status, "invalid_media")
        details = {k: v for k, v in vars(exc).items() if isinstance(v, str | int | None)}
        return error_response(status, type_, str(exc), details or None)

    try:
        from rql.errors import RQLError
    except ImportError:  # the compiler is not there yet: RQL answers 503 (see routers/rql)
        RQLError = None  # noqa: N806

    if RQLError is not None:

        @app.exception_handler(RQLError)
        async def _rql(request: Request, exc: Any) -> JSONResponse:
            return rql_error_response(exc)

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, exc: Exception) -> JSONResponse:
        return _internal(request, exc)


def rql_error_response(exc: Any) -> JSONResponse:
    """An RQLError in the envelope: type ``rql_<kind>``, its ``to_dict()`` as details."""
    details = exc.to_dict()
    status = int(getattr(exc, "http_status", 400))
    if status >= 500:
        details = {"kind": details.get("kind"), "message": details.get("message")}
    return error_response(status, f"rql_{exc.kind}", str(exc), details)


def _internal(request: Request, exc: BaseException, *, status: int = 500,
              type_: str = "internal_error",
              message: str = "internal server error") -> JSONResponse:
    incident = uuid.uuid4().hex[:12]
    log.error("incident %s: %s %s failed", incident, request.method, request.url.path,
              exc_info=exc)
    return error_response(status, type_, f"{message} (incident {incident}; details are in the "
                          "server log)", {"incident": incident})


class CatchAll:
    """ASGI middleware: an exception that escaped every handler answers the enveloped 500
    here and goes no further, so the server keeps the client's keep-alive connection (an
    exception reaching it closes the connection after the answer)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = False

        async def tracking(message: Message) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, receive, tracking)
        except Exception as exc:
            if started:  # half an answer is out: only the server can end it
                raise
            request = Request(scope)
            response = _internal(request, exc)
            await response(scope, receive, send)
