"""Edge-type registration as a KB document (kind ``edge_type``), so the registry C is data:
an admin registers a type (``robobrain types add NAME --description ...``, ``POST /types``),
every process and every rebuild replays the registration in KB order, and a feed is checked
against the registry as it stood at the feed's position in the KB.

Body: ``{"name": "HasWeights", "description": "...", "user": u, "nonce": n}``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from engine.documents import BuildError, Op
from engine.kb import KB, Document
from engine.model import BUILTIN_EDGE_TYPES, EdgeTypes, check_type_name
from engine.oplog import TypeOp

if TYPE_CHECKING:  # annotations only: the builder imports this module to register it
    from engine.builder import GraphBuilder

KIND = "edge_type"
MAX_DESCRIPTION = 500


class EdgeTypeError(ValueError):
    """A registration that cannot be accepted (bad name, built-in name, no description)."""


def validate_registration(body: dict[str, Any]) -> tuple[str, str]:
    """(name, description) of a registration body, or EdgeTypeError saying what to fix."""
    name, description = body.get("name"), body.get("description")
    try:
        check_type_name(name)  # type: ignore[arg-type]
    except ValueError as exc:
        raise EdgeTypeError(f"edge_type: {exc}") from None
    if name in BUILTIN_EDGE_TYPES:
        raise EdgeTypeError(f"edge_type: '{name}' is built in ({BUILTIN_EDGE_TYPES[name]}); "
                            "nothing to register")
    if not isinstance(description, str) or not description.strip():
        raise EdgeTypeError(f"edge_type: '{name}' needs a description (--description "
                            "'src ... dst'), so that others know when to use it")
    if len(description) > MAX_DESCRIPTION:
        raise EdgeTypeError(f"edge_type: the description has {len(description)} characters; "
                            f"at most {MAX_DESCRIPTION}")
    return name, description.strip()  # type: ignore[return-value]


def registration(name: str, description: str, *, user: str, nonce: str) -> dict[str, Any]:
    """The body of an ``edge_type`` document (validated: EdgeTypeError if it is not valid)."""
    body = {"name": name, "description": description, "user": user, "nonce": nonce}
    name, description = validate_registration(body)
    return {**body, "name": name, "description": description}


def apply_edge_type(builder: GraphBuilder, doc: Document) -> list[Op]:
    """Register the type in the builder's registry (and this process's); op ``type``."""
    try:
        name, description = validate_registration(doc.body)
    except EdgeTypeError as exc:
        raise BuildError(str(exc)) from None
    if not builder.edge_types.register(name, description):
        return []
    return [TypeOp(name)]


def registered_types(kb: KB, *, before_order: int | None = None,
                     queued: bool = False) -> dict[str, str]:
    """Types registered in ``kb``: by the documents applied before ``before_order`` (all
    applied ones if None), and with ``queued`` also by those still in the queue (what a
    feed submitted now may use; the builder checks again at the feed's position)."""
    out: dict[str, str] = {}
    statuses = ("applied", "queued") if queued else ("applied",)
    for status in statuses:
        for doc in kb.list_documents(kind=KIND, status=status, limit=10**9):
            if status == "applied" and before_order is not None and (
                    doc.applied_order is None or doc.applied_order >= before_order):
                continue
            try:
                name, description = validate_registration(doc.body)
            except EdgeTypeError:
                continue
            out[name] = description
    return out


def load_registry(registry: EdgeTypes, kb: KB, *, before_order: int | None = None) -> None:
    """Fill ``registry`` with the registrations applied before ``before_order`` (a builder
    that starts from a snapshot, where those documents are not replayed)."""
    for name, description in registered_types(kb, before_order=before_order).items():
        registry.register(name, description)
