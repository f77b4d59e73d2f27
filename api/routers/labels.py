"""PlanIt labelling (chapter 3's site, docs/planit.md): the trajectories to label, and a
contributor's bad / neutral / good marks on their segments, stored as ``label`` KB documents.

``GET /labels/tasks`` lists the Trajectory nodes under ``planit.labelling`` (published by
``robobrain plan labelling``) with their image; ``POST /labels`` stores one contributor's
labels of one trajectory (the document carries the trajectory's scene and waypoints, so the
learner reads it from the KB alone); ``GET /labels`` lists what was stored.
"""

from __future__ import annotations

from typing import Any, Literal

from fastapi import APIRouter, Body, Query
from fastapi.responses import JSONResponse
from pydantic import BaseModel, ConfigDict, Field

from api.deps import Contributor, Reader, ServiceDep
from api.errors import APIError, InvalidInput, NotFound, error_responses
from api.service import Service
from ingest.labels import KIND, LABELS

router = APIRouter(tags=["labels"])

TASKS = "planit.labelling"  # learners.planit.labelling.TASKS (the API imports no learner)
MAX_TASKS = 500


class LabelIn(BaseModel):
    """A contributor's labels of a trajectory: one of bad / neutral / good per segment."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [{
        "trajectory": "planit.trajectory.bedroom-000.0@3f2a9c0d1e2b",
        "labels": ["good", "good", "bad", "neutral", "good"], "contributor": "ada"}]})

    trajectory: str = Field(min_length=1, max_length=300)
    labels: list[Literal["bad", "neutral", "good"]] = Field(min_length=1, max_length=50)
    contributor: str | None = Field(None, min_length=1, max_length=200, description=(
        "the contributor's name when the caller is not signed in (a signed-in caller is "
        "recorded under its own user name)"))


class LabelOut(BaseModel):
    """A stored label document."""

    id: str
    status: Literal["queued", "applied", "rejected", "held"]
    trajectory: str
    contributor: str
    labels: list[str]
    reason: str | None = None


def _trajectory(service: Service, handle: str) -> dict[str, Any]:
    with service.lock.read():
        node = service.engine.store.get_nodes([handle]).get(handle)
    if node is None or node.type != "Trajectory":
        raise NotFound(f"no Trajectory node with handle '{handle}' (GET /labels/tasks lists "
                       "the trajectories to label)", details={"trajectory": handle})
    props = node.props or {}
    if not isinstance(props.get("segments"), list) or not isinstance(props.get("points"), list):
        raise APIError(f"Trajectory '{handle}' has no segments / points to label",
                       status=409, type="conflict", details={"trajectory": handle})
    return props


@router.get("/labels/tasks", summary="Trajectories to label, with their images",
            responses=error_responses(401))
def tasks(service: ServiceDep, principal: Reader,
          limit: int = Query(100, ge=1, le=MAX_TASKS)) -> dict[str, Any]:
    store = service.engine.store
    with service.lock.read():
        edges = store.neighbors(TASKS, types=["HasTrajectory"], direction="out", limit=limit)
        nodes = store.get_nodes([e.dst for e in edges])
    out = []
    for e in edges:
        node = nodes.get(e.dst)
        if node is None or node.type != "Trajectory":
            continue
        props = node.props or {}
        scene = props.get("scene") or {}
        out.append({"trajectory": node.handle, "name": node.name,
                    "scene": scene.get("name"), "kind": scene.get("kind"),
                    "segments": len(props.get("segments") or []),
                    "image": props.get("image") or (node.media[0] if node.media else None),
                    "animation": props.get("animation")})
    return {"tasks": out, "labels": list(LABELS)}


@router.post("/labels", response_model=LabelOut, summary="Label a trajectory's segments",
             responses=error_responses(401, 403, 404, 409, 422)
             | {202: {"model": LabelOut, "description": "stored, not applied yet"}})
def post_label(service: ServiceDep, principal: Contributor, item: LabelIn = Body()
               ) -> JSONResponse:
    props = _trajectory(service, item.trajectory)
    segments = props["segments"]
    if len(item.labels) != len(segments):
        raise InvalidInput(f"{len(item.labels)} labels for the {len(segments)} segments of "
                           f"'{item.trajectory}': give one of {list(LABELS)} per segment",
                           details={"trajectory": item.trajectory, "segments": len(segments),
                                    "labels": len(item.labels)})
    who = principal.user if principal.authenticated or not item.contributor else \
        item.contributor
    body = {"trajectory": item.trajectory, "contributor": who, "labels": list(item.labels),
            "segments": segments, "points": props["points"], "scene": props.get("scene")}
    outcome = service.submit_and_wait(KIND, body, source=f"user:{who}", meta={"via": "api"})
    if outcome.status == "rejected":
        raise APIError(f"the label was rejected: {outcome.reason}", status=409,
                       type="conflict", details={"id": outcome.id, "reason": outcome.reason})
    out = LabelOut(id=outcome.id, status=outcome.status,  # type: ignore[arg-type]
                   trajectory=item.trajectory, contributor=who, labels=list(item.labels))
    return JSONResponse(out.model_dump(), status_code=200 if outcome.status == "applied"
                        else 202)


@router.get("/labels", summary="Stored labels, newest last", responses=error_responses(401))
def list_labels(service: ServiceDep, principal: Reader,
                trajectory: str | None = Query(None, max_length=300),
                limit: int = Query(100, ge=1, le=1000)) -> dict[str, Any]:
    kb = service.engine.kb
    docs = kb.list_documents(kind=KIND, limit=10_000 if trajectory else limit)
    rows = [LabelOut(id=d.id, status=d.status, trajectory=d.body.get("trajectory", ""),
                     contributor=d.body.get("contributor", ""), labels=d.body.get("labels", []),
                     reason=d.reason).model_dump()
            for d in docs if trajectory is None or d.body.get("trajectory") == trajectory]
    return {"labels": rows[-limit:]}
