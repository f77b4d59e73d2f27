"""GET /gaps: the most-asked questions the graph could not answer (engine.gaps, docs/golden.md).

Before it lists them it asks each listed question again when the graph has changed since it
last did (bounded: three pages of programs, all within one RQL time budget, each under the
RQL limits): one answered now is closed and left out, so a contributor who just answered it
sees it go.
"""

from __future__ import annotations

import time
from typing import Annotated, Any

from fastapi import APIRouter, Query
from pydantic import BaseModel, Field

import rql
from api.deps import Reader, ServiceDep
from api.errors import error_responses
from api.gaps import gap_book, hint
from api.routers.rql import Rejected, prepare
from engine.gaps import Gap, gap_kind

router = APIRouter(tags=["gaps"])


class GapOut(BaseModel):
    key: str
    program: str = Field(description="the question, normalized (rql.print_program)")
    params: dict[str, Any]
    asked: int = Field(description="times it was answered empty (or low-belief) while open")
    why: str = Field(description="'empty' or 'low belief' (the last time)")
    first_at: float
    last_at: float
    hint: dict[str, Any] | None = Field(
        description="what it asked about: {node: {handle | name}, node_type, edge_type, "
        "direction, other_type}, to pre-fill an edit or a feed; null when it cannot be told")


class GapList(BaseModel):
    gaps: list[GapOut]
    open: int = Field(description="open gaps in all")


def _still_open(service: Any, gap: Gap, deadline: float) -> bool:
    """Ask ``gap``'s question again now (once per graph version, and only before
    ``deadline``: a listing never runs past one RQL time budget); False closes it."""
    seen: dict[str, int] = service.cache.setdefault("gaps_checked", {})
    if seen.get(gap.key) == service.version or time.monotonic() >= deadline:
        return True
    try:
        prepared = prepare(service, gap.program)
        limits = rql.limits_from(None, service.settings)
        with service.lock.read():
            answer = rql.execute(service.engine.store, prepared.prepared, params=gap.params,
                                 limits=limits)
    except (Rejected, rql.RQLError, RecursionError):
        seen[gap.key] = service.version
        return True  # it does not run now (a saved definition changed): still unanswered
    if gap_kind(answer, belief_below=service.settings.gaps_belief_below) is None:  # answered
        gap_book(service).close_gap(gap.key)
        seen.pop(gap.key, None)
        return False
    seen[gap.key] = service.version
    return True


@router.get("/gaps", response_model=GapList,
            summary="The most-asked unanswered RQL questions, most asked first",
            description="Programs POST /rql answered empty (or, with `gaps_belief_below`, "
            "only with values below that belief), counted by normalized program and params. "
            "A question answered since is closed and not listed.",
            responses=error_responses(401, 422))
def list_gaps(service: ServiceDep, _: Reader,
              limit: Annotated[int, Query(ge=1, le=200)] = 20,
              offset: Annotated[int, Query(ge=0, le=10**6)] = 0) -> GapList:
    book = gap_book(service)
    service.definitions.refresh()
    out: list[GapOut] = []
    asked = 0
    deadline = time.monotonic() + service.settings.rql_time_budget_s
    while len(out) < limit and asked < 3 * limit:  # bounded: at most 3 pages asked again
        # a gap closed here leaves the open ones, so the next page starts past those kept
        page = book.top(limit - len(out), offset + len(out))
        if not page:
            break
        for gap in page:
            asked += 1
            if _still_open(service, gap, deadline):
                out.append(GapOut(**gap.to_dict(),
                                  hint=hint(gap.program, gap.params, service.definitions)))
    return GapList(gaps=out, open=book.count_open())
