"""The visualizer's session: the API key in an HttpOnly cookie instead of page storage.

Why: the key must be out of reach of any script that runs in the app's origin (an uploaded
media page, a compromised dependency); an HttpOnly cookie is sent by the browser but never
readable by JavaScript. Other clients (robots, the Python client) keep sending the key as a
header and never need this.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body, Request, Response
from pydantic import BaseModel, Field

from api.deps import SESSION_COOKIE, Principal, SettingsDep, get_principal, principal_of
from api.errors import error_responses

router = APIRouter(tags=["session"])


class SessionIn(BaseModel):
    model_config = {"json_schema_extra": {"examples": [{"key": "my-contributor-key"}]}}

    key: str = Field(min_length=1, max_length=512, description="an API key")


class SessionOut(BaseModel):
    role: str = Field(description="the role requests of this browser now have")
    user: str = Field(description="a non-secret name for the key's holder")
    authenticated: bool = Field(description="whether a valid key is in the session")


def _out(p: Principal) -> SessionOut:
    return SessionOut(role=p.role, user=p.user, authenticated=p.authenticated)


@router.post("/session", response_model=SessionOut,
             summary="Start a browser session: the key goes into an HttpOnly cookie",
             responses=error_responses(401, 422))
def start_session(request: Request, response: Response, settings: SettingsDep,
                  item: Annotated[SessionIn, Body()]) -> SessionOut:
    principal = principal_of(settings, item.key)  # 401 for an unknown key: no cookie set
    response.set_cookie(SESSION_COOKIE, item.key, httponly=True, samesite="strict", path="/",
                        secure=request.url.scheme == "https")
    return _out(principal)


@router.get("/session", response_model=SessionOut, summary="The role of this browser session")
def get_session(request: Request, settings: SettingsDep) -> SessionOut:
    session = request.cookies.get(SESSION_COOKIE)
    return _out(get_principal(request, settings, session=session))


@router.delete("/session", status_code=204, summary="End the browser session")
def end_session(request: Request) -> Response:
    response = Response(status_code=204)
    response.delete_cookie(SESSION_COOKIE, path="/", httponly=True, samesite="strict",
                           secure=request.url.scheme == "https")
    return response
