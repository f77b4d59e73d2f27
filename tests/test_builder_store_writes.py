"""The memory store's edge writes, as the builder relies on them: a batch is written whole or
not at all. ``MemoryStore.put_edges`` checks the ends with the lookups its writes make and
takes the batch's earlier writes back when an end is missing, so a refused batch must leave
every record, pair, index and count as it was: new pairs, replaced edges, a key written
twice in the batch, self-loops, in random batches."""

from __future__ import annotations

import random

import pytest

from engine.memory import MemoryStore
from engine.model import Edge, Node

TYPES = ["IsTypeOf", "HasPart", "SimilarTo"]


def state(store: MemoryStore) -> tuple:
    """Everything a reader can see of the edges, in store order."""
    out = {s: {d: dict(k) for d, k in nbrs.items()} for s, nbrs in store.out_adjacency.items()}
    inn = {d: {s: dict(k) for s, k in nbrs.items()} for d, nbrs in store.in_adjacency.items()}
    edges = [(e.key, e.to_dict()) for e in store.iter_edges()]
    return out, inn, edges, store.count_edges(), store.counts_by_type()


@pytest.mark.parametrize("seed", range(30))
def test_a_refused_batch_leaves_the_store_as_it_was(seed: int) -> None:
    rng = random.Random(seed)
    store = MemoryStore()
    handles = [f"n{i}" for i in range(8)]
    store.put_nodes([Node(h, h.upper()) for h in handles])
    store.put_edges([Edge(rng.choice(handles), rng.choice(TYPES), rng.choice(handles),
                          belief=0.1, props={"v": i}) for i in range(12)])
    before = state(store)
    batch = [Edge(rng.choice(handles), rng.choice(TYPES), rng.choice(handles), belief=0.9,
                  props={"w": i}) for i in range(rng.randint(0, 10))]
    batch += batch[: rng.randint(0, 3)]  # keys written twice in one batch
    ghost = Edge("n0", "HasPart", "ghost") if rng.random() < 0.5 else Edge("ghost", "HasPart", "n1")
    batch.insert(rng.randint(0, len(batch)), ghost)
    with pytest.raises(KeyError, match="node 'ghost' does not exist"):
        store.put_edges(batch)
    assert state(store) == before
    good = [e for e in batch if e is not ghost]
    store.put_edges(good)  # the same batch without the bad edge is written whole
    for e in good:
        assert e.key in store.get_edges([e.key])
    assert store.count_edges() == len({e.key for e in store.iter_edges()})


def test_the_first_bad_edge_is_named_with_its_missing_end() -> None:
    store = MemoryStore()
    store.put_nodes([Node("a", "A"), Node("b", "B")])
    with pytest.raises(KeyError, match=r"\('a', 'IsTypeOf', 'x'\): node 'x'"):
        store.put_edges([Edge("a", "IsTypeOf", "b"), Edge("a", "IsTypeOf", "x"),
                         Edge("y", "IsTypeOf", "b")])
    with pytest.raises(KeyError, match="node 'y'"):
        store.put_edges([Edge("y", "IsTypeOf", "x")])  # the source first, as before
    assert store.count_edges() == 0 and store.out_adjacency == {"a": {}, "b": {}}
