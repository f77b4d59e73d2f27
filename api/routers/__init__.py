"""One router per resource; ``api.app.create_app`` gathers them (``ROUTERS``)."""

from __future__ import annotations

ROUTERS = ["health", "rql", "definitions", "feeds", "feedback", "nodes", "search", "media",
           "stats", "admin", "session", "types", "golden", "gaps", "export",
           "labels"]
