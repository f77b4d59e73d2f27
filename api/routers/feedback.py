"""Feedback (approve / disapprove a node or edge) and graph edits (add / delete a node or edge).

Both are KB documents (kinds 'feedback' and 'edit'), so the KB stays the single source of
truth and a rebuild replays them. The answer waits until the document is applied here and
shows the node or edge as it now is (its new belief); 202 if the builder has not got to it
within ``apply_wait_s``.
"""

from __future__ import annotations

import uuid
from typing import Any

from fastapi import APIRouter, Body
from fastapi.responses import JSONResponse

from api.deps import Contributor, Principal, ServiceDep
from api.errors import APIError, NotFound, error_responses
from api.schemas import EdgeOut, NodeOut, WriteResult
from api.service import Outcome, Service
from engine.oplog import NodeOp
from ingest.schema import Edit, Feedback

router = APIRouter(tags=["feedback"])

FEEDBACK_EXAMPLES = {
    "approve an edge": {"value": {"target": {"src": "mug.n.04", "type": "IsTypeOf",
                                             "dst": "drinking_vessel.n.01"},
                                  "verdict": "approve"}},
    "disapprove a node": {"value": {"target": {"handle": "mug.n.04"},
                                    "verdict": "disapprove"}},
    "robot feedback": {"value": {"target": {"src": "egg", "type": "HasTrajectory",
                                            "dst": "traj_17"}, "verdict": "failure"}},
}
EDIT_EXAMPLES = {
    "add an edge": {"value": {"op": "add_edge", "edge": {"src": "mug.n.04", "type": "HasPart",
                                                          "dst": "handle.n.01"}}},
    "delete an edge": {"value": {"op": "delete_edge", "edge": {
        "src": "mug.n.04", "type": "HasPart", "dst": "handle.n.01"}}},
    "add a node": {"value": {"op": "add_node", "node": {"handle": "sweet_tea", "name":
                                                        "sweet tea", "type": "Object"}}},
    "delete a node": {"value": {"op": "delete_node", "node": {"handle": "sweet_tea"}}},
}


def _stamp(body: dict[str, Any], principal: Principal) -> dict[str, Any]:
    if principal.authenticated or not body.get("user"):
        body["user"] = principal.user
    if not body.get("nonce"):  # repeated feedback counts again: a distinct document
        body["nonce"] = uuid.uuid4().hex
    return body


def _result(service: Service, kind: str, outcome: Outcome, *, node: str | None = None,
            edge: tuple[str, str, str] | None = None) -> JSONResponse:
    if outcome.status == "rejected":
        raise APIError(f"the {kind} was rejected: {outcome.reason}", status=409,
                       type="conflict", details={"id": outcome.id, "reason": outcome.reason})
    result = WriteResult(id=outcome.id, kind=kind, status=outcome.status,  # type: ignore[arg-type]
                         reason=outcome.reason)
    if outcome.status == "applied":
        store = service.engine.store
        with service.lock.read():
            if node is not None:
                found = store.get_nodes([node]).get(node)
                result.node = NodeOut.of(found) if found else None
            if edge is not None:
                found_e = store.get_edges([edge]).get(edge)
                result.edge = EdgeOut.of(found_e) if found_e else None
    return JSONResponse(result.model_dump(), status_code=200 if outcome.status == "applied"
                        else 202)


def _need_nodes(service: Service, handles: list[str]) -> None:
    with service.lock.read():
        found = service.engine.store.get_nodes(handles)
    for h in handles:
        if h not in found:
            raise NotFound(f"no node with handle '{h}'", details={"handle": h})


def _need_edge(service: Service, key: tuple[str, str, str]) -> None:
    with service.lock.read():
        found = service.engine.store.get_edges([key])
    if key not in found:
        raise NotFound(f"no edge {key[0]} -{key[1]}-> {key[2]}",
                       details={"src": key[0], "type": key[1], "dst": key[2]})


@router.post("/feedback", response_model=WriteResult,
             summary="Approve or disapprove a node or an edge (or robot success / failure)",
             responses=error_responses(401, 403, 404, 409, 422)
             | {202: {"model": WriteResult, "description": "stored, not applied yet"}})
def feedback(service: ServiceDep, principal: Contributor,
             item: Feedback = Body(openapi_examples=FEEDBACK_EXAMPLES)) -> JSONResponse:
    target = item.target
    if hasattr(target, "handle"):
        node, edge = target.handle, None  # type: ignore[union-attr]
        _need_nodes(service, [node])
    else:
        node, edge = None, (target.src, target.type, target.dst)  # type: ignore[union-attr]
        _need_edge(service, edge)
    body = _stamp(item.model_dump(mode="json"), principal)
    outcome = service.submit_and_wait("feedback", body, source=f"user:{body['user']}",
                                      meta={"via": "api"})
    return _result(service, "feedback", outcome, node=node, edge=edge)


@router.post("/edits", response_model=WriteResult,
             summary="Add or delete a node or an edge",
             responses=error_responses(401, 403, 404, 409, 422)
             | {202: {"model": WriteResult, "description": "stored, not applied yet"}})
def edit(service: ServiceDep, principal: Contributor,
         item: Edit = Body(openapi_examples=EDIT_EXAMPLES)) -> JSONResponse:
    node: str | None = None
    edge: tuple[str, str, str] | None = None
    if item.op in ("add_edge", "delete_edge"):
        assert item.edge is not None
        edge = (item.edge.src, item.edge.type, item.edge.dst)
        if item.op == "add_edge":
            _need_nodes(service, list(dict.fromkeys([edge[0], edge[2]])))
        else:
            _need_edge(service, edge)
    else:
        assert item.node is not None
        node = item.node.handle
        if item.op == "delete_node":
            assert node is not None
            _need_nodes(service, [node])
    body = _stamp(item.model_dump(mode="json", exclude_none=True), principal)
    outcome = service.submit_and_wait("edit", body, source=f"user:{body['user']}",
                                      meta={"via": "api"})
    if item.op == "add_node" and node is None and outcome.status == "applied":
        ops = [op for _, _, b in service.engine.kb.ops(doc_id=outcome.id) for op in b]
        node = next((op.handle for op in ops if isinstance(op, NodeOp)
                     and op.kind in ("+n", "~n")), None)
    return _result(service, "edit", outcome, node=node, edge=edge)
