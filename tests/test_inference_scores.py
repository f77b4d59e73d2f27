"""The resolver's numbers, worked out by hand on tiny graphs: the overlap coefficient, context
keys, node profiles, the resolve decision and its tie-breaks, the sense components of a
node's mentions, new handles, and what a split moves. No WordNet (names compare by their
name keys), no servers: fast enough for the mutation run of engine/inference/.

The overlap of two contexts is |a & b| / (min(|a|, |b|) + 1) (docs/inference.md), rounded to
6 places: two shared keys of a 2-key context against a bigger one give 2 / 3 = 0.666667.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from engine.inference import InferenceBuilder, Thresholds, merge_nodes, split_node
from engine.inference.context import MAX_CONTEXT, MAX_NEIGHBORS, keys_of, overlap, profile
from engine.inference.morphy import Morphy
from engine.inference.operations import UndoConflict, free_handle, undo_record
from engine.kb import KB
from engine.memory import MemoryStore
from engine.model import Edge, Node


@pytest.fixture
def plain(tmp_path: Path) -> Morphy:
    """A lemmatizer without WordNet files: a name's key is its lemma (``Cup`` -> ``cup``)."""
    return Morphy(tmp_path / "no-wordnet")


def builder(tmp_path: Path, store: MemoryStore, **thresholds: float) -> InferenceBuilder:
    return InferenceBuilder(KB(tmp_path / "kb.sqlite"), store,
                            wordnet_dir=tmp_path / "no-wordnet",
                            thresholds=Thresholds(**thresholds))


@pytest.fixture
def make(tmp_path: Path) -> Iterator:
    made: list[InferenceBuilder] = []

    def _make(store: MemoryStore, **thresholds: float) -> InferenceBuilder:
        made.append(builder(tmp_path, store, **thresholds))
        return made[-1]

    yield _make
    for b in made:
        b.kb.close()


def cup(handle: str, *contexts: list[str], type_: str = "Concept") -> Node:
    """A node named Cup with one mention per context (documents m0, m1, ... of ``handle``)."""
    return Node(handle, "Cup", type_, mentions=[[f"{handle}#{i}", "cup", list(c)]
                                               for i, c in enumerate(contexts)],
                sources=[f"{handle}#{i}" for i in range(len(contexts))])


# -- overlap ----------------------------------------------------------------------------------
def test_overlap_is_the_smoothed_overlap_coefficient():
    assert overlap(["a", "b"], {"a", "b", "c"}) == 0.666667  # 2 / (2 + 1), six places
    assert overlap({"a", "b", "c"}, {"a", "b", "c", "d"}) == 0.75  # 3 / (3 + 1)
    assert overlap(["a", "a"], {"a"}) == 0.5  # a list counts its distinct keys: 1 / (1 + 1)
    assert overlap(["a", "x"], {"b", "y"}) == 0.0


def test_overlap_ignores_the_keys_it_is_told_to_on_both_sides():
    # without 'x': {a, b} against {a, y} -> 1 / (2 + 1)
    assert overlap(["a", "b", "x"], {"a", "x", "y"}, ignore={"x"}) == 0.333333
    assert overlap(["a", "b", "x"], {"a", "x", "y"}) == 0.5  # with it: 2 / (3 + 1)
    # b is only ignored keys: nothing is left to agree with
    assert overlap(["a"], {"x"}, ignore={"x"}) == 0.0


def test_an_empty_context_overlaps_nothing():
    assert overlap([], {"a"}) == 0.0
    assert overlap(["a"], set()) == 0.0


# -- context keys and profiles ----------------------------------------------------------------
def test_keys_of_are_distinct_name_keys_in_first_seen_order(plain):
    assert keys_of(plain, ["Saucer", "coffee", "", "saucer", "Cup", "table"],
                   exclude="cup") == ["saucer", "coffee", "table"]
    assert keys_of(plain, ["  ", "Coffee"]) == ["coffee"]  # a blank name has no key
    assert keys_of(plain, ["", "a"]) == ["a"]  # an empty name is skipped, not the end


def test_keys_of_keeps_at_most_max_context_keys(plain):
    names = [f"thing {i}" for i in range(MAX_CONTEXT + 6)]
    got = keys_of(plain, names)
    assert got == [f"thing_{i}" for i in range(MAX_CONTEXT)]


def test_a_profile_is_mention_keys_and_neighbour_names_both_ways(plain):
    store = MemoryStore()
    store.put_nodes([
        Node("cup", "Cup", mentions=[["d1", "cup", ["coffee", "cup"]], ["d2", "cup", ["tea"]]]),
        Node("table", "Table"), Node("human", "Human"), Node("cup.2", "Cup"),
        Node("shelf", "Shelf"),
    ])
    store.put_edges([Edge("cup", "IsOn", "table", sources=["d1"]),
                     Edge("human", "CanUse", "cup", sources=["d2"]),
                     Edge("cup", "SimilarTo", "cup.2", sources=["d1"]),  # its own name: not
                     Edge("shelf", "Has", "cup", sources=[])])  # asserted by no document
    node = store.get_nodes(["cup"])["cup"]
    assert profile(store, plain, node) == {"coffee", "tea", "table", "human", "shelf"}
    # the rest of the node without d2: d2's mention and the edge only d2 asserts go
    assert profile(store, plain, node, skip_docs=frozenset({"d2"})) == {
        "coffee", "table", "shelf"}
    # an edge asserted by d1 and d3 stays when only d1 is left out
    store.put_edges([Edge("cup", "IsOn", "table", sources=["d1", "d3"])])
    assert profile(store, plain, node, skip_docs=frozenset({"d1"})) == {
        "tea", "table", "human", "shelf"}


def test_a_profile_reads_at_most_max_neighbors(plain):
    store = MemoryStore()
    hub = Node("hub", "Hub")
    store.put_nodes([hub, *(Node(f"n{i:03d}", f"n{i:03d}") for i in range(MAX_NEIGHBORS + 1))])
    store.put_edges([Edge("hub", "Has", f"n{i:03d}") for i in range(MAX_NEIGHBORS + 1)])
    assert len(profile(store, plain, hub)) == MAX_NEIGHBORS


# -- the resolve decision ---------------------------------------------------------------------
def test_no_candidate_means_a_new_node(tmp_path, make):
    b = make(MemoryStore())
    assert b.decide("Cups", ["coffee"], []) == (None, "new: no node is named 'cups'", 0.0, [])


def test_the_best_overlap_wins_and_is_shown_with_the_others(make):
    store = MemoryStore()
    store.put_nodes([cup("cup", ["coffee", "saucer"]), cup("cup.concept", ["table", "kitchen"])])
    b = make(store)
    cands = b.candidates("cup", "Concept")
    assert [n.handle for n in cands] == ["cup", "cup.concept"]
    # ctx {coffee, saucer, espresso} against {coffee, saucer}: 2 / 3; against the other: 0
    assert b.decide("Cup", ["coffee", "saucer", "espresso"], cands) == (
        "cup", "context", 0.666667, [["cup", 0.666667], ["cup.concept", 0.0]])
    assert b.decide("Cup", ["table", "kitchen", "fork"], cands[::-1]) == (
        "cup.concept", "context", 0.666667, [["cup.concept", 0.666667], ["cup", 0.0]])


def test_a_score_at_the_threshold_resolves_and_below_it_does_not(make):
    store = MemoryStore()
    store.put_nodes([cup("cup", ["coffee"]), Node("saucer", "Saucer")])
    b = make(store)
    cands = b.candidates("cup", "Concept")
    # {coffee, saucer} against {coffee}: 1 / (1 + 1) = 0.5, the resolve threshold
    assert b.decide("Cup", ["coffee", "saucer"], cands)[:3] == ("cup", "context", 0.5)
    strict = make(store, resolve=0.500001)
    # saucer is a node of the graph: the context is known, and matches too little
    assert strict.decide("Cup", ["coffee", "saucer"], cands) == (
        None, "new: its context matches no node of that name", 0.5, [["cup", 0.5]])


def test_ties_go_to_the_node_with_more_mentions_then_the_lower_handle(make):
    store = MemoryStore()
    store.put_nodes([cup("cup", ["coffee"]), cup("cup.concept", ["coffee"], ["coffee"]),
                     cup("cup.concept.2", ["coffee"], ["coffee"])])
    b = make(store)
    cands = b.candidates("cup", "Concept")
    got = b.decide("Cup", ["coffee", "saucer"], cands)
    # every profile is {coffee}: shared by all, so it says nothing; all score 0 ...
    assert got[2:] == (0.0, [["cup.concept", 0.0], ["cup.concept.2", 0.0], ["cup", 0.0]])
    # ... and coffee, saucer are no nodes: the context is unknown, the name decides, and the
    # node with the most mentions (then the lower handle) takes the mention
    assert got[:2] == ("cup.concept", "name: none of its context is in the graph yet")
    store.put_nodes([Node("coffee", "Coffee")])
    assert make(store).decide("Cup", ["coffee", "saucer"], cands)[:2] == (
        None, "new: its context matches no node of that name")


def test_keys_in_two_candidates_profiles_do_not_discriminate(make):
    store = MemoryStore()
    store.put_nodes([cup("cup", ["coffee", "saucer"]), cup("cup.concept", ["saucer", "trophy"])])
    b = make(store)
    cands = b.candidates("cup", "Concept")
    # saucer is in both profiles: left out, {coffee, saucer} vs {coffee} -> 1 / (1 + 1)
    assert b.decide("Cup", ["coffee", "saucer"], cands) == (
        "cup", "context", 0.5, [["cup", 0.5], ["cup.concept", 0.0]])
    # one candidate alone: nothing is shared, {coffee, saucer} vs {saucer, trophy}: 1 / 3,
    # too little; no context key is a node, so the name decides (the score shown stays)
    assert b.decide("Cup", ["coffee", "saucer"], cands[1:]) == (
        "cup.concept", "name: none of its context is in the graph yet", 0.0,
        [["cup.concept", 0.333333]])


def test_a_key_is_shared_when_any_two_profiles_have_it(make):
    store = MemoryStore()
    store.put_nodes([cup("cup", ["coffee", "gold"]), cup("cup.concept", ["tea"]),
                     cup("cup.concept.2", ["gold", "tea", "prize"])])
    b = make(store)
    cands = b.candidates("cup", "Concept")
    # gold (first and third) and tea (second and third) are shared: ctx {coffee, gold, tea}
    # is {coffee} against cup's {coffee} -> 0.5; the others have nothing left of it
    assert b.decide("Cup", ["coffee", "gold", "tea"], cands)[3] == [
        ["cup", 0.5], ["cup.concept", 0.0], ["cup.concept.2", 0.0]]
    # gold in the first two only (not the last): still shared; {coffee, prize} is left of
    # the context, {coffee} of cup and {prize} of cup.concept.2: 1 / 2 each
    store = MemoryStore()
    store.put_nodes([cup("cup", ["coffee", "gold"]), cup("cup.concept", ["gold", "tea"]),
                     cup("cup.concept.2", ["prize"])])
    b = make(store)
    assert b.decide("Cup", ["coffee", "gold", "prize"], b.candidates("cup", "Concept"))[3] == [
        ["cup", 0.5], ["cup.concept.2", 0.5], ["cup.concept", 0.0]]


def test_at_most_five_candidates_are_shown(make):
    store = MemoryStore()
    store.put_nodes([cup(f"cup.{i}", [f"k{i}"]) for i in range(7)])
    b = make(store)
    cands = b.candidates("cup", "Concept")
    assert len(cands) == 7
    assert [h for h, _ in b.decide("Cup", ["k6"], cands)[3]] == [
        "cup.6", "cup.0", "cup.1", "cup.2", "cup.3"]


# -- the senses of a node's mentions -----------------------------------------------------------
def test_components_link_mentions_whose_contexts_overlap_enough(make):
    b = make(MemoryStore(), link=0.5)
    ms = [["d0", "r", ["a"]], ["d1", "r", ["x"]], ["d2", "r", ["a", "b"]],
          ["d3", "r", ["b"]], ["d4", "r", ["y"]]]
    # 0-2: 1 / 2 = 0.5 (at the threshold: linked); 2-3: 0.5; 1 and 4 stand alone
    assert b.components(ms) == [[0, 2, 3], [1], [4]]
    assert make(MemoryStore(), link=0.500001).components(ms) == [[0], [1], [2], [3], [4]]


def test_components_join_through_a_chain_in_any_order(make):
    b = make(MemoryStore(), link=0.5)
    ms = [["d0", "r", ["a"]], ["d1", "r", ["b"]], ["d2", "r", ["a", "b"]]]
    assert b.components(ms) == [[0, 1, 2]]  # 0-2 and 1-2, not 0-1
    ms = [["d0", "r", ["a"]], ["d1", "r", ["a"]], ["d2", "r", ["q"]]]
    assert b.components(ms) == [[0, 1], [2]]  # neighbours in the list


# -- new handles ---------------------------------------------------------------------------
def test_free_handle_takes_key_then_key_type_then_a_number():
    store = MemoryStore()
    assert free_handle(store, "Coffee Cup", "Concept") == "coffee_cup"
    store.put_nodes([Node("coffee_cup", "Coffee Cup")])
    assert free_handle(store, "Coffee Cup", "Concept") == "coffee_cup.concept"
    store.put_nodes([Node("coffee_cup.concept", "Coffee Cup")])
    assert free_handle(store, "Coffee Cup", "Concept") == "coffee_cup.concept.2"
    store.put_nodes([Node("coffee_cup.concept.2", "Coffee Cup")])
    assert free_handle(store, "Coffee Cup", "Concept") == "coffee_cup.concept.3"
    store.put_nodes([Node("coffee_cup.concept.3", "Coffee Cup")])
    assert free_handle(store, "Coffee Cup", "Concept") == "coffee_cup.concept.4"
    # handles this feed has taken already count as taken
    assert free_handle(store, "Coffee Cup", "Concept",
                       taken={"coffee_cup.concept.4", "coffee_cup.concept.5"}
                       ) == "coffee_cup.concept.6"
    assert free_handle(MemoryStore(), "Cup", "Concept", taken={"cup"}) == "cup.concept"


# -- what a split moves ------------------------------------------------------------------------
def test_a_split_moves_the_parts_mentions_sources_and_majority_edges():
    store = MemoryStore()
    store.put_nodes([
        Node("cup", "Cup", "Object", props={"colour": "blue"}, sources=["d1", "d2", "d3"],
             mentions=[["d1", "cup", ["coffee"]], ["d2", "cup", ["trophy"]],
                       ["d3", "cup", ["tea"]]], created_at=1.0, approvals=2),
        Node("gold", "Gold"), Node("table", "Table"), Node("winner", "Winner"),
    ])
    store.put_edges([
        Edge("cup", "MadeOf", "gold", sources=["d2"], updated_at=2.0),  # only the part: moves
        Edge("winner", "Has", "cup", sources=["d2"]),  # the same, as an in-edge
        Edge("cup", "IsOn", "table", sources=["d1", "d2"]),  # one each: stays
    ])
    beliefs = {}

    def belief(item):
        key = item.handle if isinstance(item, Node) else item.key
        beliefs[key] = len(item.sources) / 10
        return beliefs[key]

    rec = split_node(store, "cup", frozenset({"d2"}), at=7.0, belief=belief,
                     new_handle="cup.object")
    got = store.get_nodes(["cup", "cup.object"])
    part, rest = got["cup.object"], got["cup"]
    assert (part.name, part.type, part.props) == ("Cup", "Object", {"colour": "blue"})
    assert part.mentions == [["d2", "cup", ["trophy"]]] and part.sources == ["d2"]
    assert (part.created_at, part.updated_at, part.belief) == (7.0, 7.0, 0.1)
    assert (part.approvals, rest.approvals) == (0, 2)  # feedback stays with the node
    assert rest.mentions == [["d1", "cup", ["coffee"]], ["d3", "cup", ["tea"]]]
    assert rest.sources == ["d1", "d3"]
    assert (rest.created_at, rest.updated_at, rest.belief) == (1.0, 7.0, 0.2)
    assert {e.key for e in store.iter_edges()} == {
        ("cup.object", "MadeOf", "gold"), ("winner", "Has", "cup.object"),
        ("cup", "IsOn", "table")}
    moved = store.get_edges([("cup.object", "MadeOf", "gold")])[("cup.object", "MadeOf", "gold")]
    assert moved.updated_at == 7.0
    assert [h for h, _ in rec["before"]["nodes"]] == ["cup", "cup.object"]


def test_a_split_of_every_source_leaves_the_rest_its_sources():
    store = MemoryStore()
    store.put_nodes([Node("cup", "Cup", sources=["d1"],
                          mentions=[["d1", "cup", ["a"]], ["d1", "cup", ["b"]]])])
    split_node(store, "cup", frozenset({"d1"}), at=1.0, belief=lambda item: 0.5,
               new_handle="cup.2")
    got = store.get_nodes(["cup", "cup.2"])
    assert got["cup"].sources == ["d1"] and got["cup.2"].sources == ["d1"]
    assert got["cup"].mentions == [] and len(got["cup.2"].mentions) == 2


def test_an_undo_is_refused_when_an_edge_the_merge_touched_changed_since():
    store = MemoryStore()
    store.put_nodes([Node("mugs", "mugs"), Node("mug", "mug"), Node("table", "table")])
    store.put_edges([Edge("mugs", "HasLocation", "table", sources=["d1"])])
    rec = merge_nodes(store, "mugs", "mug", at=2.0, belief=lambda item: 0.5)
    key = ("mug", "HasLocation", "table")
    edge = store.get_edges([key])[key]
    edge.props = {"on": "top"}
    store.put_edges([edge])  # only the moved edge changed, no node
    with pytest.raises(UndoConflict, match="have changed since"):
        undo_record(store, rec)
