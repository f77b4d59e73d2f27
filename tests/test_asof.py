"""As-of graphs (engine/asof.py): a past graph equals a data dir rebuilt from the KB up to
that position (a property test over random document sequences); snapshots bound the replay;
bad as-of values are refused with what to write."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given
from hypothesis import settings as hsettings
from hypothesis import strategies as st

from engine.asof import AsOfError, PastGraphs, parse_as_of, resolve, trust_at
from engine.kb import KB
from engine.runtime import Engine
from engine.settings import Settings
from engine.store import graph_signature

HANDLES = [f"h{i}" for i in range(6)]
NAMES = ["cup", "mug", "plant", "bank"]
TYPES = ["IsTypeOf", "HasPart", "CanUse"]
SOURCES = ["lab", "crawler", "robot"]


@st.composite
def feed_doc(draw: Any) -> tuple[str, dict[str, Any], str]:
    source = draw(st.sampled_from(SOURCES))
    handles = draw(st.lists(st.sampled_from(HANDLES), min_size=2, max_size=4, unique=True))
    nodes: list[dict[str, Any]] = [{"handle": h, "name": f"thing {h}", "type": "Concept"}
                                   for h in handles]
    refs = list(handles)
    if draw(st.booleans()):  # a name-only spec: resolved by the inference (merge or not)
        nodes.append({"ref": "named", "name": draw(st.sampled_from(NAMES)), "type": "Concept"})
        refs.append("named")
    pairs = draw(st.lists(st.tuples(st.sampled_from(refs), st.sampled_from(TYPES),
                                    st.sampled_from(refs)), min_size=1, max_size=4))
    edges = [{"src": a, "type": t, "dst": b} for a, t, b in pairs if a != b]
    props = {"n": draw(st.integers(0, 3))}
    nodes[0]["props"] = props
    return "feed", {"source": source, "nodes": nodes, "edges": edges}, source


@st.composite
def other_doc(draw: Any) -> tuple[str, dict[str, Any], str]:
    kind = draw(st.sampled_from(["feedback", "trust", "delete_edge", "delete_node"]))
    nonce = str(draw(st.integers(0, 10**6)))
    if kind == "feedback":
        verdict = draw(st.sampled_from(["approve", "disapprove", "success", "failure"]))
        return "feedback", {"target": {"handle": draw(st.sampled_from(HANDLES))},
                            "verdict": verdict, "user": "u", "nonce": nonce}, "u"
    if kind == "trust":
        body = {"source": draw(st.sampled_from(SOURCES)),
                "trust": draw(st.sampled_from([0.1, 0.5, 0.9])), "user": "admin",
                "nonce": nonce}
        return "trust", body, "admin"
    if kind == "delete_edge":
        a, b = draw(st.sampled_from(HANDLES)), draw(st.sampled_from(HANDLES))
        edge = {"src": a, "type": draw(st.sampled_from(TYPES)), "dst": b}
        return "edit", {"op": "delete_edge", "edge": edge, "user": "u", "nonce": nonce}, "u"
    node = {"handle": draw(st.sampled_from(HANDLES))}
    return "edit", {"op": "delete_node", "node": node, "user": "u", "nonce": nonce}, "u"


documents = st.lists(st.one_of(feed_doc(), feed_doc(), other_doc()), min_size=1, max_size=10)


def _settings(root: Path) -> Settings:
    return Settings(data_dir=root, starter_knowledge="none")


def _live(root: Path, docs: list[tuple[str, dict[str, Any], str]], drain_every: int) -> Engine:
    eng = Engine(_settings(root))
    for i, (kind, body, source) in enumerate(docs):
        eng.kb.submit(kind, body, source=source, received_at=1_000.0 + i)
        if (i + 1) % drain_every == 0:
            eng.drain()
    eng.drain()
    return eng


def rebuilt_up_to(kb: KB, position: int, root: Path) -> Engine:
    """A fresh data dir whose KB holds the documents applied up to ``position``, drained:
    the reference an as-of graph must equal."""
    eng = Engine(_settings(root))
    for doc in kb.applied(0):
        if (doc.applied_order or 0) > position:
            break
        eng.kb.submit(doc.kind, doc.body, source=doc.source, meta=doc.meta,
                      received_at=doc.received_at)
    eng.drain()
    return eng


@hsettings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(docs=documents, drain_every=st.integers(1, 4), every=st.integers(1, 3),
       data=st.data())
def test_as_of_equals_a_data_dir_rebuilt_from_the_kb_up_to_that_position(docs, drain_every,
                                                                            every, data):
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        live = _live(root / "live", docs, drain_every)
        try:
            last = live.kb.last_applied_order()
            past = PastGraphs(live.kb, root / "live" / "asof", every=every, cache_size=2)
            # the data dir's own snapshot (at the last drain) as a starting point too
            recent = PastGraphs(live.kb, root / "recent", every=every, cache_size=0,
                                live_snapshot=live.snapshot_path)
            positions = data.draw(st.lists(st.integers(0, last), min_size=1, max_size=3))
            for p in [*positions, last]:
                ref = rebuilt_up_to(live.kb, p, root / f"ref{p}")
                try:
                    want = graph_signature(ref.store)
                    assert graph_signature(past.graph(p)) == want, p
                    assert graph_signature(recent.graph(p)) == want, p
                finally:
                    ref.close()
            assert graph_signature(past.graph(last)) == graph_signature(live.store)
            # a fresh PastGraphs starts from the snapshots the first one wrote
            again = PastGraphs(live.kb, root / "live" / "asof", every=every, cache_size=0)
            for p in positions:
                assert graph_signature(again.graph(p)) == graph_signature(past.graph(p))
                assert again.stats["replayed"] <= every * again.stats["built"]
        finally:
            live.close()


def _chain(eng: Engine, n: int) -> None:
    for i in range(n):
        body = {"source": "lab", "nodes": [{"handle": f"c{i}", "name": f"c {i}"},
                                           {"handle": f"c{i + 1}", "name": f"c {i + 1}"}],
                "edges": [{"src": f"c{i}", "type": "IsTypeOf", "dst": f"c{i + 1}"}]}
        eng.kb.submit("feed", body, source="lab", received_at=1_000.0 + i)
        eng.drain()


def test_replay_is_bounded_by_the_snapshot_interval_and_cached(engine: Engine) -> None:
    _chain(engine, 30)
    past = PastGraphs(engine.kb, engine.data_dir / "asof", every=10, cache_size=2)
    assert past.prepare() == 3 and past.snapshots() == [10, 20, 30]
    assert past.stats["replayed"] == 30 and past.prepare() == 0
    past.stats["replayed"] = 0
    past.graph(27)
    assert past.stats["replayed"] == 7  # from the snapshot at 20
    past.graph(27)
    assert past.stats["hits"] == 1 and past.stats["built"] == 1
    past.graph(9)
    past.graph(30)
    assert past.stats["replayed"] == 7 + 9 + 0
    assert engine.store.count_edges() == 30 and past.graph(30).count_edges() == 30
    assert past.graph(0).count_nodes() == 0
    with pytest.raises(AsOfError, match="positions run from 0 to 30"):
        past.graph(31)


def test_a_stale_snapshot_is_ignored_and_removed(engine: Engine, tmp_path: Path) -> None:
    _chain(engine, 4)
    past = PastGraphs(engine.kb, tmp_path / "asof", every=2)
    past.prepare()
    other = Engine(_settings(tmp_path / "other"))
    try:
        _chain(other, 1)
        body = {"source": "x", "nodes": [{"handle": "zz", "name": "zz"}], "edges": []}
        other.kb.submit("feed", body, source="x")
        other.drain()
        foreign = PastGraphs(other.kb, tmp_path / "asof", every=2)  # snapshots of another KB
        assert foreign.graph(2).get_nodes(["zz"])  # not the other KB's c-chain at 2
        again = PastGraphs(other.kb, tmp_path / "asof", every=2)  # rewritten for this KB
        assert again.graph(2).get_nodes(["zz"]) and again.stats["replayed"] == 0
    finally:
        other.close()


def test_time_maps_to_the_last_document_applied_by_then(engine: Engine) -> None:
    _chain(engine, 3)
    kb = engine.kb
    t2 = kb.applied_at(2)
    assert t2 is not None
    assert resolve(kb, 2).position == 2 and resolve(kb, "2").time == t2
    from datetime import UTC, datetime

    iso = datetime.fromtimestamp(t2, UTC).isoformat()
    got = resolve(kb, iso)
    assert got.position == 2 and got.to_dict()["requested"] == iso
    assert resolve(kb, "1970-01-01T00:00Z").position == 0
    assert resolve(kb, "2999-01-01T00:00:00+01:00").position == 3
    assert got.to_dict()["time"].endswith("Z")


@pytest.mark.parametrize("bad,message", [
    ("yesterday", "not an integer KB position such as 1234, or an ISO 8601 time"),
    (-1, "negative"), (True, "not an integer"), (2.5, "not an integer"),
    ("2026-13-01", "ISO 8601"), ("2" * 10_000, "10000 characters long"),
])
def test_bad_as_of_values_say_what_to_write(bad: Any, message: str) -> None:
    with pytest.raises(AsOfError, match=message):
        parse_as_of(bad)


def test_a_position_past_the_end_is_refused(engine: Engine) -> None:
    _chain(engine, 2)
    with pytest.raises(AsOfError, match="past the KB's last position 2: ask for 2 or less"):
        resolve(engine.kb, 3)


def test_trust_in_force_at_a_position_and_replays_never_write_the_kb(engine: Engine) -> None:
    _chain(engine, 1)
    for i, t in enumerate((0.2, 0.9)):
        engine.kb.submit("trust", {"source": "lab", "trust": t, "user": "a", "nonce": str(i)},
                         source="a")
        engine.drain()
    engine.kb.set_trust("legacy", 0.4)  # set outside any document: in force all along
    assert trust_at(engine.kb, 1) == {"legacy": 0.4}
    assert trust_at(engine.kb, 2) == {"legacy": 0.4, "lab": 0.2}
    past = PastGraphs(engine.kb, engine.data_dir / "asof", every=100)
    old = past.graph(2).get_nodes(["c0"])["c0"].belief
    assert engine.kb.trust()["lab"] == 0.9  # the replay of the 0.2 document wrote nothing
    assert old == pytest.approx(0.2) and engine.store.get_nodes(["c0"])["c0"].belief == \
        pytest.approx(0.9)


def test_recent_positions_start_from_the_data_dirs_own_snapshot(engine: Engine) -> None:
    _chain(engine, 30)  # each drain ends with the graph snapshot: it is at position 30
    for i in range(30, 35):
        body = {"source": "lab", "nodes": [{"handle": f"c{i}", "name": f"c {i}"},
                                           {"handle": f"c{i + 1}", "name": f"c {i + 1}"}],
                "edges": [{"src": f"c{i}", "type": "IsTypeOf", "dst": f"c{i + 1}"}]}
        engine.kb.submit("feed", body, source="lab", received_at=2_000.0 + i)
        engine.drain(snapshot_when_idle=False)
    past = PastGraphs(engine.kb, engine.data_dir / "asof", every=1000,
                      live_snapshot=engine.snapshot_path)
    assert graph_signature(past.graph(33)) == graph_signature(
        PastGraphs(engine.kb, engine.data_dir / "other", every=1000).graph(33))
    assert past.stats["from_live"] == 1 and past.stats["replayed"] == 3
    past.graph(12)  # before the live snapshot: from the start (its position is remembered)
    assert past.stats["from_live"] == 1 and past.stats["replayed"] == 3 + 12


def test_the_live_builder_leaves_interval_snapshots_so_no_past_position_is_far(
        tmp_path: Path) -> None:
    """The first question about an old stretch replays at most one interval: the builder
    kept a snapshot every ``asof_snapshot_every`` positions as it applied them (one drain of
    a long queue included), and each equals the data dir rebuilt up to its position."""
    eng = Engine(Settings(data_dir=tmp_path / "live", starter_knowledge="none",
                          asof_snapshot_every=5))
    try:
        for i in range(23):  # queued, then applied in one drain
            body = {"source": "lab", "nodes": [{"handle": f"c{i}", "name": f"c {i}"},
                                               {"handle": f"c{i + 1}", "name": f"c {i + 1}"}],
                    "edges": [{"src": f"c{i}", "type": "IsTypeOf", "dst": f"c{i + 1}"}]}
            eng.kb.submit("feed", body, source="lab", received_at=1_000.0 + i)
        eng.drain()
        past = PastGraphs(eng.kb, eng.data_dir / "asof", every=5, cache_size=0)
        assert past.snapshots() == [5, 10, 15, 20]
        for p in (4, 9, 19, 23):
            ref = rebuilt_up_to(eng.kb, p, tmp_path / f"ref{p}")
            try:
                past.stats["replayed"] = 0
                assert graph_signature(past.graph(p)) == graph_signature(ref.store), p
                assert past.stats["replayed"] == p % 5, p
            finally:
                ref.close()
        assert past.stats["snapshots_written"] == 0  # all were the builder's
    finally:
        eng.close()
