"""Opening the engine for an entry point (CLI command, service, worker)."""

from __future__ import annotations

from typing import Any

from engine.golden_guard import Runner
from engine.runtime import Engine
from engine.settings import Settings
from engine.store import GraphStore
from ingest.documents import document_validators


def open_engine(settings: Settings, *, store: GraphStore | None = None) -> Engine:
    """KB, graph store (loaded and durable) and builder for ``settings``, with every document
    kind's schema check (``ingest.documents``) at the builder and the golden queries' RQL
    runner (docs/golden.md): the layers that own them hand them to the engine, which imports
    no layer above it."""
    return Engine(settings, store=store, validators=document_validators(),
                  golden_runner=golden_runner(settings))


def golden_runner(settings: Settings) -> Runner:
    """Runs one golden query's program for the guard, under the settings' RQL limits. RQL
    (lark and its grammar, 0.15 s) is imported at the first run: a builder without golden
    queries, such as ``ingest wordnet``'s worker, never loads it."""

    def run(store: GraphStore, program: str, params: dict[str, Any]) -> dict[str, Any]:
        import rql

        return rql.execute(store, program, params=params, settings=settings)

    return run


def open_graph(settings: Settings) -> GraphStore:
    """The graph store, loaded from the KB, for read-only commands such as ``query``."""
    return open_engine(settings).store
