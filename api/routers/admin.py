"""Operator actions: rebuild the graph from the KB, source trust, snapshots."""

from __future__ import annotations

import time
import uuid
from typing import Annotated

from fastapi import APIRouter, Body, Path
from fastapi.responses import JSONResponse

from api.deps import Admin, ServiceDep
from api.errors import APIError, InvalidInput, error_responses
from api.schemas import RebuildOut, TrustIn, TrustOut
from engine import input_policy

router = APIRouter(prefix="/admin", tags=["admin"])


@router.post("/rebuild", response_model=RebuildOut,
             summary="Drop the graph and rebuild it from the KB (the single source of truth)",
             responses=error_responses(401, 403))
def rebuild(service: ServiceDep, _: Admin) -> RebuildOut:
    t0 = time.perf_counter()
    n = service.rebuild()
    store = service.engine.store
    return RebuildOut(operations=n, nodes=store.count_nodes(), edges=store.count_edges(),
                      seconds=round(time.perf_counter() - t0, 3))


@router.get("/trust", response_model=TrustOut, summary="Trust of each source",
            responses=error_responses(401, 403))
def get_trust(service: ServiceDep, _: Admin) -> TrustOut:
    return TrustOut(trust=service.engine.kb.trust(),
                    default=service.settings.default_source_trust)


@router.put("/trust/{source}", response_model=TrustOut,
            summary="Set a source's prior trust; every belief is recomputed",
            description="Stored as a KB document of kind 'trust' (so a rebuild and every "
            "server process replay it) and applied like feedback: the answer waits for it "
            "(202 while it is still queued).",
            responses=error_responses(401, 403, 409, 422)
            | {202: {"model": TrustOut, "description": "stored, not applied yet"}})
def set_trust(service: ServiceDep, principal: Admin,
              source: Annotated[str, Path(min_length=1, max_length=200, examples=["wordnet"])],
              item: Annotated[TrustIn, Body()]) -> JSONResponse:
    problem = input_policy.name_problem(source, "a source")
    if problem is not None:  # the input policy: sources are one line of printable text
        raise InvalidInput(f"path.source: {problem}", details={"source": source})
    body = {"source": source, "trust": item.trust, "user": principal.user,
            "nonce": uuid.uuid4().hex}
    outcome = service.submit_and_wait("trust", body, source=principal.user,
                                      meta={"via": "api"})
    if outcome.status == "rejected":
        raise APIError(f"the trust document was rejected: {outcome.reason}", status=409,
                       type="conflict", details={"id": outcome.id, "reason": outcome.reason})
    out = TrustOut(trust=service.engine.kb.trust(),
                   default=service.settings.default_source_trust)
    return JSONResponse(out.model_dump(), status_code=200 if outcome.status == "applied"
                        else 202)


@router.post("/snapshot", status_code=204, summary="Write the memory graph's snapshot now",
             responses=error_responses(401, 403))
def snapshot(service: ServiceDep, _: Admin) -> None:
    with service.lock.read():
        service.engine.save_snapshot()
