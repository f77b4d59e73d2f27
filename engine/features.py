"""Appearance of a node from its DeepFeature vectors: what ``similar`` ranks by and what the
media-aware merge compares (issue 14, items 3 and 4).

Why a module of its own: the vectors live in the media store (npz ``vector``, keyed by
content), not in the graph, so both the RQL built-in and the inference need one reader that
finds a node's features in the graph and loads them. A node's features:

- a DeepFeature node: itself;
- an Image: the DeepFeatures it UsesFeature;
- anything else (a synset, an object): the features of the Images it HasAppearance.

Its *appearance* is the unit mean of those vectors; two appearances are compared by cosine
similarity (the descriptors of ingest/image_features.py are unit vectors of non-negative
histograms, so it lies in [0, 1]). Vectors are cached by media key: content-addressed, so a
cached vector is never stale.
"""

from __future__ import annotations

import io
import weakref
from collections import OrderedDict
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from engine.model import Node
from engine.store import GraphStore

__all__ = ["FEATURE_TYPE", "VECTOR_FIELD", "FeatureError", "appearance", "cosine",
           "feature_handles", "load_vector", "media_of", "owners", "similar", "use_media"]

FEATURE_TYPE = "DeepFeature"
VECTOR_FIELD = "vector"
MAX_FEATURES = 10_000  # DeepFeature nodes one ranking reads (a graph of renders has hundreds)
_CACHE_SIZE = 4096
_cache: OrderedDict[str, np.ndarray] = OrderedDict()


_media: weakref.WeakKeyDictionary[Any, Callable[[], Any]] = weakref.WeakKeyDictionary()


def use_media(store: GraphStore, open_media: Callable[[], Any]) -> None:
    """Name the media store that holds the vectors of ``store``'s DeepFeatures (the Engine
    does, where it builds the store); ``open_media`` runs once, on first use."""
    opened: list[Any] = []

    def get() -> Any:
        if not opened:
            opened.append(open_media())
        return opened[0]

    _media[store] = get


def media_of(store: GraphStore) -> Any | None:
    """The media store named for ``store`` by ``use_media``, or None."""
    get = _media.get(store)
    return get() if get is not None else None


class FeatureError(ValueError):
    """A feature vector that cannot be read (missing from the media store, not an npz)."""


def load_vector(media: Any, node: Node) -> np.ndarray | None:
    """The vector of a DeepFeature node (float64), from its first media reference; None when
    the node names no media. FeatureError says which node and key are missing or unreadable."""
    if not node.media:
        return None
    ref = node.media[0]
    key = ref if isinstance(ref, str) else ref.get("key") if isinstance(ref, dict) else None
    if not key:
        return None
    got = _cache.get(key)
    if got is not None:
        _cache.move_to_end(key)
        return got
    try:
        with media.open(key) as f:
            data = f.read()
    except (LookupError, OSError) as exc:
        raise FeatureError(f"the vector of {node.handle} (media key {key}) is not in the media "
                           f"store: {exc}; ingest it again (robobrain ingest pybullet) or point "
                           "ROBOBRAIN_MEDIA / ROBOBRAIN_DATA_DIR at the store that has it"
                           ) from None
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            vec = np.asarray(z[VECTOR_FIELD], dtype=np.float64).ravel()
    except (ValueError, KeyError, OSError) as exc:
        raise FeatureError(f"media {key} of {node.handle} is not an npz with a "
                           f"'{VECTOR_FIELD}' array: {exc}") from None
    _cache[key] = vec
    if len(_cache) > _CACHE_SIZE:
        _cache.popitem(last=False)
    return vec


def cosine(a: np.ndarray, b: np.ndarray) -> float:
    """Cosine similarity (0 when either vector is zero or their sizes differ)."""
    if a.shape != b.shape:
        return 0.0
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    return float(np.dot(a, b) / (na * nb)) if na > 0 and nb > 0 else 0.0


def feature_handles(store: GraphStore, node: Node) -> set[str]:
    """The DeepFeature handles that describe ``node`` (see the module docstring)."""
    if node.type == FEATURE_TYPE:
        return {node.handle}
    if node.type == "Image":
        return {e.dst for e in store.neighbors(node.handle, types=["UsesFeature"])}
    out: set[str] = set()
    for e in store.neighbors(node.handle, types=["HasAppearance"]):
        out.update(x.dst for x in store.neighbors(e.dst, types=["UsesFeature"]))
    return out


def appearance(store: GraphStore, media: Any, handles: Iterable[str]) -> np.ndarray | None:
    """The unit mean vector of the DeepFeatures ``handles``; None when none has a vector."""
    vecs = []
    for n in store.get_nodes(sorted(set(handles))).values():
        if n.type == FEATURE_TYPE:
            v = load_vector(media, n)
            if v is not None and v.any():
                vecs.append(v / np.linalg.norm(v))
    if not vecs or len({v.shape for v in vecs}) != 1:
        return None
    m = np.mean(vecs, axis=0)
    norm = float(np.linalg.norm(m))
    return m / norm if norm > 0 else None


def owners(store: GraphStore) -> dict[str, set[str]]:
    """Every node that has features -> its feature handles: DeepFeatures, Images and the
    nodes with appearances. O(features + their edges)."""
    out: dict[str, set[str]] = {}
    for f in store.find_nodes(type=FEATURE_TYPE, limit=MAX_FEATURES):
        out.setdefault(f.handle, set()).add(f.handle)
        for e in store.neighbors(f.handle, types=["UsesFeature"], direction="in"):
            out.setdefault(e.src, set()).add(f.handle)
            for a in store.neighbors(e.src, types=["HasAppearance"], direction="in"):
                out.setdefault(a.src, set()).add(f.handle)
    return out


def similar(store: GraphStore, media: Any, handle: str, k: int, *,
            on_cap: Callable[[str], None] | None = None) -> list[tuple[Node, float]]:
    """The ``k`` nodes whose appearance is closest to ``handle``'s, as (node, cosine distance),
    nearest first, ties by handle. Candidates are nodes of the same kind (DeepFeatures for a
    DeepFeature, Images for an Image, otherwise nodes with appearances), leaving out those
    with exactly the query's features (``mug`` and ``mug.n.04`` share their renders).
    ``[]`` when the node has no features; KeyError when there is no such node. ``on_cap``
    is told when only the first MAX_FEATURES DeepFeatures were compared."""
    node = store.get_nodes([handle]).get(handle)
    if node is None:
        raise KeyError(handle)
    mine = feature_handles(store, node)
    query = appearance(store, media, mine)
    if query is None or k <= 0:
        return []
    by_owner = owners(store)
    if on_cap is not None and sum(1 for h in by_owner if h in by_owner[h]) >= MAX_FEATURES:
        on_cap(f"similar compared the first {MAX_FEATURES} DeepFeature nodes only")
    cands = store.get_nodes([h for h, fs in by_owner.items() if fs != mine])
    scored = []
    for h, cand in cands.items():
        if (cand.type == FEATURE_TYPE) != (node.type == FEATURE_TYPE):
            continue
        if (cand.type == "Image") != (node.type == "Image"):
            continue
        vec = appearance(store, media, by_owner[h])
        if vec is not None:
            scored.append((round(1.0 - cosine(query, vec), 6), h, cand))
    scored.sort(key=lambda t: (t[0], t[1]))
    return [(c, d) for d, _, c in scored[:k]]
