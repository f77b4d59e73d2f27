"""Typed dependencies of the routers: the service, the engine, the settings, the caller.

Auth: an API key (``X-API-Key: K`` or ``Authorization: Bearer K``) maps to a role in
``settings.api_keys``; roles are ordered read < contribute < admin. A request without a key
has ``settings.effective_anonymous_role``.

The web visualizer does not keep the key where page scripts can read it: ``POST /session``
puts it in an HttpOnly, SameSite=Strict cookie (``SESSION_COOKIE``). The cookie counts for
safe methods (GET, HEAD: thumbnails in ``<img>`` tags); for any other method it counts only
with the ``X-RoboBrain-UI`` header, which a cross-origin form or a media page cannot send.
"""

from __future__ import annotations

import hashlib
import hmac
from dataclasses import dataclass
from typing import Annotated

from fastapi import Cookie, Depends, Header, Request, Security
from fastapi.security import APIKeyHeader, HTTPAuthorizationCredentials, HTTPBearer

from api.errors import Forbidden, Unauthorized, Unavailable
from api.service import Service
from engine.runtime import Engine
from engine.settings import Settings

ROLES = ("none", "read", "contribute", "admin")
_RANK = {r: i for i, r in enumerate(ROLES)}

api_key_header = APIKeyHeader(name="X-API-Key", auto_error=False,
                              description="an API key from ROBOBRAIN_API_KEYS")
bearer = HTTPBearer(auto_error=False, description="the same API key as a bearer token")
SESSION_COOKIE = "robobrain_session"
UI_HEADER = "X-RoboBrain-UI"
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})


@dataclass(frozen=True, slots=True)
class Principal:
    """Who is calling: a role and a stable, non-secret user name."""

    role: str
    user: str
    authenticated: bool

    def can(self, role: str) -> bool:
        return _RANK[self.role] >= _RANK[role]


async def get_service(request: Request) -> Service:
    service: Service | None = getattr(request.app.state, "service", None)
    if service is None:
        raise Unavailable("the service is starting; try again in a moment")
    return service


ServiceDep = Annotated[Service, Depends(get_service)]


async def get_engine(service: ServiceDep) -> Engine:
    return service.engine


async def get_settings(service: ServiceDep) -> Settings:
    return service.settings


EngineDep = Annotated[Engine, Depends(get_engine)]
SettingsDep = Annotated[Settings, Depends(get_settings)]


def key_user(key: str) -> str:
    """A name for the holder of ``key`` that does not reveal it."""
    return "key-" + hashlib.sha256(key.encode()).hexdigest()[:10]


def principal_of(settings: Settings, key: str | None) -> Principal:
    if not key:
        return Principal(settings.effective_anonymous_role, "anonymous", False)
    for known, role in settings.api_keys.items():
        if hmac.compare_digest(known.encode(), key.encode()):
            return Principal(role, key_user(key), True)
    raise Unauthorized("the API key is not valid (keys are set in ROBOBRAIN_API_KEYS)",
                       headers={"WWW-Authenticate": "Bearer"})


def session_key(method: str, cookie: str | None, ui_header: str | None) -> str | None:
    """The key a session cookie carries, when it may count for a request of ``method``."""
    if not cookie:
        return None
    if method in SAFE_METHODS or ui_header == "1":
        return cookie
    return None


def get_principal(
    request: Request,
    settings: SettingsDep,
    key: Annotated[str | None, Security(api_key_header)] = None,
    token: Annotated[HTTPAuthorizationCredentials | None, Security(bearer)] = None,
    session: Annotated[str | None, Cookie(alias=SESSION_COOKIE, include_in_schema=False)] = None,
    ui: Annotated[str | None, Header(alias=UI_HEADER, include_in_schema=False)] = None,
) -> Principal:
    explicit = key or (token.credentials if token else None)
    if explicit:
        return principal_of(settings, explicit)
    cookie_key = session_key(request.method, session, ui)
    if cookie_key:
        try:
            return principal_of(settings, cookie_key)
        except Unauthorized:  # a key revoked since the session began: anonymous again
            pass
    return principal_of(settings, None)


async def principal_dep(
    request: Request,
    settings: SettingsDep,
    key: Annotated[str | None, Security(api_key_header)] = None,
    token: Annotated[HTTPAuthorizationCredentials | None, Security(bearer)] = None,
    session: Annotated[str | None, Cookie(alias=SESSION_COOKIE, include_in_schema=False)] = None,
    ui: Annotated[str | None, Header(alias=UI_HEADER, include_in_schema=False)] = None,
) -> Principal:
    """``get_principal`` as the routes' dependency: an async one runs on the event loop,
    where a sync one would take a thread-pool round trip per request (measured: 4.4 context
    switches and 1.2 ms of server CPU per one-hop query with the sync dependencies, 2 and 0.7
    ms without; bench/hostile_bench.py's robots). It only compares keys: nothing blocks."""
    return get_principal(request, settings, key, token, session, ui)


def require(role: str):
    """A dependency that lets the request through only with at least ``role``."""

    async def check(principal: Annotated[Principal, Depends(principal_dep)]) -> Principal:
        if principal.can(role):
            return principal
        if not principal.authenticated:
            raise Unauthorized(
                f"this needs the '{role}' role: send an API key (X-API-Key header or "
                f"Authorization: Bearer); anonymous requests have the role "
                f"'{principal.role}'", headers={"WWW-Authenticate": "Bearer"})
        raise Forbidden(f"this needs the '{role}' role; your key has '{principal.role}'")

    check.__name__ = f"require_{role}"
    return check


Reader = Annotated[Principal, Depends(require("read"))]
Contributor = Annotated[Principal, Depends(require("contribute"))]
Admin = Annotated[Principal, Depends(require("admin"))]
