"""Feeds in (native or legacy JSON, JSON arrays, JSON Lines) and their status out."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse

from api.deps import Contributor, Reader, ServiceDep
from api.errors import APIError, NotFound, error_responses
from api.schemas import DocumentList, DocumentOut, FeedAccepted
from engine.kb import Document

router = APIRouter(tags=["feeds"])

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
                      ) -> JSONResponse:
    from ingest.errors import FeedError
    from ingest.parser import parse_text, submit_feeds

    raw = await request.body()

    def store() -> list[Any]:  # parsing and the KB write run off the event loop
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise APIError(f"the body is not UTF-8 text: {exc.reason} at byte {exc.start}",
                           status=400, type="bad_request") from None
        try:
            feeds = parse_text(text, filename="request body")
        except FeedError as exc:
            issues = [i.to_dict() for i in exc.issues]
            raise APIError(str(exc), status=422, type="invalid_feed",
                           details={"issues": issues}) from None
        return submit_feeds(service.engine.kb, feeds)

    submitted = await run_in_threadpool(store)
    service.notify()
    first = service.engine.kb.get(submitted[0].id)
    result = FeedAccepted(id=submitted[0].id, ids=[s.id for s in submitted],
                          created=[s.created for s in submitted],
                          status=first.status if first else "queued")
    return JSONResponse(result.model_dump(), status_code=202,
                        headers={"Location": f"/feeds/{submitted[0].id}"})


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
