"""GET /export: the offline subgraph (``.rbk``) some RQL programs need, or an update of one.

Why GET: a robot downloads it like any file (``curl -o robot.rbk``). The programs run with the
saved definitions in scope, on the live graph under its read lock, reading only; the file says
which KB position it reflects. ``since=P`` answers the update from the export at position
``P`` instead: the same programs are run on the graph as it stood at ``P`` (api/asof.py) and
only the difference is sent (engine/export.py).
"""

from __future__ import annotations

import json
from typing import Annotated, Any

from fastapi import APIRouter, Query
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import Response

from api.asof import as_of_graph
from api.deps import Reader, ServiceDep
from api.errors import APIError, InvalidInput, error_responses, rql_error_response
from api.offline import export_programs, update_bytes
from api.routers.rql import Rejected, prepare, rql_module
from api.service import Service
from engine.asof import iso_time
from engine.export import ExportError, Subgraph, write

router = APIRouter(tags=["rql"])

MEDIA_TYPE = "application/vnd.robobrain.subgraph+zip"
MAX_PROGRAMS = 64


def _params(raw: str | None) -> dict[str, Any]:
    if not raw:
        return {}
    try:
        value = json.loads(raw)
    except ValueError as exc:
        raise InvalidInput(f"query.params: not JSON ({exc}); write a JSON object such as "
                           '{"who": "Human"}', details={"field": "params"}) from None
    if not isinstance(value, dict):
        raise InvalidInput("query.params: must be a JSON object such as {\"who\": \"Human\"}",
                           details={"field": "params"})
    return value


def _library(service: Service) -> list[dict[str, str]]:
    return [{"name": d.name, "source": d.source.strip()} for d in service.definitions.list()]


def _export(service: Service, programs: list[str], params: dict[str, Any],
            since: int | None, media: bool, as_of: str | None = None
            ) -> tuple[bytes, int, str]:
    """(file bytes, KB position, kind) of an export or an update (``as_of``: of the graph as
    it stood then). Runs in a worker thread."""
    rql = rql_module()
    limits = rql.limits_from(None, service.settings)
    library = _library(service)

    def prep(text: str) -> Any:
        return prepare(service, text).prepared

    store_media = service.media if media else None
    engine = service.engine
    if as_of is not None:
        past, at = as_of_graph(service, as_of)
        position = at.position
        fresh = export_programs(past, programs, params=params, prepare=prep, library=library,
                                limits=limits, position=position, time=iso_time(at.time),
                                media=store_media, include_media=media)
    else:
        with service.lock.read():
            position = service.position  # what this process's graph reflects
            fresh = export_programs(engine.store, programs, params=params, prepare=prep,
                                    library=library, limits=limits, position=position,
                                    time=iso_time(engine.kb.applied_at(position)),
                                    media=store_media, include_media=media)
    if since is None:
        return write(fresh), position, "export"
    if since > position:
        raise InvalidInput(f"query.since: position {since} is past this export's position "
                           f"{position}: give the position of the file you hold",
                           details={"field": "since", "value": since})
    old_store, at = as_of_graph(service, since, "since")
    old: Subgraph = export_programs(old_store, programs, params=params, prepare=prep,
                                    library=library, limits=limits, position=at.position,
                                    time=iso_time(at.time), media=store_media,
                                    include_media=media)
    return update_bytes(old, fresh), position, "update"


@router.get(
    "/export", summary="The offline subgraph some RQL programs need (or an update of one)",
    description="Runs each `program` (repeatable; saved definitions in scope; `params` a JSON "
    "object binding their `$names`) and answers a self-contained, versioned, checksummed "
    "`.rbk` file (a zip: manifest.json, graph.json, media/): the nodes, edges and beliefs "
    "their fetches read, the media those nodes reference (`media=false`: keys only) and the "
    "KB position. `as_of`: of the graph as it stood at a KB position or time. `since=P`: only "
    "the update from the export at position P (apply it with "
    "`robobrain export --apply` or the client's `update_file`). docs/asof.md.",
    response_class=Response,
    responses=error_responses(400, 401, 404, 413, 422, 429, 503)
    | {200: {"content": {MEDIA_TYPE: {}}, "description": "the .rbk file or update"}})
async def export(
    service: ServiceDep, _: Reader,
    program: Annotated[list[str], Query(description="an RQL program (repeatable)",
                                        examples=["fetch ({name: 'Human'}) -> ['CanUse'] -> (v)"
                                                  ])],
    params: Annotated[str | None, Query(description="JSON object of $parameters")] = None,
    since: Annotated[int | None, Query(ge=0, description="KB position of the file held: "
                                       "answer only the update since it")] = None,
    media: Annotated[bool, Query(description="include the media objects (else keys only)")
                     ] = True,
    as_of: Annotated[str | None, Query(max_length=64, description="export the graph as it "
                                       "stood at this KB position or ISO 8601 time")] = None,
) -> Response:
    rql = rql_module()
    if len(program) > MAX_PROGRAMS:
        raise InvalidInput(f"query.program: {len(program)} programs; at most {MAX_PROGRAMS} "
                           "per export", details={"field": "program"})
    bound = _params(params)
    try:
        data, position, kind = await run_in_threadpool(_export, service, program, bound, since,
                                                       media, as_of)
    except Rejected as rej:
        return rej.response()
    except rql.RQLError as exc:
        return rql_error_response(exc)
    except ExportError as exc:
        raise APIError(str(exc), status=422, type="invalid_export") from None
    name = "robot.update.rbk" if kind == "update" else "robot.rbk"
    return Response(data, media_type=MEDIA_TYPE, headers={
        "Content-Disposition": f'attachment; filename="{name}"',
        "X-RoboBrain-Position": str(position), "X-RoboBrain-Export": kind})
