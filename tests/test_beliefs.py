"""Beliefs pinned to numbers worked out by hand from docs/beliefs.md (never recomputed with the
product's own functions): noisy-or of distinct sources, the Beta posterior of strength 2,
feedback counts, the distinct-source rule, trust changes, and replay after a rebuild.

Each expected figure is written as the arithmetic that gives it, next to its value."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from engine.belief import noisy_or, posterior
from engine.runtime import Engine
from engine.settings import Settings
from engine.store import graph_signature
from ingest.parser import submit_feeds

EGG_FRAGILE = ("egg", "HasAttribute", "fragile")


def near(value: float) -> Any:
    """Beliefs are rounded to 12 digits (docs/beliefs.md): compare to that precision."""
    return pytest.approx(value, abs=1e-12)


@pytest.fixture
def engine(tmp_path: Path) -> Iterator[Engine]:
    eng = Engine(Settings(data_dir=tmp_path / "data", starter_knowledge="none"))
    yield eng
    eng.close()


def assert_edge(engine: Engine, source: str, key: tuple[str, str, str] = EGG_FRAGILE) -> None:
    """Submit a one-edge feed from ``source`` asserting ``key`` and apply it."""
    src, type_, dst = key
    submit_feeds(engine.kb, [{"source": source, "nodes": [{"handle": src}, {"handle": dst}],
                              "edges": [{"src": src, "type": type_, "dst": dst}],
                              "props": {"n": len(engine.kb.list_documents(limit=10**6))}}])
    engine.drain()


def submit(engine: Engine, kind: str, body: dict[str, Any], source: str = "admin") -> None:
    doc_id = engine.kb.submit(kind, body, source=source).id
    engine.drain()
    doc = engine.kb.get(doc_id)
    assert doc is not None and doc.status == "applied", doc and doc.reason


def vote(engine: Engine, verdict: str, n: int, key: tuple[str, str, str] = EGG_FRAGILE) -> None:
    target = {"src": key[0], "type": key[1], "dst": key[2]}
    submit(engine, "feedback", {"target": target, "verdict": verdict, "user": "u",
                                "nonce": f"{verdict}-{n}"}, source="user:u")


def edge_belief(engine: Engine, key: tuple[str, str, str] = EGG_FRAGILE) -> float:
    return engine.store.get_edges([key])[key].belief


# -- the formulas, on numbers from the docs --------------------------------------------------
def test_noisy_or_of_distinct_sources():
    assert noisy_or([0.6]) == near(0.6)
    assert noisy_or([0.6, 0.6]) == near(0.84)  # 1 - 0.4 * 0.4
    assert noisy_or([0.6, 0.6, 0.6]) == near(0.936)  # 1 - 0.4 ** 3
    assert noisy_or([0.6, 0.1]) == near(0.64)  # 1 - 0.4 * 0.9
    assert noisy_or([]) == 0.0  # nobody asserts it: no evidence
    assert noisy_or([1.0, 0.2]) == 1.0  # a fully trusted source settles it


def test_posterior_is_the_beta_mean_of_prior_strength_two():
    assert posterior(0.6) == near(0.6)  # (2 * 0.6) / 2: no feedback, the prior
    assert posterior(0.84, 1, 0) == near(0.893333333333)  # (0.84 * 2 + 1) / 3
    assert posterior(0.6, 1, 0) == near(0.733333333333)  # (1.2 + 1) / 3
    assert posterior(0.6, 0, 1) == near(0.4)  # 1.2 / 3
    assert posterior(0.6, 0, 2) == near(0.3)  # 1.2 / 4
    assert posterior(0.84, 2, 1) == near(0.736)  # (1.68 + 2) / 5
    assert posterior(0.64, 2, 1) == near(0.656)  # (1.28 + 2) / 5
    assert posterior(0.0, 0, 3) == 0.0 and posterior(1.0, 3, 0) == 1.0


def test_beliefs_are_rounded_to_twelve_digits():
    got = posterior(0.84, 1, 0)  # 2.68 / 3 = 0.89333...
    assert got == 0.893333333333 and got == round(got, 12)


# -- through the KB and the builder -----------------------------------------------------------
def test_one_source_then_two_sources_then_feedback(engine):
    assert_edge(engine, "alpha")
    assert edge_belief(engine) == near(0.6)  # one source at the default trust 0.6
    assert_edge(engine, "beta")
    assert edge_belief(engine) == near(0.84)  # two distinct sources: 1 - 0.4 * 0.4
    vote(engine, "approve", 1)
    assert edge_belief(engine) == near(0.893333333333)  # (0.84 * 2 + 1) / 3


def test_disapprovals_move_the_belief_down_once_each(engine):
    assert_edge(engine, "alpha")
    vote(engine, "disapprove", 1)
    assert edge_belief(engine) == near(0.4)  # 1.2 / 3
    vote(engine, "disapprove", 2)
    assert edge_belief(engine) == near(0.3)  # 1.2 / 4
    edge = engine.store.get_edges([EGG_FRAGILE])[EGG_FRAGILE]
    assert (edge.approvals, edge.disapprovals) == (0, 2)


def test_robot_success_and_failure_count_like_votes(engine):
    assert_edge(engine, "alpha")
    assert_edge(engine, "beta")
    vote(engine, "success", 1)
    vote(engine, "approve", 2)
    vote(engine, "failure", 3)
    edge = engine.store.get_edges([EGG_FRAGILE])[EGG_FRAGILE]
    assert (edge.approvals, edge.disapprovals) == (2, 1)
    assert edge.belief == near(0.736)  # (0.84 * 2 + 2) / (2 + 3)


def test_a_source_repeating_itself_counts_once(engine):
    """The distinct-source rule: trust is combined per source, not per document."""
    assert_edge(engine, "alpha")
    assert_edge(engine, "alpha")  # a second feed of the same source (another document)
    edge = engine.store.get_edges([EGG_FRAGILE])[EGG_FRAGILE]
    assert len(edge.sources) == 2  # both documents are recorded as evidence ...
    assert edge.belief == near(0.6)  # ... but alpha is one witness: not 1 - 0.4 * 0.4
    assert_edge(engine, "beta")
    assert edge_belief(engine) == near(0.84)  # alpha + beta, not 0.936 (three documents)


def test_node_beliefs_follow_the_same_rule(engine):
    assert_edge(engine, "alpha")
    assert_edge(engine, "alpha")
    assert engine.store.get_nodes(["egg"])["egg"].belief == near(0.6)
    assert_edge(engine, "beta")
    assert_edge(engine, "gamma")
    assert engine.store.get_nodes(["egg"])["egg"].belief == near(0.936)  # 1 - 0.4 ** 3
    submit(engine, "feedback", {"target": {"handle": "egg"}, "verdict": "disapprove",
                                "user": "u", "nonce": "1"}, source="user:u")
    assert engine.store.get_nodes(["egg"])["egg"].belief == near(0.624)  # 1.872 / 3


def test_trust_change_recomputes_with_the_new_table(engine):
    assert_edge(engine, "alpha")
    assert_edge(engine, "beta")
    vote(engine, "approve", 1)
    vote(engine, "approve", 2)
    vote(engine, "disapprove", 3)
    assert edge_belief(engine) == near(0.736)  # (1.68 + 2) / 5
    submit(engine, "trust", {"source": "beta", "trust": 0.1, "user": "admin", "nonce": "1"})
    assert edge_belief(engine) == near(0.656)  # prior 1 - 0.4 * 0.9 = 0.64; (1.28 + 2) / 5
    submit(engine, "trust", {"source": "alpha", "trust": 0.0, "user": "admin", "nonce": "2"})
    assert edge_belief(engine) == near(0.44)  # prior 0.1; (0.2 + 2) / 5


def test_default_trust_comes_from_the_settings(tmp_path):
    eng = Engine(Settings(data_dir=tmp_path / "d", starter_knowledge="none",
                          default_source_trust=0.5))
    try:
        assert_edge(eng, "alpha")
        assert edge_belief(eng) == near(0.5)
        assert_edge(eng, "beta")
        assert edge_belief(eng) == near(0.75)  # 1 - 0.5 * 0.5
        vote(eng, "disapprove", 1)
        assert edge_belief(eng) == near(0.5)  # (0.75 * 2) / 3
    finally:
        eng.close()


def test_graph_edits_assert_with_the_editing_user_as_source(engine):
    submit_feeds(engine.kb, [{"source": "alpha", "nodes": [{"handle": "egg"},
                                                           {"handle": "fragile"}]}])
    engine.drain()
    edit = {"op": "add_edge", "edge": {"src": "egg", "type": "HasAttribute", "dst": "fragile"},
            "user": "ann", "nonce": "1"}
    submit(engine, "edit", edit, source="user:ann")
    assert edge_belief(engine) == near(0.6)  # the user's (default) trust is the prior
    assert_edge(engine, "alpha")
    assert edge_belief(engine) == near(0.84)  # another source agrees: 1 - 0.4 * 0.4


def test_replay_after_rebuild_and_restart_gives_the_same_numbers(tmp_path):
    settings = Settings(data_dir=tmp_path / "data", starter_knowledge="none")
    eng = Engine(settings)
    try:
        assert_edge(eng, "alpha")
        assert_edge(eng, "alpha")
        assert_edge(eng, "beta")
        vote(eng, "approve", 1)
        vote(eng, "disapprove", 2)
        submit(eng, "trust", {"source": "beta", "trust": 0.1, "user": "admin", "nonce": "1"})
        assert edge_belief(eng) == near(0.57)  # prior 1 - 0.4 * 0.9; (1.28 + 1) / 4
        live = graph_signature(eng.store)
        eng.rebuild()
        assert edge_belief(eng) == near(0.57)
        assert graph_signature(eng.store) == live
        assert eng.kb.trust()["beta"] == 0.1
    finally:
        eng.close()
    (settings.data_dir / "graph.snapshot").unlink(missing_ok=True)  # replay the whole KB
    again = Engine(settings)
    try:
        assert again.loaded["from"] == "replay"
        assert edge_belief(again) == near(0.57)
        assert graph_signature(again.store) == live
    finally:
        again.close()
