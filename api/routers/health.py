"""Liveness and readiness: /healthz says the process answers, /readyz that the graph is loaded
and current.

Both are answered on the event loop from memory only: no graph lock, no KB query, no store
round trip (the counts are taken by the sync thread, ``Service.refresh_status``), so a probe
never waits for a query, a build or a rate limit (api/limits.py exempts both).
"""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse

from api.errors import Unavailable
from api.schemas import Health, Ready

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=Health, summary="The process is alive")
async def healthz() -> Health:
    return Health(status="ok")


@router.get("/readyz", response_model=Ready, summary="The graph is loaded and being kept current",
            responses={503: {"model": Ready, "description": "still starting"}})
async def readyz(request: Request) -> JSONResponse:
    # the service straight from the app's state: a dependency function would run in the
    # thread pool, where a probe could queue behind busy workers
    service = getattr(request.app.state, "service", None)
    if service is None:
        raise Unavailable("the service is starting; try again in a moment")
    st = service.status
    ready = Ready(status="ready" if service.ready else "starting", nodes=st["nodes"],
                  edges=st["edges"], queued=st["queued"], builder=st["builder"],
                  store=service.engine.store.kind, position=service.position,
                  version=service.version, error=service.last_error)
    return JSONResponse(ready.model_dump(), status_code=200 if service.ready else 503)
