"""One schema check per kind of KB document, for the graph builder to run before applying.

The API validates what it receives, but a document can reach the KB by other paths (a script
on ``KB.submit``, an older version's queue, a partner writing the KB): the builder checks each
queued document against the same schema (``ingest.schema``, through ``ingest.parser``), so a
bad one is rejected with the field and the problem instead of half-applied or crashing the
builder. ``trust`` and ``undo`` documents have no schema model: their handlers
(``engine.inference.handlers``) are their validators and already run at the builder.

One exception, for speed, decided by the builder: a document the KB sealed (``KB.sealed``,
an HMAC of its kind and body under the KB's secret, made when ``ingest.parser.submit_feeds``
stored what it had validated; validating WordNet's 357k node specs again would cost the
builder several times its own time) is not checked again. A ``meta.validated`` label alone
proves nothing: anyone can copy it. The engine opened by the entry points
(``api.runtime.open_engine``) gets these checks; the engine layer imports none of this.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel

from engine.builder import Validator
from engine.kb import Document
from ingest.errors import FeedError, FeedIssue
from ingest.labels import KIND as LABEL_KIND
from ingest.labels import TrajectoryLabel
from ingest.parser import validate_model
from ingest.schema import Edit, Feed, Feedback

# Shown in a rejection: where each kind's fields are described.
SCHEMA_DOCS = {"feed": "README.md 'Feeds' (ingest/schema.py Feed)",
               "feedback": "docs/api.md POST /feedback (ingest/schema.py Feedback)",
               "edit": "docs/api.md POST /edits (ingest/schema.py Edit)",
               "label": "docs/planit.md POST /labels (ingest/labels.py TrajectoryLabel)"}
MAX_ISSUES_SHOWN = 5
UNAPPLIED = {"created_at"}  # metadata the builder never reads (its text form may vary)


class DocumentError(ValueError):
    """A KB document that does not match its kind's schema: each field path and problem."""

    def __init__(self, kind: str, issues: list[FeedIssue]) -> None:
        self.kind = kind
        self.issues = issues
        shown = "; ".join(str(issue) for issue in issues[:MAX_ISSUES_SHOWN])
        more = f"; ... and {len(issues) - MAX_ISSUES_SHOWN} more" if len(
            issues) > MAX_ISSUES_SHOWN else ""
        super().__init__(f"invalid {kind} document: {shown}{more} "
                         f"(its fields: {SCHEMA_DOCS.get(kind, 'ingest/schema.py')})")


def unnormalized(raw: Any, normal: Any, path: str = "") -> list[FeedIssue]:
    """The fields of a stored body whose value the schema would normalize (``'Coffee  Mug'``
    -> ``'Coffee Mug'``): the builder applies the body as stored, so it must already be in
    the form the parser stores, or a rebuild and the live graph could disagree on a handle."""
    if isinstance(raw, dict) and isinstance(normal, dict):
        return [issue for key, value in raw.items() if key in normal and key not in UNAPPLIED
                for issue in unnormalized(value, normal[key], f"{path}.{key}" if path else key)]
    if isinstance(raw, list) and isinstance(normal, list) and len(raw) == len(normal):
        return [issue for i, (a, b) in enumerate(zip(raw, normal, strict=True))
                for issue in unnormalized(a, b, f"{path}.{i}")]
    if raw == normal:
        return []
    return [FeedIssue(path, f"stored as {raw!r}, which the schema normalizes to {normal!r}; "
                            "submit it through ingest.parser or the API, which store the "
                            "normalized form")]


def _checked(kind: str, model: type[BaseModel], body: dict[str, Any]) -> None:
    try:
        parsed = validate_model(model, body)
    except FeedError as exc:
        raise DocumentError(kind, exc.issues) from None
    issues = unnormalized(body, parsed.model_dump(mode="json"))
    if issues:
        raise DocumentError(kind, issues)


def check_feed(doc: Document) -> None:
    """Raise DocumentError unless the feed is valid and normalized."""
    _checked("feed", Feed, doc.body)


def _model(kind: str, model: type[BaseModel]) -> Validator:
    def check(doc: Document) -> None:
        _checked(kind, model, doc.body)

    check.__doc__ = f"Raise DocumentError unless the body is a valid {model.__name__}."
    return check


def document_validators() -> dict[str, Validator]:
    """kind -> its schema check (raises DocumentError), for ``GraphBuilder(validators=...)``."""
    return {"feed": check_feed, "feedback": _model("feedback", Feedback),
            "edit": _model("edit", Edit), LABEL_KIND: _model(LABEL_KIND, TrajectoryLabel)}

