"""Feeds in (native or legacy JSON, JSON arrays, JSON Lines) and their status out.

Why the body is never parsed on the event loop: it is read there, then parsed and stored in
a worker thread, or, over ``FEED_BYTES``, in the slow lane's process (api/rql_lane.py), where
the collector's passes over a large feed's objects cannot stop this process's event loop.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

import orjson
from fastapi import APIRouter, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse, Response

from api.deps import Contributor, Reader, ServiceDep
from api.errors import APIError, NotFound, error_responses
from api.rql_lane import FEED_BYTES, LaneUnavailable
from api.schemas import DocumentList, DocumentOut, FeedAccepted
from api.service import Service
from engine.kb import KB, Document

router = APIRouter(tags=["feeds"])
FEED_WAIT_S = 300.0  # a 16 MB feed in a busy, lower-priority lane

FEED_EXAMPLE = {
    "source": "partner-lab", "source_version": "1", "source_url": "https://example.org/f/1",
    "feed_type": "Object Affordance",
    "nodes": [{"handle": "standing_human", "name": "standing human", "type": "Concept"},
              {"handle": "shoe", "name": "shoe", "type": "Object"}],
    "edges": [{"src": "standing_human", "type": "CanUse", "dst": "shoe"}],
}
LEGACY_EXAMPLE = {
    "feedtype": "Object Affordance",
    "text": "The position of a #Standing_human while using a #shoe is distributed as "
            "#$heatmap_12.",
    "source_text": "Hallucinating Humans",
    "source_url": "http://pr.cs.cornell.edu/hallucinatinghumans/",
    "mediashow": ["True", "True"], "media": ["shoe_.jpg", "shoe_12_1.jpg_cr.jpg"],
    "mediatype": ["Image", "Image"],
    "keywords": ["Human", "Affordance", "Object", "shoe", "Standing"],
    "mediamap": ["#1", "#0#1#2"],
    "graphStructure": ["spatially_distributed_as: #1 ->#2",
                       "spatially_distributed_as: #0 ->#2", "can_use: #0 ->#1"],
}
REQUEST_BODY = {
    "required": True,
    "description": "one feed, a JSON array of feeds, or JSON Lines (one feed per line); "
                   "native (schema Feed) or legacy RoboBrain format",
    "content": {
        "application/json": {
            "schema": {"anyOf": [{"$ref": "#/components/schemas/Feed"},
                                 {"type": "array", "items": {"$ref": "#/components/schemas/Feed"}},
                                 {"type": "object", "description": "a legacy feed"}]},
            "examples": {"native": {"value": FEED_EXAMPLE},
                         "legacy": {"value": LEGACY_EXAMPLE}}},
        "application/x-ndjson": {"schema": {"type": "string"},
                                 "example": '{"source": "a", "nodes": [{"handle": "x"}]}\n'
                                            '{"source": "a", "nodes": [{"handle": "y"}]}\n'},
    },
}


def document_out(doc: Document, *, body: bool = False) -> DocumentOut:
    return DocumentOut(id=doc.id, kind=doc.kind, source=doc.source, status=doc.status,  # type: ignore[arg-type]
                       reason=doc.reason, received_at=doc.received_at,
                       applied_order=doc.applied_order, meta=doc.meta,
                       body=doc.body if body else None)


@router.post(
    "/feeds", status_code=202, response_model=FeedAccepted, openapi_extra={"requestBody":
                                                                          REQUEST_BODY},
    summary="Submit feeds: stored in the KB and queued for the graph builder, atomically",
    description="Answers 202 with the feed id(s) once the KB holds them (nothing accepted is "
    "lost); the builder applies them in the background: GET /feeds/{id} tells the status. "
    "A feed with any problem is rejected whole with 422 and every problem's field path, "
    "and nothing is stored. Resubmitting the same feed is a no-op returning the same id.",
    responses=error_responses(400, 401, 403, 413, 422))
async def submit_feed(request: Request, service: ServiceDep, principal: Contributor
                      ) -> Response:
    raw = await request.body()
    lane = service.lane
    if lane is not None and len(raw) > FEED_BYTES:
        if lane.ready:
            try:
                return _answer(service, await run_in_threadpool(_in_lane, service, raw))
            except LaneUnavailable:
                pass  # gone meanwhile: parse it here
        else:
            lane.want()
    return _answer(service, await run_in_threadpool(_store, service, raw))


def parse_body(raw: bytes) -> list[Any]:
    """The feeds of a request body (native or legacy JSON, a JSON array, JSON Lines); the
    answer's APIError for a body that is not UTF-8 or not valid feeds."""
    from ingest.errors import FeedError
    from ingest.parser import parse_text

    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise APIError(f"the body is not UTF-8 text: {exc.reason} at byte {exc.start}",
                       status=400, type="bad_request") from None
    try:
        return parse_text(text, filename="request body")
    except FeedError as exc:
        issues = [i.to_dict() for i in exc.issues]
        raise APIError(str(exc), status=422, type="invalid_feed",
                       details={"issues": issues}) from None


def _store(service: Service, raw: bytes) -> dict[str, Any]:
    """Parse and store here, in a worker thread (a small body, or no slow lane)."""
    return stored(service.engine.kb, parse_body(raw))


def stored(kb: KB, feeds: list[Any]) -> dict[str, Any]:
    """Store parsed feeds; their ids, whether each is new, and the first one's status (read
    here, not on the event loop: reading a document parses its body)."""
    from ingest.parser import submit_feeds

    done = submit_feeds(kb, feeds)
    first = kb.get(done[0].id)
    return {"ids": [s.id for s in done], "created": [s.created for s in done],
            "status": first.status if first else "queued"}


def _in_lane(service: Service, raw: bytes) -> dict[str, Any] | Response:
    """Parse and store in the slow lane (api/rql_lane.py): the megabytes of objects a large
    feed parses into, and the collector's passes over them, stay out of this process."""
    assert service.lane is not None
    reply = service.lane.run({"kind": "feed", "body": raw}, FEED_WAIT_S)
    if reply.kind != "answer":
        return Response(reply.body, status_code=reply.status, media_type="application/json")
    return orjson.loads(reply.body)


def _answer(service: Service, submitted: dict[str, Any] | Response) -> Response:
    if isinstance(submitted, Response):
        return submitted
    service.notify()
    ids = submitted["ids"]
    result = FeedAccepted(id=ids[0], ids=ids, created=submitted["created"],
                          status=submitted["status"])
    return JSONResponse(result.model_dump(), status_code=202,
                        headers={"Location": f"/feeds/{ids[0]}"})


@router.get("/feeds", response_model=DocumentList, summary="List KB documents and their status",
            responses=error_responses(401, 422))
def list_feeds(
    service: ServiceDep, _: Reader,
    status: Annotated[Literal["queued", "applied", "rejected", "held"] | None, Query()] = None,
    kind: Annotated[Literal["feed", "feedback", "edit"] | None, Query()] = None,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Annotated[int, Query(ge=0, le=10**9)] = 0,
) -> DocumentList:
    docs = service.engine.kb.list_documents(status=status, kind=kind, limit=limit, offset=offset)
    return DocumentList(documents=[document_out(d) for d in docs], offset=offset, limit=limit)


@router.get("/feeds/{doc_id}", response_model=DocumentOut,
            summary="One feed (or feedback / edit document): queued, applied or rejected + reason",
            responses=error_responses(401, 404, 422))
def get_feed(
    doc_id: str, service: ServiceDep, _: Reader,
    body: Annotated[bool, Query(description="include the document itself")] = False,
) -> DocumentOut:
    doc = service.engine.kb.get(doc_id)
    if doc is None:
        raise NotFound(f"no feed with id '{doc_id}' (ids are returned by POST /feeds)",
                       details={"id": doc_id})
    return document_out(doc, body=body)
