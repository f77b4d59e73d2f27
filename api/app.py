"""The FastAPI app factory: routers per resource, one error envelope, auth, size limits, CORS.

``create_app(settings)`` opens the engine itself (and closes it on shutdown); tests pass an
engine they seeded. ``robobrain serve`` runs it under uvicorn (``app_from_env`` is the factory
its worker processes import).
"""

from __future__ import annotations

import importlib
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi.openapi.utils import get_openapi
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from api.errors import CatchAll, error_response, error_responses, install_error_handlers
from api.limits import EXEMPT, KeyLimits, RateLimit, serve_fairly
from api.routers import ROUTERS
from api.runtime import open_engine
from api.service import Service
from engine.runtime import Engine
from engine.settings import Settings

log = logging.getLogger("robobrain.api")

DESCRIPTION = """\
RoboBrain: a knowledge engine for robots (Jain 2016, chapter 6).

Robots ask with **RQL** (`POST /rql`), partners push **feeds** (`POST /feeds`), contributors
give **feedback** and **edit** the graph; the KB keeps every document, the graph is derived
from it. Every error is `{"error": {"type", "message", "details"}}`.

Auth: send an API key as `X-API-Key: KEY` or `Authorization: Bearer KEY`. Roles: `read`
(anonymous requests have the role the server's settings give), `contribute` (feeds,
feedback, edits, saved definitions, media), `admin` (rebuild, source trust).
"""
TAGS = [
    {"name": "rql", "description": "queries and the library of saved definitions"},
    {"name": "feeds", "description": "knowledge in: feeds and their status"},
    {"name": "feedback", "description": "approve / disapprove, graph edits"},
    {"name": "graph", "description": "nodes, neighborhoods, search, statistics"},
    {"name": "media", "description": "images, point clouds, weights by content key"},
    {"name": "admin", "description": "operator actions"},
    {"name": "health", "description": "liveness and readiness"},
]


class BodyLimit:
    """Refuses bodies over the limit with 413: by Content-Length up front, else as they stream
    (so a chunked upload cannot get past it). Media uploads have their own, larger limit."""

    def __init__(self, app: ASGIApp, *, max_bytes: int, media_max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes
        self.media_max_bytes = media_max_bytes + 1024 * 1024  # multipart framing

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = self.media_max_bytes if scope["path"] == "/media" else self.max_bytes
        for name, value in scope.get("headers", ()):
            if name == b"content-length":
                try:
                    size = int(value)
                except ValueError:
                    size = 0
                if size > limit:
                    await self._refuse(scope, receive, send, limit)
                    return
        seen = 0

        async def limited() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > limit:
                    raise StarletteHTTPException(413, _too_large(limit))
            return message

        await self.app(scope, limited, send)

    @staticmethod
    async def _refuse(scope: Scope, receive: Receive, send: Send, limit: int) -> None:
        await error_response(413, "payload_too_large", _too_large(limit),
                             {"limit": limit})(scope, receive, send)


def _too_large(limit: int) -> str:
    return (f"the request body is larger than {limit} bytes (ROBOBRAIN_MAX_REQUEST_BYTES, or "
            "ROBOBRAIN_MEDIA_MAX_BYTES for uploads); split it or raise the limit")


def create_app(settings: Settings, engine: Engine | None = None, *,
               background: bool = True) -> FastAPI:
    """The app. With ``engine`` given the caller owns it; ``background=False`` keeps the graph
    current only when requests ask (tests that want no thread)."""

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        # One Service per app: a second lifespan of the same app (test transports start one
        # per client) shares it. Two Services on one engine would both build and replay into
        # one graph, each with its own position.
        if app.state.service is None:
            eng = engine if engine is not None else open_engine(settings)
            service = Service(settings, eng, owns_engine=engine is None)
            service.start(background=background)
            serve_fairly(settings, app.state.key_limits)
            app.state.service = service
            app.state.lifespans = 0
        app.state.lifespans += 1
        try:
            yield
        finally:
            app.state.lifespans -= 1
            if app.state.lifespans == 0:
                service, app.state.service = app.state.service, None
                service.stop()

    app = FastAPI(title="RoboBrain", version="0.1.0", description=DESCRIPTION,
                  openapi_tags=TAGS, lifespan=lifespan,
                  responses=error_responses(400, 422, 500))
    app.state.settings = settings
    app.state.service = None
    app.state.lifespans = 0
    install_error_handlers(app)
    for name in ROUTERS:
        module = importlib.import_module(f"api.routers.{name}")
        app.include_router(module.router)
    _mount_static(app)
    app.state.key_limits = KeyLimits(settings)  # per-client rate and RQL slots
    app.add_middleware(CatchAll)  # a 500 from any layer inside keeps the connection open
    app.add_middleware(BodyLimit, max_bytes=settings.max_request_bytes,
                       media_max_bytes=settings.media_max_bytes)
    app.add_middleware(RateLimit, limits=app.state.key_limits)  # before any body is read
    if settings.cors_origins:
        app.add_middleware(CORSMiddleware, allow_origins=settings.cors_origins,
                           allow_methods=["*"], allow_headers=["*"],
                           expose_headers=["Location"])
    app.openapi = lambda: _openapi(app)  # type: ignore[method-assign]
    return app


def _mount_static(app: FastAPI) -> None:
    """The web visualizer, when its module is there (api/static, built by the set-up)."""
    try:
        module = importlib.import_module("api.ui")
    except ImportError:
        module = None
    mount = getattr(module, "mount", None)
    if mount is not None:
        mount(app)
        return
    static = Path(__file__).parent / "static"
    if (static / "index.html").is_file():
        from fastapi.staticfiles import StaticFiles

        app.mount("/", StaticFiles(directory=static, html=True), name="ui")


def _openapi(app: FastAPI) -> dict[str, Any]:
    """The generated schema plus the models only named in hand-written request bodies, and
    the 429 that ``RateLimit`` may answer on every operation it guards."""
    if app.openapi_schema:
        return app.openapi_schema
    schema = get_openapi(title=app.title, version=app.version, description=app.description,
                         routes=app.routes, tags=app.openapi_tags)
    from ingest.schema import Feed

    extra = Feed.model_json_schema(ref_template="#/components/schemas/{model}")
    components = schema.setdefault("components", {}).setdefault("schemas", {})
    for name, sub in extra.pop("$defs", {}).items():
        components.setdefault(name, sub)
    components.setdefault("Feed", extra)
    _document_rate_limit(schema)
    app.openapi_schema = schema
    return schema


def _document_rate_limit(schema: dict[str, Any]) -> None:
    """The middleware answers before any route runs, so no route declares its 429 itself."""
    entry = error_responses(429)[429]
    too_many = {
        "description": entry["description"],
        "headers": {"Retry-After": {"description": "seconds to wait before retrying",
                                    "schema": {"type": "integer"}}},
        "content": {"application/json": {
            "schema": {"$ref": "#/components/schemas/ErrorEnvelope"}}},
    }
    for path, operations in schema.get("paths", {}).items():
        if path in EXEMPT:
            continue
        for operation in operations.values():
            if isinstance(operation, dict):  # not a path-level "parameters" list
                operation.setdefault("responses", {})["429"] = too_many


def app_from_env() -> FastAPI:
    """The factory uvicorn's worker processes call (settings from ROBOBRAIN_* variables)."""
    return create_app(Settings())
