"""The edge-type registry C: list it (``GET /types``) and register a type (``POST /types``,
admin), as an ``edge_type`` KB document every process and every rebuild replays."""

from __future__ import annotations

import uuid
from typing import Annotated

from fastapi import APIRouter, Body
from fastapi.responses import JSONResponse
from pydantic import BaseModel, ConfigDict, Field

from api.deps import Admin, Reader, ServiceDep
from api.errors import APIError, error_responses
from engine.edge_types import KIND, EdgeTypeError, registration
from engine.model import BUILTIN_EDGE_TYPES, LEGACY_EDGE_TYPES, EdgeTypes

router = APIRouter(tags=["graph"])


class EdgeTypeOut(BaseModel):
    name: str = Field(examples=["HasPart"])
    description: str
    builtin: bool = Field(description="built in (false: registered by an edge_type document)")


class EdgeTypesOut(BaseModel):
    types: list[EdgeTypeOut]
    legacy: dict[str, str] = Field(
        description="legacy edge names (as the original RoboBrain's feeds wrote them) and the "
        "registered type each maps to", examples=[{"has_3dshape": "Has3DShape"}])


class EdgeTypeIn(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [
        {"name": "HasWeights", "description": "src has the learned weights dst"}]})

    name: str = Field(min_length=1, max_length=128, examples=["HasWeights"],
                      description="CamelCase: letters and digits, first an upper-case letter")
    description: str = Field(min_length=1, max_length=500,
                             examples=["src has the learned weights dst"])


def _listing(registry: EdgeTypes) -> EdgeTypesOut:
    return EdgeTypesOut(
        types=[EdgeTypeOut(name=n, description=registry.describe(n) or "",
                           builtin=n in BUILTIN_EDGE_TYPES) for n in registry.names()],
        legacy=dict(sorted(LEGACY_EDGE_TYPES.items())))


@router.get("/types", response_model=EdgeTypesOut, summary="The edge-type registry",
            description="Built-in types and those registered in this KB (as of the graph's "
            "position), and the legacy names that map to them.",
            responses=error_responses(401))
def list_types(service: ServiceDep, _: Reader) -> EdgeTypesOut:
    with service.lock.read():
        return _listing(service.engine.builder.registry())


@router.post("/types", response_model=EdgeTypesOut, status_code=201,
             summary="Register an edge type (admin)",
             description="Stored as a KB document of kind 'edge_type' (a rebuild and every "
             "server process replay it); feeds after it in the KB may use the type. 201 once "
             "applied here, 202 while still queued; 422 for a bad name or description.",
             responses=error_responses(401, 403, 409, 422)
             | {202: {"model": EdgeTypesOut, "description": "stored, not applied yet"}})
def add_type(service: ServiceDep, principal: Admin,
             item: Annotated[EdgeTypeIn, Body()]) -> JSONResponse:
    try:
        body = registration(item.name, item.description, user=principal.user,
                            nonce=uuid.uuid4().hex)
    except EdgeTypeError as exc:
        raise APIError(str(exc), status=422, type="validation_error",
                       details={"name": item.name}) from None
    outcome = service.submit_and_wait(KIND, body, source=principal.user, meta={"via": "api"})
    if outcome.status == "rejected":
        raise APIError(f"the edge_type document was rejected: {outcome.reason}", status=409,
                       type="conflict", details={"id": outcome.id, "reason": outcome.reason})
    with service.lock.read():
        out = _listing(service.engine.builder.registry())
    return JSONResponse(out.model_dump(), status_code=201 if outcome.status == "applied"
                        else 202)
