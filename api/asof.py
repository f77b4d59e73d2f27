"""As-of answers in the API: one :class:`engine.asof.PastGraphs` per server process (its LRU
and the data dir's interval snapshots), and the 422 an unusable ``as_of`` gets.

Why here: the routers (POST /rql, GET /export) only ask for "the graph as of this value";
how it is built (snapshot + bounded replay) is engine/asof.py's. On a Bolt deployment the
past graph is a memory graph rebuilt from the KB as well (docs/asof.md).
"""

from __future__ import annotations

from typing import Any

from api.errors import InvalidInput
from api.service import Service
from engine.asof import AsOf, AsOfError, PastGraphs, for_settings, resolve
from engine.memory import MemoryStore

__all__ = ["as_of_graph", "past_graphs"]


def past_graphs(service: Service) -> PastGraphs:
    """This process's past graphs (made on first use)."""
    graphs = service.cache.get("asof")
    if graphs is None:
        engine = service.engine
        graphs = service.cache.setdefault("asof", for_settings(
            engine.kb, service.settings, live_snapshot=engine.snapshot_path))
    return graphs


def invalid(exc: AsOfError, value: Any, field: str = "as_of") -> InvalidInput:
    """The API's answer to an as-of value it cannot use (what, where, how to fix)."""
    return InvalidInput(f"{field}: {exc}", details={"field": field, "value": value})


def as_of_graph(service: Service, value: int | str, field: str = "as_of"
                ) -> tuple[MemoryStore, AsOf]:
    """The graph as it stood at ``value`` (a KB position or an ISO 8601 time) and which
    position that is. Builds it off the live graph: call it off the event loop."""
    try:
        at = resolve(service.engine.kb, value)
        return past_graphs(service).graph(at.position), at
    except AsOfError as exc:
        raise invalid(exc, value, field) from None
