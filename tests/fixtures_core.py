"""Core fixtures: settings on a temporary data dir, an engine over it, sample feeds."""

from __future__ import annotations

import json
from collections.abc import Iterator
from itertools import pairwise
from pathlib import Path
from typing import Any

import pytest

from api.runtime import open_engine
from engine.runtime import Engine
from engine.settings import Settings

LEGACY_EXAMPLE = {
    "feedtype": "Object Affordance",
    "text": "The position of a #Standing_human while using a #shoe is distributed as "
            "#$heatmap_12.",
    "source_text": "Hallucinating Humans",
    "source_url": "http://pr.cs.cornell.edu/hallucinatinghumans/",
    "mediashow": ["True", "True"],
    "media": ["shoe_.jpg", "shoe_12_1.jpg_cr.jpg"],
    "mediatype": ["Image", "Image"],
    "keywords": ["Human", "Affordance", "Object", "shoe", "Standing"],
    "mediamap": ["#1", "#0#1#2"],
    "graphStructure": ["spatially_distributed_as: #1 ->#2", "spatially_distributed_as: #0 ->#2",
                       "can_use: #0 ->#1"],
}


def chain_feed(source: str, i: int, width: int = 3) -> dict[str, Any]:
    """A small native feed: node c{i} IsTypeOf c{i+1} ... (deterministic content)."""
    handles = [f"c{i + k}" for k in range(width)]
    return {
        "source": source,
        "source_version": "1",
        "nodes": [{"handle": h, "name": f"concept {h[1:]}", "type": "Concept"} for h in handles],
        "edges": [{"src": a, "type": "IsTypeOf", "dst": b} for a, b in pairwise(handles)],
    }


@pytest.fixture
def settings(tmp_path: Path) -> Settings:
    return Settings(data_dir=tmp_path / "data", starter_knowledge="none")


@pytest.fixture
def engine(settings: Settings) -> Iterator[Engine]:
    eng = open_engine(settings)  # as the entry points open it: with the schema checks
    yield eng
    eng.close()


@pytest.fixture
def legacy_example() -> dict[str, Any]:
    return json.loads(json.dumps(LEGACY_EXAMPLE))
