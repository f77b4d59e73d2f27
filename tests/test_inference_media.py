"""The media signal's numbers by hand (engine/inference/media_signal.py): the look score of a
cosine, how it combines with the context score, a feed's mean appearance per mention, the
look of a split-off part against the rest, and the decisions they change. Two-dimensional
vectors whose cosines are exact (``[1, 0]`` against ``[0.8, 0.6]``: 0.8) in a local media
store; no renders, no servers: fast enough for the mutation run of engine/inference/.

look = 0.5 + 0.5 * clip((cosine - pivot) / (1 - pivot), -1, 1); with the default pivot 0.75
a cosine of 0.8 looks 0.5 + 0.5 * 0.2 = 0.6, and a score is (1 - weight) * context + weight *
look, rounded to 6 places.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from engine.features import FeatureError
from engine.inference import InferenceBuilder, Thresholds
from engine.inference.media_signal import MediaSignal, media_signal_for
from engine.kb import KB
from engine.media import LocalMediaStore
from engine.memory import MemoryStore
from engine.model import Edge, Node
from engine.oplog import ResolveOp
from engine.settings import Settings
from ingest.publish import npz_bytes


@pytest.fixture
def media(tmp_path: Path) -> LocalMediaStore:
    return LocalMediaStore(tmp_path / "media", max_bytes=10**6)


def put(media: LocalMediaStore, vec: list[float]) -> str:
    return media.put(npz_bytes({"vector": np.array(vec)}), mime="application/x-npz").key


def pictured(store: MemoryStore, media: LocalMediaStore, handle: str, vecs: list[list[float]],
             sources: list[list[str]] | None = None) -> None:
    """``handle`` -HasAppearance-> image i -UsesFeature-> feature i (vector ``vecs[i]``)."""
    for i, vec in enumerate(vecs):
        img, feat = f"{handle}.img{i}", f"{handle}.feat{i}"
        store.put_nodes([Node(img, img, "Image"),
                         Node(feat, feat, "DeepFeature", media=[put(media, vec)])])
        src = sources[i] if sources else []
        store.put_edges([Edge(handle, "HasAppearance", img, sources=src),
                         Edge(img, "UsesFeature", feat, sources=src)])


def test_bad_settings_of_the_signal_are_refused(media):
    for bad in ({"weight": 1.01}, {"weight": -0.01}, {"pivot": 1.0}, {"pivot": -0.01}):
        with pytest.raises(ValueError, match="MediaSignal needs 0 <= weight <= 1 and 0 <= pivot"):
            MediaSignal(media, **bad)
    with pytest.raises(ValueError, match="^MediaSignal needs a media store or open_media$"):
        MediaSignal()
    MediaSignal(media, weight=0.0, pivot=0.0)  # both ends that are allowed
    MediaSignal(media, weight=1.0)
    opened = []
    lazy = MediaSignal(open_media=lambda: opened.append(1) or media)
    assert opened == [] and lazy.media is media and lazy.media is media and opened == [1]


def test_the_look_of_a_cosine(media):
    store = MemoryStore()
    store.put_nodes([Node("mug", "Mug"), Node("bare", "Bare")])
    pictured(store, media, "mug", [[1.0, 0.0]])
    sig = MediaSignal(media)
    mug, bare = store.get_nodes(["mug", "bare"]).values()
    assert sig.look(store, np.array([0.8, 0.6]), mug) == pytest.approx(0.6)
    assert sig.look(store, np.array([1.0, 0.0]), mug) == 1.0  # the same picture
    assert sig.look(store, np.array([0.0, 1.0]), mug) == 0.0  # clipped at -1
    assert sig.look(store, np.array([0.6, 0.8]), mug) == pytest.approx(0.2)  # 0.5 - 0.5 * 0.6
    assert sig.look(store, np.array([1.0, 0.0]), bare) is None  # no appearance: no look
    # pivot 0.5: a cosine of 0.8 is (0.8 - 0.5) / 0.5 = 0.6 above it
    assert MediaSignal(media, pivot=0.5).look(store, np.array([0.8, 0.6]), mug) == pytest.approx(
        0.8)


def test_a_score_is_the_weighted_mean_of_context_and_look(media):
    assert MediaSignal(media).combine(0.3, None) == 0.3  # no look: the context alone
    assert MediaSignal(media).combine(0.3, 0.6) == 0.6  # weight 1: the look alone
    assert MediaSignal(media, weight=0.25).combine(0.4, 0.8) == 0.5  # 0.3 + 0.2
    assert MediaSignal(media, weight=0.5).combine(1 / 3, 0.6) == 0.466667  # six places


def test_a_feeds_mentions_look_like_the_mean_of_their_images(media):
    sig = MediaSignal(media)
    a, b, z = put(media, [1.0, 0.0]), put(media, [0.0, 2.0]), put(media, [0.0, 0.0])
    body = {"nodes": [
        {"name": "cup"},  # no ref: edges name it by its name
        {"ref": "x", "name": "exact", "handle": "x"},
        {"handle": "i1", "name": "image one", "type": "Image"},
        {"handle": "i2", "name": "image two", "type": "Image"},
        {"handle": "i3", "name": "image three", "type": "Image"},
        {"handle": "f1", "name": "feature one", "type": "DeepFeature", "media": [{"key": a}]},
        {"handle": "f2", "name": "feature two", "type": "DeepFeature", "media": [b]},
        {"handle": "f0", "name": "feature zero", "type": "DeepFeature", "media": [z]},
        {"handle": "t1", "name": "thing", "type": "Thing", "media": [a]},
    ], "edges": [
        {"src": "i2", "type": "UsesFeature", "dst": "t1"},  # not a DeepFeature, listed first
        {"src": "x", "type": "HasAppearance", "dst": "i1"},  # an exact spec: not a mention
        {"src": "nowhere", "type": "HasAppearance", "dst": "i1"},  # no such spec
        {"src": "cup", "type": "HasAppearance", "dst": "i1"},
        {"src": "cup", "type": "HasAppearance", "dst": "i2"},
        {"src": "cup", "type": "HasAppearance", "dst": "i3"},
        {"src": "i1", "type": "UsesFeature", "dst": "f1"},
        {"src": "i2", "type": "UsesFeature", "dst": "f2"},
        {"src": "i3", "type": "UsesFeature", "dst": "f0"},  # a zero vector says nothing
        {"src": "i3", "type": "SimilarTo", "dst": "f1"},
    ]}
    looks = sig.looks(body)
    assert list(looks) == ["cup"]
    # the unit vectors [1, 0] and [0, 1]: their mean, made unit again
    assert looks["cup"] == pytest.approx(np.array([1.0, 1.0]) / np.sqrt(2))
    assert sig.looks({"nodes": [{"ref": "c", "name": "cup"}], "edges": []}) == {}
    assert sig.looks({"edges": []}) == {}
    # features that name no vector (no media, a media entry without a key) add nothing
    body["nodes"] += [{"handle": "f3", "name": "no media", "type": "DeepFeature"},
                      {"handle": "f4", "name": "no key", "type": "DeepFeature",
                       "media": [{"uri": "elsewhere.npz"}]}]
    body["edges"] += [{"src": "i3", "type": "UsesFeature", "dst": "f3"},
                      {"src": "i3", "type": "UsesFeature", "dst": "f4"}]
    assert sig.looks(body)["cup"] == pytest.approx(looks["cup"])


def test_a_feature_whose_vector_is_missing_is_named_by_its_handle(media):
    body = {"nodes": [{"ref": "c", "name": "cup"},
                      {"ref": "img", "handle": "image.h", "name": "i", "type": "Image"},
                      {"ref": "feat", "handle": "feature.h", "name": "f", "type": "DeepFeature",
                       "media": [{"key": "0" * 64}]}],
            "edges": [{"src": "c", "type": "HasAppearance", "dst": "img"},
                      {"src": "img", "type": "UsesFeature", "dst": "feat"}]}
    with pytest.raises(FeatureError, match="the vector of feature.h "):
        MediaSignal(media).looks(body)


def test_a_part_looks_like_the_rest_of_its_node_by_the_images_only_it_asserts(media):
    store = MemoryStore()
    store.put_nodes([Node("cup", "Cup")])
    # images 0 and 1 the rest's (d1; one of them also d2), image 2 only the part's (d2)
    pictured(store, media, "cup", [[1.0, 0.0], [1.0, 0.0], [0.8, 0.6]],
             sources=[["d1"], ["d1", "d2"], ["d2"]])
    # the part's image is similar to another feature: not its own, not counted
    store.put_nodes([Node("other.feat", "f", "DeepFeature", media=[put(media, [0.0, 1.0])])])
    store.put_edges([Edge("cup.img2", "SimilarTo", "other.feat", sources=["d2"])])
    # and the node is similar to an image with features: not an appearance of its own
    store.put_nodes([Node("x.img", "x", "Image")])
    store.put_edges([Edge("cup", "SimilarTo", "x.img", sources=["d2"]),
                     Edge("x.img", "UsesFeature", "other.feat", sources=["d2"])])
    sig = MediaSignal(media)
    cup = store.get_nodes(["cup"])["cup"]
    assert sig.split_look(store, cup, frozenset({"d2"})) == pytest.approx(0.6)
    assert sig.split_look(store, cup, frozenset({"d1", "d2"})) is None  # no rest left
    assert sig.split_look(store, cup, frozenset({"d3"})) is None  # no part
    store.put_edges([Edge("cup", "HasAppearance", "cup.img0", sources=[])])
    assert sig.split_look(store, cup, frozenset()) is None  # asserted by none: the rest's


def test_the_engines_signal_follows_the_setting(tmp_path):
    assert media_signal_for(Settings(data_dir=tmp_path, inference_media=False)) is None
    sig = media_signal_for(Settings(data_dir=tmp_path, inference_media=True))
    assert isinstance(sig, MediaSignal) and (sig.weight, sig.pivot) == (1.0, 0.75)
    # the settings' media store, opened when first needed
    assert isinstance(sig.media, LocalMediaStore) and sig.media.root == tmp_path / "media"


# -- decisions --------------------------------------------------------------------------------
@pytest.fixture
def make(tmp_path: Path, media) -> Iterator:
    kbs: list[KB] = []

    def _make(store: MemoryStore, **kw: Any) -> InferenceBuilder:
        kbs.append(KB(tmp_path / f"kb{len(kbs)}.sqlite"))
        th = {k: kw.pop(k) for k in list(kw) if k in Thresholds.__dataclass_fields__}
        return InferenceBuilder(kbs[-1], store, wordnet_dir=tmp_path / "no-wordnet",
                                thresholds=Thresholds(**th), media_signal=MediaSignal(media, **kw))

    yield _make
    for kb in kbs:
        kb.close()


def two_cups(media) -> MemoryStore:
    store = MemoryStore()
    store.put_nodes([Node("cup", "Cup", mentions=[["d1", "cup", ["coffee"]]]),
                     Node("cup.concept", "Cup", mentions=[["d2", "cup", ["trophy"]]]),
                     Node("coffee", "Coffee")])
    pictured(store, media, "cup", [[1.0, 0.0]])
    return store


def test_a_mention_joins_the_node_it_looks_like(make, media):
    store = two_cups(media)
    b = make(store, weight=0.5)
    cands = b.candidates("cup", "Concept")
    # cup's profile is {coffee, cup.img0} (its image is a neighbour): context 1 / 3; with the
    # same picture (look 1) 0.5 / 3 + 0.5 = 0.666667; cup.concept has no look: its context 0
    assert b.decide("Cup", ["coffee", "milk"], cands, look=np.array([1.0, 0.0])) == (
        "cup", "context and appearance", 0.666667, [["cup", 0.666667], ["cup.concept", 0.0]])
    # a cosine of 0.8 looks 0.6: 0.466667, below 0.5; the appearance was seen: a new node
    assert b.decide("Cup", ["coffee", "milk"], cands, look=np.array([0.8, 0.6])) == (
        None, "new: neither its context nor its appearance matches a node of that name",
        0.466667, [["cup", 0.466667], ["cup.concept", 0.0]])
    # no look given: the context alone, 1 / 3 (coffee is a node: the context is known)
    assert b.decide("Cup", ["coffee", "milk"], cands) == (
        None, "new: its context matches no node of that name", 0.333333,
        [["cup", 0.333333], ["cup.concept", 0.0]])


def test_a_part_that_looks_like_the_rest_of_its_node_is_not_split_off(make, media):
    store = MemoryStore()
    store.put_nodes([Node("cup", "Cup", sources=["d1", "d2"],
                          mentions=[["d1", "cup", ["coffee", "saucer"]],
                                    ["d2", "cup", ["trophy", "gold"]]]),
                     Node("gold", "Gold")])
    pictured(store, media, "cup", [[1.0, 0.0], [0.8, 0.6]], sources=[["d1"], ["d2"]])
    for weight, vec, split in ((1.0, [0.8, 0.6], False), (1.0, [0.0, 1.0], True),
                               (0.0, [0.8, 0.6], True)):
        # the part d2 (its context unlike the rest's) looks 0.6 like the rest with d2's
        # image [0.8, 0.6]: it stays when the look counts (weight 1), not when it does not
        s = MemoryStore()
        s.put_nodes(store.iter_nodes())
        s.put_edges(list(store.iter_edges()))
        s.put_nodes([Node("cup.feat1", "f", "DeepFeature", media=[put(media, vec)])])
        b = make(s, weight=weight)
        ops: list = []
        doc = b.kb.get(b.kb.submit("feed", {"source": "t", "nodes": []}, source="t").id)
        b._check_split(doc, "cup", ops)
        assert [op.kind for op in ops] == (["split"] if split else []), (weight, vec)


def test_a_feeds_images_decide_which_node_its_mention_joins(make, media):
    store = two_cups(media)
    pictured(store, media, "cup.concept", [[0.0, 1.0]])
    b = make(store, weight=1.0)
    key = put(media, [0.0, 1.0])
    feed = {"source": "t", "nodes": [
        {"ref": "c", "name": "Cup", "type": "Concept"},
        {"handle": "new.img", "name": "new.img", "type": "Image"},
        {"handle": "new.feat", "name": "new.feat", "type": "DeepFeature",
         "media": [{"key": key, "mime": "application/x-npz"}]}],
        "edges": [{"src": "c", "type": "HasAppearance", "dst": "new.img"},
                  {"src": "new.img", "type": "UsesFeature", "dst": "new.feat"}]}
    doc = b.kb.submit("feed", feed, source="t").id
    assert b.run().applied == 1
    # no context words; the image is cup.concept's picture (look 1) and unlike cup's (0)
    resolve = [op for _, _, ops in b.kb.ops(doc) for op in ops if isinstance(op, ResolveOp)]
    assert [(op.handle, op.reason, op.score) for op in resolve] == [
        ("cup.concept", "context and appearance", 1.0)]
