"""A node and its neighborhood: counts per edge type, one page of edges, the other ends."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Path, Query

from api.deps import Reader, ServiceDep
from api.errors import NotFound, error_responses
from api.schemas import EdgeOut, Neighborhood, NodeOut, NodeSummary, Page
from engine.inference.explain import evidence_of

router = APIRouter(tags=["graph"])

MAX_PAGE = 500


@router.get(
    "/nodes/{handle:path}", response_model=Neighborhood,
    summary="A node, its edge counts per type, and a page of its edges",
    description="Fan-out is capped: `limit` edges per page (at most 500), `offset` pages on; "
    "`counts` always covers every edge. Filter by `direction` and edge `type` (repeatable).",
    responses=error_responses(401, 404, 422))
def get_node(
    service: ServiceDep, _: Reader,
    handle: Annotated[str, Path(description="the node's handle", examples=["mug.n.04"])],
    direction: Annotated[Literal["out", "in", "both"], Query(
        description="which edges to page through")] = "both",
    type: Annotated[list[str] | None, Query(description="only these edge types",
                                            examples=[["IsTypeOf"]])] = None,
    limit: Annotated[int, Query(ge=1, le=MAX_PAGE, description="edges per page")] = 50,
    offset: Annotated[int, Query(ge=0, le=10**9, description="edges to skip")] = 0,
) -> Neighborhood:
    store = service.engine.store
    with service.lock.read():
        node = store.get_nodes([handle]).get(handle)
        if node is None:
            raise NotFound(f"no node with handle '{handle}' (find handles with GET /search?q=)",
                           details={"handle": handle})
        every = store.neighbors(handle, direction="both")
        counts: dict[str, dict[str, int]] = {"out": {}, "in": {}}
        for e in every:
            if e.src == handle:
                counts["out"][e.type] = counts["out"].get(e.type, 0) + 1
            if e.dst == handle:
                counts["in"][e.type] = counts["in"].get(e.type, 0) + 1
        wanted = set(type) if type else None
        chosen = [e for e in every
                  if (wanted is None or e.type in wanted)
                  and (direction == "both" or (e.src == handle) == (direction == "out"))]
        page = chosen[offset:offset + limit]
        others = {e.dst if e.src == handle else e.src for e in page}
        found = store.get_nodes(others)
        neighbors = {h: NodeSummary(handle=n.handle, name=n.name, type=n.type, belief=n.belief,
                                    media=list(n.media)) for h, n in found.items()}
        nxt = offset + limit if offset + limit < len(chosen) else None
        return Neighborhood(
            node=NodeOut.of(node), degree=len(every), counts=counts,
            edges=[EdgeOut.of(e) for e in page], neighbors=neighbors,
            page=Page(offset=offset, limit=limit, total=len(chosen), next_offset=nxt),
            evidence=evidence_of(service.engine.kb,
                                 [*node.sources, *(d for e in page for d in e.sources)]))
