"""Inference on the graph (section 6.4): beliefs, context-aware name resolution (merge),
polysemy splits, and the reversible operations that record each decision.

``InferenceBuilder`` is the graph builder the engine runs: exact-handle feeds go straight
through the core union of eq. 6.1; name-only specs are resolved by context, and the nodes a
feed touched are checked for merges and splits. See docs/inference.md and docs/beliefs.md.
"""

from __future__ import annotations

from engine.inference.builder import InferenceBuilder, Thresholds
from engine.inference.morphy import Morphy, get_morphy
from engine.inference.operations import UndoConflict, merge_nodes, split_node

__all__ = [
    "InferenceBuilder", "Morphy", "Thresholds", "UndoConflict", "get_morphy", "merge_nodes",
    "split_node",
]
