"""Contexts: the evidence the resolver compares. A *mention* is one feed's name-only node
spec: its name, type, and context (the spec's ``context`` names plus the names of the nodes
the feed connects it to). A node built from mentions keeps them in its own ``mentions``
field (not in ``props``, which hold what feeds say) as ``[doc_id, ref, [context keys]]``, so
merge, split and explain can see why it exists.

Keys are lemmatized name keys (``Coffee cups`` -> ``coffee_cup``), so surface forms agree.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

from engine.inference.morphy import Morphy
from engine.model import Node
from engine.store import GraphStore

MAX_CONTEXT = 64  # keys kept per mention
MAX_NEIGHBORS = 200  # neighbors read for a profile (hubs are capped)

Mention = list[Any]  # [doc_id, ref, keys]


def keys_of(morphy: Morphy, names: Iterable[str], *, exclude: str = "") -> list[str]:
    """Distinct lemmatized keys of ``names`` in first-seen order, without ``exclude``."""
    out: list[str] = []
    seen = {exclude}
    for name in names:
        if not name:
            continue
        k = morphy.lemma(name)
        if k not in seen:
            seen.add(k)
            out.append(k)
            if len(out) >= MAX_CONTEXT:
                break
    return out


def mentions_of(node: Node) -> list[Mention]:
    """A copy of the node's mentions (``Node.mentions``)."""
    return list(node.mentions)


def profile(
    store: GraphStore, morphy: Morphy, node: Node, *, skip_docs: frozenset[str] = frozenset()
) -> set[str]:
    """What a node is known by: its mentions' context keys and its neighbors' name keys.
    ``skip_docs``: leave out mentions from these documents and the edges only they assert
    (the rest of a node, when one part of it is tested against the others)."""
    keys: set[str] = set()
    for doc, _ref, ctx in mentions_of(node):
        if doc not in skip_docs:
            keys.update(ctx)
    edges = store.neighbors(node.handle, direction="both", limit=MAX_NEIGHBORS)
    others = []
    for e in edges:
        if skip_docs and e.sources and set(e.sources) <= skip_docs:
            continue
        others.append(e.dst if e.src == node.handle else e.src)
    for other in store.get_nodes(sorted(set(others))).values():
        keys.add(morphy.lemma(other.name))
    keys.discard(morphy.lemma(node.name))
    return keys


SMOOTHING = 1.0


def overlap(a: Sequence[str] | set[str], b: set[str], *, ignore: set[str] | None = None
            ) -> float:
    """Smoothed overlap coefficient |a & b| / (min(|a|, |b|) + 1): near 1 when one context
    contains the other, whatever more the bigger one knows; the +1 keeps one shared word
    between two short contexts from counting as agreement. ``ignore``: keys that do not
    discriminate (shared by several candidates)."""
    sa = a if isinstance(a, set) else set(a)
    if ignore:
        sa = sa - ignore
        b = b - ignore
    if not sa or not b:
        return 0.0
    return round(len(sa & b) / (min(len(sa), len(b)) + SMOOTHING), 6)
