"""Category lists as sources (issue 14, item 2): ImageNet by WordNet offset, COCO by name."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from api.runtime import open_engine
from engine.inference.explain import explain
from engine.settings import Settings
from ingest.categories import (
    COCO_TRUST,
    IMAGENET_TRUST,
    CategoryError,
    coco_categories,
    coco_feed,
    imagenet_classes,
    imagenet_feed,
    ingest_categories,
)
from ingest.parser import submit_feeds
from ingest.wordnet import WordNet, wordnet_feeds


def test_lists_are_read_from_the_installed_packages() -> None:
    classes = imagenet_classes()
    assert len(classes) == 1000 and classes[504] == ("n03063599", "coffee mug")
    cats = coco_categories()
    assert len(cats) == 80 and cats[0] == (1, "person") and cats[-1] == (90, "toothbrush")
    assert (47, "cup") in cats


def test_imagenet_joins_by_offset() -> None:
    wn = WordNet()
    feed = imagenet_feed(wn, wnids=["n03063599", "n07930864"])
    by = {n["handle"]: n for n in feed["nodes"]}
    # n + the offset: the node of the synset at that offset of data.noun
    assert by["coffee_mug.n.01"]["props"]["imagenet_index"] == 504
    assert wn.lookup("coffee_mug.n.01") == "n03063599"
    assert by["cup.n.06"]["props"]["imagenet_wnid"] == "n07930864"
    with pytest.raises(CategoryError, match="not ImageNet-1k wnids: n99999999"):
        imagenet_feed(wn, wnids=["n99999999"])


def test_bad_inputs_change_nothing(tmp_path: Path) -> None:
    engine = open_engine(Settings(data_dir=tmp_path / "d", starter_knowledge="none"))
    try:
        before = engine.kb.counts()
        with pytest.raises(CategoryError, match="unknown category list 'openimages'"):
            ingest_categories(engine.kb, "openimages")
        with pytest.raises(CategoryError, match="not COCO categories: cupp"):
            ingest_categories(engine.kb, "coco", only=["cupp"])
        with pytest.raises(CategoryError, match="WordNet 3.0 not found"):
            ingest_categories(engine.kb, "imagenet", wordnet_dir=tmp_path)
        assert engine.kb.counts() == before and engine.kb.trust() == {}
    finally:
        engine.close()
    with pytest.raises(CategoryError, match="has no _COCO_CATEGORIES"):
        (tmp_path / "m.py").write_text("X = 1\n")
        coco_feed(meta_file=tmp_path / "m.py")


def test_slice_joins_wordnet_nodes_with_trust_and_explained_merges(tmp_path: Path) -> None:
    """A WordNet slice around mugs and cups, then ImageNet's coffee mug and cup and COCO's cup:
    ImageNet's classes land on the synsets of their offsets (one node, two sources), COCO's
    name-only 'cup' joins one of the existing cup nodes and explain says why."""
    engine = open_engine(Settings(data_dir=tmp_path / "d", starter_knowledge="none"))
    try:
        submit_feeds(engine.kb, wordnet_feeds(seeds=["coffee_mug.n.01", "cup.n.01",
                                                     "cup.n.06"], limit=40))
        engine.drain()
        cups_before = {n.handle for n in engine.store.iter_nodes() if n.name == "cup"}
        ingest_categories(engine.kb, "imagenet", only=["n03063599", "n07930864"])
        sub = ingest_categories(engine.kb, "coco", only=["cup", "bowl", "spoon"])
        engine.drain()
        assert engine.kb.trust() == {"imagenet": IMAGENET_TRUST, "coco": COCO_TRUST}
        [mug] = engine.store.get_nodes(["coffee_mug.n.01"]).values()
        assert mug.props["offset"] == "03063599" and mug.props["imagenet_wnid"] == "n03063599"
        assert sorted(engine.kb.sources_of(list(mug.sources)).values()) == ["imagenet",
                                                                           "wordnet"]
        cups = [n for n in engine.store.iter_nodes() if n.name == "cup"]
        assert {n.handle for n in cups} == cups_before  # joined, no new cup node
        [coco_cup] = [n for n in cups if "coco_id" in n.props]
        assert coco_cup.handle == "cup.n.01" and coco_cup.props["coco_id"] == 47
        why = explain(engine.builder, coco_cup.handle)
        assert why is not None and any(m["source"] == "coco" for m in why["mentions"])
        assert any(h["doc"] == sub.id for h in why["history"])
        members = engine.store.neighbors("category_list:coco-2017", types=["HasPart"])
        assert {e.dst for e in members} >= {coco_cup.handle}
        again = ingest_categories(engine.kb, "coco", only=["cup", "bowl", "spoon"])
        assert not again.created  # content-addressed: the same list is the same document
    finally:
        engine.close()


def test_cli_ingest_imagenet_and_coco(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from api.cli import app

    data = ["--data-dir", str(tmp_path / "data")]
    runner = CliRunner()
    for what in ("imagenet", "coco"):
        ok = runner.invoke(app, [*data, "ingest", what, "--limit", "5"], catch_exceptions=False)
        assert ok.exit_code == 0, ok.output
        assert "1 feed(s) in the KB, 1 new" in ok.output
    stats = json.loads(runner.invoke(app, [*data, "stats", "--json"]).stdout)
    assert stats["nodes_by_type"]["CategoryList"] == 2
    assert stats["nodes_by_source"]["imagenet"] == 6 and stats["nodes_by_source"]["coco"] == 6
