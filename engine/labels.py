"""The ``label`` KB document (ingest/labels.py: a contributor's marks on a PlanIt
trajectory's segments) at the graph builder.

Labels are training data kept in the KB for learners (learners/planit/labelling.py reads
them there), not graph knowledge: applying one changes no node or edge, so the graph stays
a function of feeds and feedback, and a rebuild replays a label as the same no-op. Its
schema is checked before this runs (``ingest.documents``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from engine.documents import Op
from engine.kb import Document

if TYPE_CHECKING:  # annotations only: the builder imports this module to register it
    from engine.builder import GraphBuilder

KIND = "label"


def apply_label(builder: GraphBuilder, doc: Document) -> list[Op]:
    """Accept the label (it stays in the KB, applied); no graph operation."""
    return []
