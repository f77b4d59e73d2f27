"""Appearance as one more context signal of the resolver (issue 14, item 3).

Why: names are ambiguous (``cup`` the mug, ``cup`` the trophy) and a feed's words may say
too little to tell; its images say more. When a name-only mention comes with images whose
DeepFeature vectors are in the feed (``mention -HasAppearance-> Image -UsesFeature->
DeepFeature``, the vector in the media store by content key) and a candidate node has an
appearance (engine/features.py), the resolver scores the candidate by

    (1 - weight) * context overlap + weight * look,
    look = 0.5 + 0.5 * clip((cosine - pivot) / (1 - pivot), -1, 1)

so images that look alike (cosine above ``pivot``) raise the score and unlike ones lower it:
at ``pivot`` the look is 0.5, the resolve threshold. A candidate without an appearance keeps
its context score. ``weight`` and ``pivot`` are chosen on training folds of
bench/media_merge_eval.py (never on its test fold); the defaults are what two of that run's
three folds chose (weight 1.0, pivot 0.75; the third chose 0.75, 0.65).
Deterministic: vectors are content-addressed, so a rebuild decides the same.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from engine import features
from engine.model import Node
from engine.store import GraphStore

if TYPE_CHECKING:
    from engine.settings import Settings

__all__ = ["MediaSignal", "media_signal_for"]


class MediaSignal:
    """Scores candidates by how much their appearance looks like a mention's images."""

    def __init__(self, media: Any = None, *, weight: float = 1.0, pivot: float = 0.75,
                 open_media: Callable[[], Any] | None = None) -> None:
        if not 0.0 <= weight <= 1.0 or not 0.0 <= pivot < 1.0:
            raise ValueError(f"MediaSignal needs 0 <= weight <= 1 and 0 <= pivot < 1, got "
                             f"weight={weight}, pivot={pivot}")
        if media is None and open_media is None:
            raise ValueError("MediaSignal needs a media store or open_media")
        self._media = media
        self._open = open_media
        self.weight = weight
        self.pivot = pivot

    @property
    def media(self) -> Any:
        """The media store, opened on first use (an engine that never sees an image with
        features never opens it)."""
        if self._media is None and self._open is not None:
            self._media = self._open()
        return self._media

    def looks(self, body: Mapping[str, Any]) -> dict[str, np.ndarray]:
        """Each name-only spec's ref -> the unit mean vector of the features of the images
        the feed links it to (only refs that have some)."""
        specs = {s.get("ref") or s.get("handle") or s.get("name"): s for s in body.get("nodes", [])}
        uses: dict[str, list[str]] = {}
        for e in body.get("edges", []):
            if e["type"] == "UsesFeature":
                uses.setdefault(e["src"], []).append(e["dst"])
        out: dict[str, list[np.ndarray]] = {}
        for e in body.get("edges", []):
            if e["type"] != "HasAppearance":
                continue
            spec = specs.get(e["src"])
            if spec is None or spec.get("handle"):
                continue
            for f in uses.get(e["dst"], []):
                fs = specs.get(f)
                if fs is None or fs.get("type") != features.FEATURE_TYPE:
                    continue
                node = Node(handle=fs.get("handle") or f, name=fs.get("name") or f,
                            type=features.FEATURE_TYPE,
                            media=[m if isinstance(m, str) else m.get("key", "")
                                   for m in fs.get("media", [])])
                vec = features.load_vector(self.media, node)
                if vec is not None and vec.any():
                    out.setdefault(e["src"], []).append(vec / np.linalg.norm(vec))
        return {ref: _unit_mean(vs) for ref, vs in out.items()}

    def look(self, store: GraphStore, vec: np.ndarray, node: Node) -> float | None:
        """The look score in [0, 1] of ``node`` for a mention of appearance ``vec``; None when
        the node has no appearance."""
        app = features.appearance(store, self.media, features.feature_handles(store, node))
        if app is None:
            return None
        return self._score(features.cosine(vec, app))

    def split_look(self, store: GraphStore, node: Node, docs: frozenset[str]) -> float | None:
        """The look score of the part of ``node`` that ``docs`` assert (the images only they
        link to it) against the rest's images; None unless both sides have an appearance.
        Lets the split check keep a part that looks like the rest."""
        part: set[str] = set()
        rest: set[str] = set()
        for e in store.neighbors(node.handle, types=["HasAppearance"]):
            fs = {x.dst for x in store.neighbors(e.dst, types=["UsesFeature"])}
            (part if e.sources and set(e.sources) <= docs else rest).update(fs)
        a = features.appearance(store, self.media, part) if part else None
        b = features.appearance(store, self.media, rest) if rest else None
        if a is None or b is None:
            return None
        return self._score(features.cosine(a, b))

    def _score(self, cos: float) -> float:
        return 0.5 + 0.5 * float(np.clip((cos - self.pivot) / (1.0 - self.pivot), -1.0, 1.0))

    def combine(self, context: float, look: float | None) -> float:
        """The candidate's score from its context overlap and its look (if it has one)."""
        if look is None:
            return context
        return round((1.0 - self.weight) * context + self.weight * look, 6)


def media_signal_for(settings: Settings) -> MediaSignal | None:
    """The signal an engine's builders use: on the settings' media store, or None when
    ``inference_media`` is off."""
    if not settings.inference_media:
        return None
    from engine.media import open_media  # engine.media imports boto3 for S3 stores

    return MediaSignal(open_media=lambda: open_media(settings))


def _unit_mean(vecs: list[np.ndarray]) -> np.ndarray:
    m = np.mean(vecs, axis=0)
    return m / np.linalg.norm(m)
