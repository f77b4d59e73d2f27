"""The library of saved RQL definitions that every query can call (api.definitions)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body, Path
from fastapi.responses import Response

import rql
from api.definitions import NAME_RE, NotOneDefinition, parse_definition
from api.deps import Contributor, Reader, ServiceDep
from api.errors import APIError, InvalidInput, NotFound, error_responses
from api.schemas import DefinitionIn, DefinitionList, DefinitionOut

router = APIRouter(tags=["rql"])

NAME = Annotated[str, Path(pattern=NAME_RE.pattern, max_length=100,
                           description="the definition's name", examples=["affordances"])]


@router.get("/definitions", response_model=DefinitionList,
            summary="The saved definitions, in the order they are in scope",
            responses=error_responses(401))
def list_definitions(service: ServiceDep, _: Reader) -> DefinitionList:
    lib = service.definitions
    lib.refresh()
    return DefinitionList(definitions=[DefinitionOut(**d.to_dict()) for d in lib.list()],
                          version=lib.version)


@router.get("/definitions/{name}", response_model=DefinitionOut,
            summary="One saved definition", responses=error_responses(401, 404, 422))
def get_definition(name: NAME, service: ServiceDep, _: Reader) -> DefinitionOut:
    service.definitions.refresh()
    d = service.definitions.get(name)
    if d is None:
        raise NotFound(f"no saved definition '{name}' (list them with GET /definitions)",
                       details={"name": name})
    return DefinitionOut(**d.to_dict())


@router.get("/definitions/{name}/history", summary="Every saved version of a definition",
            responses=error_responses(401, 404, 422))
def definition_history(name: NAME, service: ServiceDep, _: Reader) -> list[dict[str, Any]]:
    rows = service.definitions.history(name)
    if not rows:
        raise NotFound(f"no saved definition '{name}'", details={"name": name})
    return rows


@router.put("/definitions/{name}", response_model=DefinitionOut,
            summary="Save (create or replace) a definition",
            description="The source must be one definition `name params := expression` whose "
            "name is the path's; it is checked against the whole library before it is saved.",
            responses=error_responses(400, 401, 403, 422))
def put_definition(name: NAME, service: ServiceDep, principal: Contributor,
                   item: Annotated[DefinitionIn, Body()]) -> DefinitionOut:
    try:
        head = parse_definition(item.source)
    except rql.RQLError as exc:
        raise APIError(f"the definition does not parse: {exc}", status=422,
                       type=f"rql_{exc.kind}", details=exc.to_dict()) from None
    except NotOneDefinition as exc:
        raise InvalidInput(str(exc), details={"source": item.source}) from None
    if head[0] != name:
        raise InvalidInput(f"the source defines '{head[0]}', not '{name}'",
                           details={"defined": head[0], "path": name})
    from api.routers.rql import check_library

    service.definitions.refresh()  # checked against what other replicas saved, too
    check_library(service.definitions.prelude_with(name, item.source), name)
    d = service.definitions.save(name, item.source, user=principal.user)
    service.cache.pop("rql", None)
    return DefinitionOut(**d.to_dict())


@router.delete("/definitions/{name}", status_code=204, summary="Delete a definition",
               responses=error_responses(401, 403, 404, 422)
               | {409: {"description": "other definitions use it"}})
def delete_definition(name: NAME, service: ServiceDep, principal: Contributor) -> Response:
    service.definitions.refresh()
    if service.definitions.get(name) is None:
        raise NotFound(f"no saved definition '{name}'", details={"name": name})
    from api.routers.rql import check_library

    try:
        check_library(service.definitions.prelude_with(name, None), name)
    except APIError as exc:
        raise APIError(f"cannot delete '{name}': the rest of the library needs it "
                       f"({exc.message})", status=409, type="conflict",
                       details=exc.details) from None
    service.definitions.delete(name, user=principal.user)
    return Response(status_code=204)
