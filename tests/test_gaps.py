"""Gaps surfaced to contributors (issue 18, item 3): RQL programs answered empty (or only with
low beliefs) are counted by normalized program and params, GET /gaps ranks them by count
with a hint to answer them, and answering one removes it. Real app, KB and gap file."""

from __future__ import annotations

import time
from pathlib import Path

from fastapi.testclient import TestClient
from fixtures_api import KEYS, seed, wait_status

from api.app import create_app
from engine.gaps import GapBook, gap_kind
from engine.runtime import Engine
from engine.settings import Settings

TEAPOT = "fetch ({name: 'teapot'}) -['HasAffordance']-> (v)"
TEAPOT_SPELLED = "fetch(({name: \"teapot\"}) → ['HasAffordance'] → (v))"  # same question
USES = "fetch ({handle: $h}) -['CanUse']-> (v)"


def node(belief: float) -> dict:
    return {"kind": "node", "handle": "x", "belief": belief}


def test_what_counts_as_a_gap() -> None:
    assert gap_kind({"result": []}) == "empty"
    assert gap_kind({"result": [[], []]}) == "empty"
    assert gap_kind({"result": None}) == "empty"
    assert gap_kind({"result": [[], [node(0.9)]]}) is None
    assert gap_kind({"result": 0}) is None  # a count of nothing is an answer
    assert gap_kind({"result": [], "truncated": True}) == "undecided"  # neither way
    assert gap_kind({"result": [node(0.1)], "truncated": True}, belief_below=0.5) is None
    assert gap_kind({"result": [node(0.3)]}) is None  # no belief bar by default
    assert gap_kind({"result": [node(0.3)]}, belief_below=0.5) == "low belief"
    assert gap_kind({"result": [node(0.3), node(0.6)]}, belief_below=0.5) is None
    assert gap_kind({"result": ["a name"]}, belief_below=0.5) is None


def test_the_gap_book_counts_closes_reopens_and_survives_a_restart(tmp_path: Path) -> None:
    book = GapBook(tmp_path / "gaps.sqlite")
    for _ in range(3):
        book.observe("p1", {"h": "a"}, "empty")
    book.observe("p1", {"h": "b"}, "empty")  # other params: another question
    book.observe("p2", {}, "empty")
    book.observe("p2", {}, "empty")
    assert [(g.program, g.params, g.asked) for g in book.top()] == [
        ("p1", {"h": "a"}, 3), ("p2", {}, 2), ("p1", {"h": "b"}, 1)]
    assert book.observe("p9", {}, None) is None  # answered, never a gap: nothing written
    book.observe("p2", {}, None)  # answered now: closed
    assert [g.program for g in book.top()] == ["p1", "p1"]
    book.close()
    again = GapBook(tmp_path / "gaps.sqlite")
    assert again.count_open() == 2 and again.top(1)[0].asked == 3
    again.observe("p2", {}, "empty")  # asked empty again: open with a fresh count
    assert [(g.program, g.asked) for g in again.top() if g.program == "p2"] == [("p2", 1)]
    again.close()


def ask(client: TestClient, program: str, **params: str) -> list:
    r = client.post("/rql", json={"program": program, "params": params})
    assert r.status_code == 200, r.text
    return r.json()["result"]


def test_robot_questions_are_ranked_and_answering_one_removes_it(client: TestClient) -> None:
    for program in [TEAPOT, TEAPOT_SPELLED, TEAPOT]:
        assert ask(client, program) == []
    for _ in range(2):
        assert ask(client, USES, h="egg") == []
    assert ask(client, USES, h="sweet_tea") == []
    assert ask(client, USES, h="human")  # answered: not a gap
    gaps = client.get("/gaps").json()
    assert [(g["asked"], g["params"]) for g in gaps["gaps"]] == [
        (3, {}), (2, {"h": "egg"}), (1, {"h": "sweet_tea"})]
    assert gaps["open"] == 3
    top = gaps["gaps"][0]
    assert top["program"] == "fetch ({name: 'teapot'})-[:'HasAffordance']->(v)"
    assert top["why"] == "empty"
    assert top["hint"] == {"node": {"name": "teapot"}, "node_type": None,
                           "edge_type": "HasAffordance", "direction": "out", "other_type": None}
    assert gaps["gaps"][1]["hint"]["node"] == {"handle": "egg"}
    # a contributor answers the top one with a feed: it leaves the list without a robot asking
    feed = {"source": "contributor", "nodes": [{"handle": "teapot", "name": "teapot"},
                                               {"handle": "pouring", "name": "pouring"}],
            "edges": [{"src": "teapot", "type": "HasAffordance", "dst": "pouring"}]}
    wait_status(client, client.post("/feeds", json=feed).json()["id"])
    gaps = client.get("/gaps").json()
    assert [g["params"] for g in gaps["gaps"]] == [{"h": "egg"}, {"h": "sweet_tea"}]
    assert gaps["open"] == 2
    # a robot asking a question that is answered now closes it too
    edge = {"src": "egg", "type": "CanUse", "dst": "cup"}
    assert client.post("/edits", json={"op": "add_edge", "edge": edge}).status_code in (200, 201,
                                                                                        202)
    assert ask(client, USES, h="egg")
    assert [g["params"] for g in client.get("/gaps").json()["gaps"]] == [{"h": "sweet_tea"}]


def test_low_belief_answers_count_with_the_setting_and_counts_survive_a_restart(
        tmp_path: Path) -> None:
    settings = Settings(data_dir=tmp_path / "data", starter_knowledge="none", api_keys=KEYS,
                        anonymous_role="contribute", sync_interval_s=0.05,
                        gaps_belief_below=0.7)
    eng = Engine(settings)
    seed(eng)
    try:
        with TestClient(create_app(settings, eng)) as client:
            assert ask(client, USES, h="human")  # beliefs 0.6 < 0.7: a gap all the same
            assert ask(client, USES, h="human")
            gaps = client.get("/gaps").json()["gaps"]
            assert [(g["asked"], g["why"]) for g in gaps] == [(2, "low belief")]
    finally:
        eng.close()
    time.sleep(0.05)
    eng = Engine(settings)
    try:
        with TestClient(create_app(settings, eng)) as client:
            assert [g["asked"] for g in client.get("/gaps").json()["gaps"]] == [2]
    finally:
        eng.close()


def test_hints_follow_saved_definitions_parameters_and_directions(tmp_path: Path) -> None:
    from api.definitions import DefinitionLibrary
    from api.gaps import hint

    lib = DefinitionLibrary(tmp_path / "kb.sqlite")
    lib.save("affordances", "affordances n := fetch({name: n}) -> ['HasAffordance'] -> (v)",
             user="t")
    lib.refresh()
    assert hint("affordances 'teapot'", {}, lib) == {
        "node": {"name": "teapot"}, "node_type": None, "edge_type": "HasAffordance",
        "direction": "out", "other_type": None}
    assert hint("map(\\u -> affordances u) ['kettle']", {}, lib) is None  # u: not a literal
    assert hint("count (fetch ((v:Object) -['CanUse']-> ({handle: $h})))", {"h": "cup"},
                lib) == {"node": {"handle": "cup"}, "node_type": None, "edge_type": "CanUse",
                         "direction": "in", "other_type": "Object"}
    assert hint("1 + 2", {}, lib) is None
    assert hint("fetch ({handle: $missing}) -['CanUse']-> (v)", {}, lib) is None
    assert hint("not rql (", {}, lib) is None
    lib.close()


def test_long_programs_are_not_counted_and_the_book_stays_bounded(
        tmp_path: Path, monkeypatch) -> None:
    import engine.gaps as gaps_module

    book = GapBook(tmp_path / "gaps.sqlite")
    assert book.observe("x" * 5000, {}, "empty") is None and book.count_open() == 0
    book.observe("p", {}, "empty")
    assert book.observe("p", {}, "undecided") is None and book.top(1)[0].asked == 1
    monkeypatch.setattr(gaps_module, "MAX_GAPS", 3)
    monkeypatch.setattr(gaps_module, "PRUNE_EVERY", 1)
    for _ in range(3):
        book.observe("asked thrice", {}, "empty")
    for i in range(5):
        book.observe(f"flood {i}", {}, "empty")
    kept = [g.program for g in book.top(10)]
    assert len(kept) == 3 and kept[0] == "asked thrice"
    book.observe("asked thrice", {}, None)  # the set of open gaps followed the prune
    assert "asked thrice" not in [g.program for g in book.top(10)]
    book.close()


def test_a_listing_asks_again_only_within_one_time_budget(tmp_path: Path) -> None:
    from api.gaps import gap_book

    settings = Settings(data_dir=tmp_path / "data", starter_knowledge="none",
                        sync_interval_s=0.05, rql_time_budget_s=1e-6)
    eng = Engine(settings)
    seed(eng)
    try:
        with TestClient(create_app(settings, eng)) as client:
            book = gap_book(client.app.state.service)
            book.observe("fetch ({handle: 'human'})-[:'CanUse']->(v)", {}, "empty")
            # answered now, but the budget is spent before it is asked again: still listed
            assert [g["asked"] for g in client.get("/gaps").json()["gaps"]] == [1]
    finally:
        eng.close()
