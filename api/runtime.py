"""Opening the engine for an entry point (CLI command, service, worker)."""

from __future__ import annotations

from engine.runtime import Engine
from engine.settings import Settings
from engine.store import GraphStore
from ingest.documents import document_validators


def open_engine(settings: Settings, *, store: GraphStore | None = None) -> Engine:
    """KB, graph store (loaded and durable) and builder for ``settings``, with every document
    kind's schema check (``ingest.documents``) at the builder: the layer that owns the
    schemas hands them to the engine, which imports no layer above it."""
    return Engine(settings, store=store, validators=document_validators())


def open_graph(settings: Settings) -> GraphStore:
    """The graph store, loaded from the KB, for read-only commands such as ``query``."""
    return open_engine(settings).store
