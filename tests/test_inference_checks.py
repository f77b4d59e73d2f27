"""The merge and split checks after a name-only feed, on hand-built graphs with every score
worked out by hand: which bridge merge is chosen and which way, which part of a node is split
off and where it goes (a node of the same name, or an attractor of another name), and what
keeps a part or a pair apart. One KB document per test, applied by the builder itself; no
WordNet (a name's key is its lemma), no servers: fast enough for the mutation run.

Scores are the overlap |a & b| / (min(|a|, |b|) + 1) of two key sets (docs/inference.md).
A node's *profile* is its mentions' context keys and its neighbours' names.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from engine.inference import InferenceBuilder, Thresholds
from engine.inference.operations import op_id
from engine.kb import KB
from engine.memory import MemoryStore
from engine.model import Edge, Node
from engine.oplog import InferenceOp, ResolveOp


class World:
    """A hand-built graph, a KB and an inference builder over them."""

    def __init__(self, tmp: Path, nodes: list[Node], edges: list[Edge] = (), **th: Any):
        self.store = MemoryStore()
        self.store.put_nodes(nodes)
        self.store.put_edges(list(edges))
        self.kb = KB(tmp / f"kb{len(list(tmp.iterdir()))}.sqlite")
        self.b = InferenceBuilder(self.kb, self.store, wordnet_dir=tmp / "no-wordnet",
                                  thresholds=Thresholds(**th))

    def feed(self, nodes: list[dict[str, Any]], edges: list[tuple[str, str, str]] = (),
             at: float = 10.0) -> tuple[str, list[Any]]:
        """Apply one feed; (its id, its ops)."""
        body = {"source": "t", "nodes": nodes,
                "edges": [{"src": a, "type": t, "dst": b} for a, t, b in edges]}
        doc = self.kb.submit("feed", body, source="t", received_at=at).id
        report = self.b.run()
        assert report.applied == 1, report.rejections
        return doc, [op for _, _, ops in self.kb.ops(doc) for op in ops]

    def node(self, handle: str) -> Node | None:
        return self.store.get_nodes([handle]).get(handle)

    def handles(self) -> set[str]:
        return {n.handle for n in self.store.iter_nodes()}


@pytest.fixture
def world(tmp_path: Path) -> Iterator:
    made: list[World] = []

    def _make(nodes: list[Node], edges: list[Edge] = (), **th: Any) -> World:
        made.append(World(tmp_path, nodes, edges, **th))
        return made[-1]

    yield _make
    for w in made:
        w.kb.close()


def named(handle: str, name: str, *contexts: list[str], sources: list[str] | None = None,
          type_: str = "Concept") -> Node:
    """A node with one mention per context, from documents ``handle#0``, ``handle#1`` ..."""
    docs = [f"{handle}#{i}" for i in range(len(contexts))]
    return Node(handle, name, type_, mentions=[[d, name.lower(), list(c)]
                                               for d, c in zip(docs, contexts, strict=True)],
                sources=docs if sources is None else sources)


def cup(handle: str, *contexts: list[str], **kw: Any) -> Node:
    return named(handle, "Cup", *contexts, **kw)


def mention(ctx: list[str], ref: str = "cup", name: str = "Cup") -> dict[str, Any]:
    return {"ref": ref, "name": name, "type": "Concept", "context": ctx}


def inferred(ops: list[Any]) -> list[InferenceOp]:
    return [op for op in ops if isinstance(op, InferenceOp)]


def brief(ops: list[Any]) -> list[tuple]:
    """The inference ops without their before-images: (kind, fields that say what and why)."""
    out = []
    for op in inferred(ops):
        i = op.info
        if op.kind == "merge":
            out.append(("merge", i["src"], i["into"], i["score"], i["reason"]))
        else:
            out.append(("split", i["node"], i["part"], i["docs"], i["scores"], i["reason"]))
    return out


# -- bridge merges ----------------------------------------------------------------------------
def test_two_nodes_of_one_name_whose_contexts_come_to_agree_are_merged(world):
    w = world([cup("cup", ["coffee", "saucer"]), cup("cup.concept", ["table", "kitchen"])])
    doc, ops = w.feed([mention(["coffee", "saucer", "table", "kitchen"])])
    # the mention scores 2 / 3 against both; a tie of one mention each goes to 'cup' ...
    assert [op for op in ops if isinstance(op, ResolveOp)] == [ResolveOp(
        "cup", "cup", "context", 0.666667, [["cup", 0.666667], ["cup.concept", 0.666667]])]
    # ... whose profile is now all four keys: {table, kitchen} agrees by 2 / 3 >= 0.6
    assert brief(ops) == [("merge", "cup.concept", "cup", 0.666667, "same name, contexts agree")]
    merge = inferred(ops)[0]
    assert merge.id == op_id(doc, ops.index(merge), "merge")
    assert w.b.op_records[merge.id] == (doc, merge)
    assert w.handles() == {"cup"}
    assert [m[0] for m in w.node("cup").mentions] == ["cup#0", doc, "cup.concept#0"]


@pytest.mark.parametrize(("bridge", "merged"), [(0.666667, True), (0.666668, False)])
def test_the_bridge_threshold_is_inclusive(world, bridge, merged):
    w = world([cup("cup", ["coffee", "saucer"]), cup("cup.concept", ["table", "kitchen"])],
              bridge=bridge)
    _, ops = w.feed([mention(["coffee", "saucer", "table", "kitchen"])])
    assert bool(brief(ops)) == merged
    assert w.handles() == ({"cup"} if merged else {"cup", "cup.concept"})


def test_a_bridge_takes_the_best_agreeing_node(world):
    w = world([cup("cup", ["coffee", "saucer"]), cup("cup.concept", ["table", "kitchen"]),
               cup("cup.concept.2", ["coffee", "table", "kitchen"])])
    _, ops = w.feed([mention(["coffee", "saucer", "table", "kitchen"])])
    # coffee, table, kitchen are in two profiles each: only saucer tells, 1 / 2 for 'cup'
    assert [op.score for op in ops if isinstance(op, ResolveOp)] == [0.5]
    # then cup's four keys against {table, kitchen}: 2 / 3; against the three: 3 / 4
    assert brief(ops) == [("merge", "cup.concept.2", "cup", 0.75, "same name, contexts agree")]
    assert w.handles() == {"cup", "cup.concept"}


def test_a_bridge_tie_goes_to_the_lower_handle(world):
    w = world([cup("cup", ["coffee", "saucer"]), cup("cup.concept", ["table", "kitchen"]),
               cup("cup.concept.2", ["table", "kitchen"])])
    _, ops = w.feed([mention(["coffee", "saucer", "table", "kitchen"])])
    assert brief(ops) == [("merge", "cup.concept", "cup", 0.666667, "same name, contexts agree")]


def test_the_node_with_fewer_mentions_goes_into_the_other(world):
    w = world([cup("cup", ["coffee", "saucer"]),
               cup("cup.concept", ["table", "kitchen"], ["table", "kitchen"], ["table"])],
              bridge=0.3)
    _, ops = w.feed([mention(["coffee", "saucer", "espresso", "table"])])
    # 2 / 3 against cup, 1 / 3 against cup.concept: the mention joins cup (2 mentions now),
    # then cup's profile agrees with cup.concept's by 1 / 3 >= 0.3: cup goes into it (3)
    assert brief(ops) == [("merge", "cup", "cup.concept", 0.333333, "same name, contexts agree")]
    assert w.handles() == {"cup.concept"} and len(w.node("cup.concept").mentions) == 5


def test_with_as_many_mentions_the_higher_handle_goes_into_the_lower(world):
    w = world([cup("cup", ["coffee", "saucer"]),
               cup("cup.concept", ["table", "kitchen"], ["table", "kitchen"])], bridge=0.3)
    _, ops = w.feed([mention(["coffee", "saucer", "espresso", "table"])])
    assert brief(ops) == [("merge", "cup.concept", "cup", 0.333333, "same name, contexts agree")]


def test_nodes_one_document_named_or_an_undo_separated_are_never_bridged(world):
    # cup.concept was also named by the document behind cup's mention: the feed said two
    same = world([cup("cup", ["coffee", "saucer"]),
                  cup("cup.concept", ["table", "kitchen"], sources=["cup.concept#0", "cup#0"])])
    _, ops = same.feed([mention(["coffee", "saucer", "table", "kitchen"])])
    assert brief(ops) == [] and same.handles() == {"cup", "cup.concept"}
    undone = world([cup("cup", ["coffee", "saucer"]), cup("cup.concept", ["table", "kitchen"])])
    undone.b.cannot_link.add(frozenset(("cup", "cup.concept")))
    _, ops = undone.feed([mention(["coffee", "saucer", "table", "kitchen"])])
    assert brief(ops) == [] and undone.handles() == {"cup", "cup.concept"}


def test_a_node_kept_apart_does_not_stand_in_the_way_of_another_bridge(world):
    # cup.concept agrees best (3 / 4) but must stay apart; cup.concept.2 agrees by 2 / 3
    nodes = [cup("cup", ["coffee", "saucer"]),
             cup("cup.concept", ["coffee", "table", "kitchen"],
                 sources=["cup.concept#0", "cup#0"]),
             cup("cup.concept.2", ["table", "kitchen"])]
    w = world(nodes)
    _, ops = w.feed([mention(["coffee", "saucer", "table", "kitchen"])])
    assert [(b[1], b[2], b[3]) for b in brief(ops)] == [("cup.concept.2", "cup", 0.666667)]
    nodes[1] = cup("cup.concept", ["coffee", "table", "kitchen"])
    w = world(nodes)
    w.b.cannot_link.add(frozenset(("cup", "cup.concept")))  # an undo separated them
    _, ops = w.feed([mention(["coffee", "saucer", "table", "kitchen"])])
    assert [(b[1], b[2], b[3]) for b in brief(ops)] == [("cup.concept.2", "cup", 0.666667)]


def test_bridges_can_be_switched_off(world):
    w = world([cup("cup", ["coffee", "saucer"]), cup("cup.concept", ["table", "kitchen"])],
              bridges=False)
    _, ops = w.feed([mention(["coffee", "saucer", "table", "kitchen"])])
    assert brief(ops) == [] and w.handles() == {"cup", "cup.concept"}
    off = world([cup("cup", ["coffee", "saucer"]), cup("cup.concept", ["table", "kitchen"])],
                checks=False)
    _, ops = off.feed([mention(["coffee", "saucer", "table", "kitchen"])])
    assert brief(ops) == [] and off.handles() == {"cup", "cup.concept"}


# -- which nodes a feed checks ------------------------------------------------------------------
def test_a_name_built_node_next_to_an_exact_one_of_the_feed_is_checked(world):
    nodes = [Node("table", "Table"), cup("cup", ["table", "kitchen", "fork"]),
             cup("cup.concept", ["table", "kitchen"])]
    w = world(nodes, [Edge("table", "Has", "cup", sources=["cup#0"])])
    # the feed names the table exactly (and a spoon by name): cup, the table's neighbour, is
    # checked: {table, kitchen, fork} against {table, kitchen}: 2 / 3
    _, ops = w.feed([{"handle": "table", "name": "Table"}, mention([], "spoon", "Spoon")])
    assert brief(ops) == [("merge", "cup.concept", "cup", 0.666667, "same name, contexts agree")]


def test_a_node_no_mention_built_is_not_bridged(world):
    nodes = [Node("table", "Table"), Node("plate", "Plate", sources=["e1"]),
             named("plate.concept", "Plate", ["table"])]
    w = world(nodes, [Edge("table", "Has", "plate", sources=["e1"])], bridge=0.5)
    # plate's profile {table} agrees with plate.concept's by 1 / 2, but plate was never
    # resolved from a mention (an exact node): no evidence that the two are one
    _, ops = w.feed([{"handle": "table", "name": "Table"}, mention([], "spoon", "Spoon")])
    assert brief(ops) == [] and {"plate", "plate.concept"} <= w.handles()


def test_at_most_neighbor_scan_neighbours_of_an_exact_node_are_checked(world):
    filler = [Node(f"a{i:02d}", f"a{i:02d}") for i in range(50)]
    nodes = [Node("table", "Table"), *filler, cup("cup", ["table", "kitchen", "fork"]),
             cup("cup.concept", ["table", "kitchen"])]
    edges = [Edge("table", "Has", n.handle) for n in filler]
    # the 51st neighbour in (type, src, dst) order: beyond the scan, not checked
    w = world(nodes, [*edges, Edge("table", "Supports", "cup", sources=["cup#0"])])
    _, ops = w.feed([{"handle": "table", "name": "Table"}, mention([], "spoon", "Spoon")])
    assert brief(ops) == []


# -- splits -------------------------------------------------------------------------------------
def trophy_cup(*extra: list[str], trophy: list[str] | None = None, **kw: Any) -> Node:
    """Cup: two coffee mentions, one from a 'trophy' document (t0), then ``extra``."""
    node = cup("cup", ["coffee", "saucer"], ["coffee", "saucer"], *extra, **kw)
    node.mentions.insert(1, ["t0", "cup", trophy or ["trophy", "gold"]])
    node.sources.insert(1, "t0")
    return node


def test_a_part_whose_context_is_known_elsewhere_and_disagrees_is_split_off(world):
    w = world([trophy_cup(), Node("gold", "Gold")])
    doc, ops = w.feed([mention(["coffee", "saucer", "milk"])])
    # {coffee, saucer, milk} against {coffee, saucer, trophy, gold}: 2 / 4, resolved
    assert [op.score for op in ops if isinstance(op, ResolveOp)] == [0.5]
    # t0's {trophy, gold} links to no other mention; gold is a node: the part is split off,
    # it overlaps the rest {coffee, saucer, milk} by 0
    assert brief(ops) == [("split", "cup", "cup.concept", ["t0"], {"rest": 0.0},
                           "mentions from 1 document(s) overlap the rest of the node by "
                           "0.0 < 0.5")]
    split = inferred(ops)[0]
    assert split.id == op_id(doc, ops.index(split), "split")
    assert w.node("cup.concept").mentions == [["t0", "cup", ["trophy", "gold"]]]
    assert [m[0] for m in w.node("cup").mentions] == ["cup#0", "cup#1", doc]
    assert [n.handle for n in w.b.candidates("cup", "Concept")] == ["cup", "cup.concept"]


@pytest.mark.parametrize(("resolve", "split"), [(0.25, False), (0.250001, True)])
def test_a_part_that_overlaps_the_rest_enough_stays(world, resolve, split):
    # t0's {trophy, gold, coffee} overlaps the rest {coffee, saucer, milk} by 1 / 4
    w = world([trophy_cup(trophy=["trophy", "gold", "coffee"]), Node("gold", "Gold")],
              link=0.5, resolve=resolve)
    _, ops = w.feed([mention(["coffee", "saucer", "milk"])])
    assert [b[4] for b in brief(ops)] == ([{"rest": 0.25}] if split else [])


def test_a_part_nothing_is_known_about_stays_and_the_next_part_is_still_checked(world):
    node = trophy_cup()
    node.mentions.insert(1, ["z0", "cup", ["zebra"]])  # zebra is no node: no evidence
    w = world([node, Node("gold", "Gold")])
    _, ops = w.feed([mention(["coffee", "saucer", "milk"])])
    assert [(b[0], b[3]) for b in brief(ops)] == [("split", ["t0"])]


def test_a_part_that_stays_does_not_end_the_check_of_the_next_part(world):
    node = cup("cup", ["coffee", "saucer", "milk"], ["coffee", "saucer", "milk"])
    node.mentions += [["p0", "cup", ["coffee", "gold"]], ["t0", "cup", ["trophy", "gold"]]]
    w = world([node, Node("gold", "Gold")], link=0.7)
    _, ops = w.feed([mention(["coffee", "saucer", "milk"])])
    # p0 overlaps the rest {coffee, saucer, milk, trophy, gold} by 2 / 3: it stays; t0
    # overlaps {coffee, saucer, milk, gold} by 1 / 3: split off
    assert [(b[0], b[3], b[4]) for b in brief(ops)] == [("split", ["t0"], {"rest": 0.333333})]


def test_the_main_sense_is_the_biggest_group_and_is_never_split(world):
    # coffee is a node too: the main group's keys are known, but it is the node itself
    w = world([trophy_cup(), Node("gold", "Gold"), Node("coffee", "Coffee")])
    _, ops = w.feed([mention(["coffee", "saucer", "milk"])])
    assert [(b[0], b[3]) for b in brief(ops)] == [("split", ["t0"])]


def test_of_equal_groups_the_first_is_the_main_one(world):
    node = cup("cup", ["coffee", "saucer"])
    node.mentions.append(["t0", "cup", ["trophy", "gold"]])
    node.sources.append("t0")
    w = world([node, Node("gold", "Gold"), Node("saucer", "Saucer")], link=0.4)
    # the feed's {coffee, trophy} joins cup (2 / 3) but links to neither mention (1 / 3 <
    # 0.4): three groups of one; the first (coffee, saucer: known, saucer is a node) is the
    # main sense and stays; t0's overlaps the rest {coffee, saucer, trophy} by 1 / 3
    _, ops = w.feed([mention(["coffee", "trophy"])])
    assert [(b[0], b[3], b[4]) for b in brief(ops)] == [("split", ["t0"], {"rest": 0.333333})]


def test_a_pinned_node_is_not_split(world):
    w = world([trophy_cup(), Node("gold", "Gold")])
    w.b.pinned.add("cup")
    _, ops = w.feed([mention(["coffee", "saucer", "milk"])])
    assert brief(ops) == [] and w.handles() == {"cup", "gold"}


def test_the_nodes_own_name_in_a_parts_context_is_no_evidence(world):
    # a mention merged in from a node of another name may name this one ('cup' here);
    # {gold, coffee} against the rest {coffee, saucer, milk}: 1 / 3 (with cup it were 1 / 4)
    w = world([trophy_cup(trophy=["cup", "gold", "coffee"]), Node("gold", "Gold")], link=0.5)
    _, ops = w.feed([mention(["coffee", "saucer", "milk"])])
    assert [b[4] for b in brief(ops)] == [{"rest": 0.333333}]


def test_a_key_is_known_elsewhere_unless_its_nodes_are_only_leaves_of_this_node(world):
    # gold is a node whose only neighbour is cup: first seen on this node, it says nothing
    leaf = world([trophy_cup(), Node("gold", "Gold")], [Edge("cup", "MadeOf", "gold")])
    _, ops = leaf.feed([mention(["coffee", "saucer", "milk"])])
    assert brief(ops) == []
    # once gold is also next to something else, it is evidence
    seen = world([trophy_cup(), Node("gold", "Gold"), Node("ring", "Ring")],
                 [Edge("cup", "MadeOf", "gold"), Edge("ring", "MadeOf", "gold")])
    _, ops = seen.feed([mention(["coffee", "saucer", "milk"])])
    assert [b[0] for b in brief(ops)] == ["split"]


def test_a_leaf_is_a_leaf_whichever_way_its_edge_points(world):
    leaf = world([trophy_cup(), Node("gold", "Gold")], [Edge("gold", "IsPartOf", "cup")])
    _, ops = leaf.feed([mention(["coffee", "saucer", "milk"])])
    assert brief(ops) == []


def test_a_key_is_looked_up_in_its_first_five_nodes_and_their_first_four_edges(world):
    # five nodes named Gold, each a leaf of cup, and a sixth that is not: not looked at
    golds = [Node("gold" if i == 0 else f"gold.{i}", "Gold") for i in range(6)]
    edges = [Edge("cup", "MadeOf", g.handle) for g in golds[:5]]
    w = world([trophy_cup(), *golds, Node("ring", "Ring")],
              [*edges, Edge("ring", "MadeOf", "gold.5")])
    _, ops = w.feed([mention(["coffee", "saucer", "milk"])])
    assert brief(ops) == []
    # gold has four edges to cup (read) and a fifth to the ring (not read): still a leaf
    many = [Edge("gold", t, "cup") for t in ("HasPart", "IsPartOf", "MadeOf", "SimilarTo")]
    w = world([trophy_cup(), Node("gold", "Gold"), Node("ring", "Ring")],
              [*many, Edge("gold", "Touches", "ring")])
    _, ops = w.feed([mention(["coffee", "saucer", "milk"])])
    assert brief(ops) == []


# -- where a split-off part goes ------------------------------------------------------------------
def test_a_part_joins_the_node_of_its_name_whose_context_matches(world):
    w = world([trophy_cup(), Node("gold", "Gold"), cup("cup.2", ["trophy", "gold", "prize"])])
    _, ops = w.feed([mention(["coffee", "saucer", "milk"])])
    # the part {trophy, gold} against cup.2's {trophy, gold, prize}: 2 / 3
    assert brief(ops) == [
        ("split", "cup", "cup.concept", ["t0"], {"rest": 0.0, "cup.2": 0.666667},
         "mentions from 1 document(s) overlap the rest of the node by 0.0 < 0.5"),
        ("merge", "cup.concept", "cup.2", 0.666667, "same name, matching context")]
    assert w.handles() == {"cup", "cup.2", "gold"}
    assert ["t0", "cup", ["trophy", "gold"]] in w.node("cup.2").mentions


@pytest.mark.parametrize(("resolve", "home"), [(0.5, True), (0.500001, False)])
def test_a_same_name_home_must_match_as_well_as_a_mention_would(world, resolve, home):
    # {trophy, gold} against cup.2's {gold}: 1 / 2; the feed's mention scores 2 / 3
    w = world([trophy_cup(), Node("gold", "Gold"), cup("cup.2", ["gold"])], resolve=resolve)
    _, ops = w.feed([mention(["coffee", "saucer", "milk"])])
    assert [b[0] for b in brief(ops)] == (["split", "merge"] if home else ["split"])


def test_the_best_same_name_home_wins_ties_by_handle(world):
    w = world([trophy_cup(), Node("gold", "Gold"), cup("cup.2", ["trophy", "gold", "prize"]),
               cup("cup.3", ["trophy", "gold"]), cup("cup.4", ["trophy", "gold"])])
    _, ops = w.feed([mention(["coffee", "saucer", "milk"])])
    # 2 / 3 for cup.2 (trophy, gold of three), 2 / 3 for cup.3 and cup.4 too: cup.2 first
    assert [(b[1], b[2]) for b in brief(ops) if b[0] == "merge"] == [("cup.concept", "cup.2")]
    w = world([trophy_cup(), Node("gold", "Gold"), cup("cup.3", ["gold"]),
               cup("cup.4", ["trophy", "gold"])])
    _, ops = w.feed([mention(["coffee", "saucer", "milk"])])
    # cup.3: {gold} 1 / 2 = 0.5, enough; cup.4: 2 / 3, better
    assert [(b[1], b[2], b[3]) for b in brief(ops) if b[0] == "merge"] == [
        ("cup.concept", "cup.4", 0.666667)]


def test_a_home_the_part_must_stay_apart_from_is_passed_over(world):
    # cup.2 was named by t0 too (one document, two nodes): not the part's home
    w = world([trophy_cup(), Node("gold", "Gold"),
               cup("cup.2", ["trophy", "gold", "prize"], sources=["cup.2#0", "t0"])])
    _, ops = w.feed([mention(["coffee", "saucer", "milk"])])
    assert [b[0] for b in brief(ops)] == ["split"]
    # an undo separated cup and cup.2: the part of cup does not go there either
    w = world([trophy_cup(), Node("gold", "Gold"), cup("cup.2", ["trophy", "gold", "prize"])])
    w.b.cannot_link.add(frozenset(("cup", "cup.2")))
    _, ops = w.feed([mention(["coffee", "saucer", "milk"])])
    assert [b[0] for b in brief(ops)] == ["split"]


def attractor_world(world, *, ctx: list[str], more: list[Node] = (),
                    more_edges: list[Edge] = (), **th: Any) -> World:
    """Cup's t0 part asserts cup-MadeOf-gold and winner-Has-cup; Trophy has both too."""
    nodes = [trophy_cup(trophy=ctx), Node("gold", "Gold"), Node("winner", "Winner"),
             Node("trophy", "Trophy"), *more]
    edges = [Edge("cup", "MadeOf", "gold", sources=["t0"]),
             Edge("winner", "Has", "cup", sources=["t0"]),
             Edge("trophy", "MadeOf", "gold", sources=["x"]),
             Edge("winner", "Has", "trophy", sources=["x"]), *more_edges]
    return world(nodes, edges, **th)


def test_a_part_joins_a_node_of_another_name_that_shares_its_neighbours(world):
    # the rest's own edge to the shelf (cup#0), which Trophy shares, is not the part's
    w = attractor_world(world, ctx=["gold", "winner"], more=[Node("shelf", "Shelf")],
                        more_edges=[Edge("cup", "HasLocation", "shelf", sources=["cup#0"]),
                                    Edge("trophy", "HasLocation", "shelf", sources=["x"])])
    _, ops = w.feed([mention(["coffee", "saucer", "milk"])])
    # Trophy shares gold and winner with the part (2 >= max(2, 2 / 2)); the part's
    # {gold, winner} against Trophy's profile {gold, winner, shelf}: 2 / 3 >= 0.5
    assert brief(ops) == [
        ("split", "cup", "cup.concept", ["t0"], {"rest": 0.0, "trophy": 0.666667},
         "mentions from 1 document(s) overlap the rest of the node by 0.0 < 0.5"),
        ("merge", "cup.concept", "trophy", 0.666667, "shares 2 neighbor(s) of the part")]
    assert {e.key for e in w.store.iter_edges()} == {
        ("trophy", "MadeOf", "gold"), ("winner", "Has", "trophy"),
        ("cup", "HasLocation", "shelf"), ("trophy", "HasLocation", "shelf")}
    assert w.store.get_edges([("trophy", "MadeOf", "gold")])[
        ("trophy", "MadeOf", "gold")].sources == ["x", "t0"]


@pytest.mark.parametrize(("attract", "home"), [(0.666667, True), (0.666668, False)])
def test_the_attract_threshold_is_inclusive(world, attract, home):
    w = attractor_world(world, ctx=["gold", "winner"], attract=attract)
    _, ops = w.feed([mention(["coffee", "saucer", "milk"])])
    assert [b[0] for b in brief(ops)] == (["split", "merge"] if home else ["split"])


def test_an_attractor_needs_two_shared_neighbours_and_a_matching_context(world):
    # Trophy shares only gold: one neighbour is not enough, however well the context matches
    w = attractor_world(world, ctx=["gold", "winner"], more=[Node("medal", "Medal")])
    w.store.delete_edges([("winner", "Has", "trophy")])
    w.store.put_edges([Edge("medal", "Has", "trophy", sources=["x"])])
    _, ops = w.feed([mention(["coffee", "saucer", "milk"])])
    assert [b[0] for b in brief(ops)] == ["split"]
    # both neighbours shared, but the part's {gold, zebra} against {gold, winner}: 1 / 3
    w = attractor_world(world, ctx=["gold", "zebra"])
    _, ops = w.feed([mention(["coffee", "saucer", "milk"])])
    assert [b[0] for b in brief(ops)] == ["split"]


def test_an_attractor_shares_half_the_parts_neighbours(world):
    # the part has 6 neighbours: Trophy shares 2 of them (< 6 / 2) and is not enough ...
    extra = [Node(f"n{i}", f"N{i}") for i in range(4)]
    extra_edges = [Edge("cup", "Has", f"n{i}", sources=["t0"]) for i in range(4)]
    w = attractor_world(world, ctx=["gold", "winner", "n0"], more=extra, more_edges=extra_edges)
    _, ops = w.feed([mention(["coffee", "saucer", "milk"])])
    assert [b[0] for b in brief(ops)] == ["split"]
    # ... Prize shares 3 (gold, winner, n0): {gold, winner, n0} against its own: 3 / 4
    prize = [Node("prize", "Prize"), Edge("prize", "MadeOf", "gold", sources=["x"]),
             Edge("winner", "Has", "prize", sources=["x"]),
             Edge("prize", "Has", "n0", sources=["x"])]
    w = attractor_world(world, ctx=["gold", "winner", "n0"], more=[*extra, prize[0]],
                        more_edges=[*extra_edges, *prize[1:]])
    _, ops = w.feed([mention(["coffee", "saucer", "milk"])])
    assert [(b[0], b[2], b[3]) for b in brief(ops) if b[0] == "merge"] == [
        ("merge", "prize", 0.75)]


def test_attractors_are_ranked_by_shared_neighbours_and_at_most_twenty_are_scored(world):
    # 20 nodes (a00 ... a19) share gold only; Trophy shares gold and winner: ranked first
    decoys = [Node(f"a{i:02d}", f"A{i:02d}") for i in range(20)]
    w = attractor_world(world, ctx=["gold", "winner"], more=decoys,
                        more_edges=[Edge(d.handle, "MadeOf", "gold", sources=["x"])
                                    for d in decoys])
    _, ops = w.feed([mention(["coffee", "saucer", "milk"])])
    assert [(b[0], b[2]) for b in brief(ops) if b[0] == "merge"] == [("merge", "trophy")]


def test_only_neighbor_scan_neighbours_of_a_parts_neighbour_are_read(world):
    # gold has 50 neighbours by HasPart before Trophy's MadeOf: Trophy shares winner only
    filler = [Node(f"f{i:02d}", f"F{i:02d}") for i in range(50)]
    w = attractor_world(world, ctx=["gold", "winner"], more=filler,
                        more_edges=[Edge("gold", "HasPart", f.handle) for f in filler])
    _, ops = w.feed([mention(["coffee", "saucer", "milk"])])
    assert [b[0] for b in brief(ops)] == ["split"]


def test_an_attractor_of_another_type_or_kept_apart_is_passed_over(world):
    # Medal (an Object, ranked before Trophy by handle) shares both neighbours too: a
    # Concept's part does not join it, and the next one is still scored
    w = attractor_world(world, ctx=["gold", "winner"], more=[Node("medal", "Medal", "Object")],
                        more_edges=[Edge("medal", "MadeOf", "gold", sources=["y"]),
                                    Edge("winner", "Has", "medal", sources=["y"])])
    _, ops = w.feed([mention(["coffee", "saucer", "milk"])])
    assert [(b[0], b[2]) for b in brief(ops)] == [("split", "cup.concept"),
                                                  ("merge", "trophy")]
    # Trophy named by t0 as well: the feed said they are two
    apart = attractor_world(world, ctx=["gold", "winner"])
    apart.store.put_nodes([Node("trophy", "Trophy", sources=["t0"])])
    _, ops = apart.feed([mention(["coffee", "saucer", "milk"])])
    assert [b[0] for b in brief(ops)] == ["split"]
    # an undo separated cup and Trophy
    undone = attractor_world(world, ctx=["gold", "winner"])
    undone.b.cannot_link.add(frozenset(("cup", "trophy")))
    _, ops = undone.feed([mention(["coffee", "saucer", "milk"])])
    assert [b[0] for b in brief(ops)] == ["split"]


def test_a_merge_an_undo_forbade_is_not_made_again_by_a_new_part_of_that_handle(world):
    # the part gets the handle cup.concept, whose merge into Trophy an undo reversed: the
    # candidate filter looks at cup, so the merge itself checks the pair once more
    w = attractor_world(world, ctx=["gold", "winner"])
    w.b.cannot_link.add(frozenset(("cup.concept", "trophy")))
    _, ops = w.feed([mention(["coffee", "saucer", "milk"])])
    assert [b[0] for b in brief(ops)] == ["split"] and "cup.concept" in w.handles()
