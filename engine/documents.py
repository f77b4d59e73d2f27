"""What the graph builder and the handlers of KB document kinds share, one layer below both:
the error that rejects a document and the handler signature. The builder imports the handler
modules and registers them where it is built; the handlers import this module, not the
builder, so there is no import cycle and no registration by import side effect."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from engine.kb import Document
from engine.oplog import OpRecord

if TYPE_CHECKING:  # annotations only: the builder imports the handler modules
    from engine.builder import GraphBuilder

Op = OpRecord
# How one kind of KB document is applied: (builder, document) -> the operations performed.
Handler = Callable[["GraphBuilder", Document], list[Op]]


class BuildError(ValueError):
    """A queued document that cannot be applied; it is marked rejected with this reason."""
