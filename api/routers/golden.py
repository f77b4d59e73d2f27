"""Golden queries (docs/golden.md): mark a saved definition golden, list them and how each
stands, the feeds they hold, and an admin's approval of a held feed.

Who may do what: a contributor marks a new golden query; replacing or retiring one (which
releases the feeds it held, or stops guarding) and approving a held feed take an admin.
"""

from __future__ import annotations

import time
from typing import Annotated, Any

from fastapi import APIRouter, Body, Path, Query
from pydantic import BaseModel, ConfigDict, Field

import rql
from api.deps import Admin, Contributor, Reader, ServiceDep
from api.errors import APIError, Forbidden, InvalidInput, NotFound, error_responses
from api.golden import GoldenInputError, prepare_golden, standing
from engine.golden import KIND, GoldenError, retire_body
from engine.golden_guard import NotHeld

router = APIRouter(tags=["golden"])
MAX_GOLDEN = 200  # golden queries in force at once: each one runs after every builder batch

NAME = Annotated[str, Path(pattern=r"^[A-Za-z0-9_.\-]{1,100}$",
                           description="the golden query's name", examples=["uses_of_human"])]


class GoldenIn(BaseModel):
    """Mark a saved definition golden: called with ``args``; ``expect`` a predicate
    (equals / contains / at_least / belief_above), or the answer as it is now."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [
        {"definition": "uses", "args": ["human"], "expect": {"contains": "cup"}}]})

    definition: str | None = Field(None, max_length=100, description="the saved definition "
                                   "(default: the golden query's name)")
    args: list[Any] = Field(default_factory=list, max_length=20)
    expect: dict[str, Any] | None = None


class GoldenOut(BaseModel):
    name: str
    program: str
    params: dict[str, Any]
    expect: dict[str, Any]
    user: str
    doc_id: str
    applied_order: int | None
    holds: bool
    fails: list[str]


class GoldenList(BaseModel):
    golden: list[GoldenOut]
    held: int = Field(description="feeds held for review now")


class HoldOut(BaseModel):
    doc_id: str
    goldens: list[str]
    reason: str
    held_at: float
    released: str | None
    released_by: str | None
    released_at: float | None
    status: str = Field(description="the feed's status now (held, queued, applied)")


class HoldList(BaseModel):
    holds: list[HoldOut]


def _goldens(service: Any) -> list[dict[str, Any]]:
    guard = service.engine.guard
    with service.lock.read():
        return standing(service.engine.store, guard.goldens())


def _hold_out(service: Any, hold: Any) -> HoldOut:
    doc = service.engine.kb.get(hold.doc_id)
    return HoldOut(**hold.to_dict(), status=doc.status if doc else "missing")


@router.get("/golden", response_model=GoldenList,
            summary="The golden queries in force, whether each holds now, and the held count",
            responses=error_responses(401))
def list_golden(service: ServiceDep, _: Reader) -> GoldenList:
    held = service.engine.kb.counts().get("held", 0)
    return GoldenList(golden=[GoldenOut(**g) for g in _goldens(service)], held=held)


@router.get("/golden/holds", response_model=HoldList,
            summary="Feeds held for review: which golden query each broke and how",
            responses=error_responses(401, 422))
def list_holds(service: ServiceDep, _: Reader,
               all: Annotated[bool, Query(description="released ones too")] = False,
               limit: Annotated[int, Query(ge=1, le=1000)] = 100) -> HoldList:
    holds = service.engine.guard.holds.list(open_only=not all, limit=limit)
    return HoldList(holds=[_hold_out(service, h) for h in holds])


@router.put("/golden/{name}", response_model=GoldenOut,
            summary="Mark a saved definition golden (replacing one takes an admin)",
            description="Runs the definition with `args` now; without `expect` the answer as "
            "it is now is expected. Stored as a KB document (rebuilds replay it); from then on "
            "a feed that breaks it is held for review. Replacing a golden query releases the "
            "feeds it held: they are checked again against the new one.",
            responses=error_responses(400, 401, 403, 404, 409, 422))
def put_golden(name: NAME, service: ServiceDep, principal: Contributor,
               item: Annotated[GoldenIn, Body()]) -> GoldenOut:
    guard = service.engine.guard
    if name not in guard.goldens() and len(guard.goldens()) >= MAX_GOLDEN:
        raise APIError(f"there are {MAX_GOLDEN} golden queries already (each runs after every "
                       "builder batch): retire one first (DELETE /golden/{name})", status=409,
                       type="conflict", details={"max": MAX_GOLDEN})
    if name in guard.goldens() and not principal.can("admin"):
        raise Forbidden(f"golden query '{name}' exists: replacing it (which releases the "
                        f"feeds it held) takes the 'admin' role; your key has "
                        f"'{principal.role}'")
    try:
        with service.lock.read():
            body, _ = prepare_golden(service.engine.store, service.definitions, name,
                                     definition=item.definition, args=item.args,
                                     expect=item.expect, user=principal.user)
    except GoldenInputError as exc:
        if exc.not_found:
            raise NotFound(str(exc), details={"definition": item.definition or name}) from None
        raise InvalidInput(str(exc), details={"args": item.args}) from None
    except GoldenError as exc:
        raise InvalidInput(str(exc), details={"expect": item.expect}) from None
    except rql.RQLError as exc:
        raise APIError(f"the golden query does not run: {exc}", status=422,
                       type=f"rql_{exc.kind}", details=exc.to_dict()) from None
    outcome = service.submit_and_wait(KIND, body, source=principal.user, meta={"via": "api"})
    if outcome.status == "rejected":
        raise APIError(f"the golden document was rejected: {outcome.reason}", status=409,
                       type="conflict", details={"id": outcome.id, "reason": outcome.reason})
    for g in _goldens(service):
        if g["name"] == name and g["doc_id"] == outcome.id:
            return GoldenOut(**g)
    raise APIError(f"golden query '{name}' is stored (document {outcome.id}) but not applied "
                   "yet: GET /golden shows it once the builder has", status=409,
                   type="conflict", details={"id": outcome.id})


@router.delete("/golden/{name}", status_code=204, summary="Retire a golden query (admin)",
               responses=error_responses(401, 403, 404, 422))
def delete_golden(name: NAME, service: ServiceDep, principal: Admin) -> None:
    if name not in service.engine.guard.goldens():
        raise NotFound(f"no golden query '{name}' (GET /golden lists them)",
                       details={"name": name})
    body = retire_body(name, user=principal.user, nonce=str(time.time_ns()))
    outcome = service.submit_and_wait(KIND, body, source=principal.user, meta={"via": "api"})
    if outcome.status == "rejected":
        raise APIError(f"the retirement was rejected: {outcome.reason}", status=409,
                       type="conflict", details={"id": outcome.id})


@router.post("/feeds/{doc_id}/approve", response_model=HoldOut,
             summary="Approve a held feed (admin): it is queued again and applied without the "
             "golden check, after what is queued now",
             responses=error_responses(401, 403, 404, 409, 422))
def approve_feed(doc_id: Annotated[str, Path(max_length=64)], service: ServiceDep,
                 principal: Admin) -> HoldOut:
    holds = service.engine.guard.holds
    try:
        hold = holds.approve(doc_id, user=principal.user)
    except KeyError:
        raise NotFound(f"no feed with id '{doc_id}' (GET /golden/holds lists the held ones)",
                       details={"id": doc_id}) from None
    except NotHeld as exc:
        raise APIError(str(exc), status=409, type="conflict", details={"id": doc_id}) from None
    service.notify()
    service.wait_applied(doc_id)
    return _hold_out(service, hold)
