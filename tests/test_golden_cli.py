"""``robobrain golden``, ``robobrain feeds approve`` and ``robobrain gaps``, in-process: a held
feed's reason in ``robobrain feeds``, approval applying it, errors with their exit codes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from api.cli import EXIT_INVALID, EXIT_NOT_FOUND, app
from api.definitions import DefinitionLibrary
from engine.gaps import GAPS_FILE, GapBook

SEED = {"source": "lab", "nodes": [{"handle": "human"}, {"handle": "cup"}, {"handle": "mug"}],
        "edges": [{"src": "human", "type": "CanUse", "dst": "cup"},
                  {"src": "human", "type": "CanUse", "dst": "mug"}]}
SPOON = {"source": "cutlery", "nodes": [{"handle": "human"}, {"handle": "spoon"}],
         "edges": [{"src": "human", "type": "CanUse", "dst": "spoon"}]}


@pytest.fixture
def run(tmp_path: Path):
    runner = CliRunner()
    data = tmp_path / "data"

    def invoke(*args: str):
        return runner.invoke(app, ["--data-dir", str(data), "--graph", "memory", *args],
                             catch_exceptions=False)

    (tmp_path / "seed.json").write_text(json.dumps(SEED))
    (tmp_path / "spoon.json").write_text(json.dumps(SPOON))
    assert invoke("ingest", str(tmp_path / "seed.json")).exit_code == 0
    lib = DefinitionLibrary(data / "kb.sqlite")
    lib.save("uses", "uses n := fetch ({handle: n}) -['CanUse']-> (v)", user="t")
    lib.close()
    return invoke


def test_a_held_feed_is_listed_with_its_reason_and_approved(run, tmp_path: Path) -> None:
    r = run("golden", "mark", "human_uses", "--definition", "uses", "--arg", "human")
    assert r.exit_code == 0, r.output
    assert 'golden: human_uses expects {"equals": ["cup", "mug"]}' in r.stderr
    r = run("ingest", str(tmp_path / "spoon.json"))
    assert r.exit_code == 0, r.output
    doc_id = r.stdout.strip().splitlines()[-1]
    held = json.loads(run("feeds", "--status", "held", "--json").stdout)
    assert [(d["id"], d["reason"]) for d in held] == [
        (doc_id, "golden 'human_uses' broke: equals: lost nothing, gained ['spoon']")]
    assert "held" in run("feeds").stdout
    holds = json.loads(run("golden", "holds", "--json").stdout)
    assert [(h["doc_id"], h["goldens"], h["status"]) for h in holds] == [
        (doc_id, ["human_uses"], "held")]
    listed = json.loads(run("golden", "--json").stdout)
    assert listed["held"] == 1 and listed["golden"][0]["holds"] is True

    r = run("feeds", "approve", doc_id)
    assert r.exit_code == 0 and f"approved: {doc_id} (applied)" in r.stderr
    assert json.loads(run("feeds", "show", doc_id, "--json").stdout)["status"] == "applied"
    listed = json.loads(run("golden", "--json").stdout)
    assert listed["held"] == 0 and listed["golden"][0]["holds"] is False
    assert run("feeds", "approve", doc_id).exit_code == EXIT_INVALID  # not held any more
    assert run("feeds", "approve", "nope").exit_code == EXIT_NOT_FOUND
    assert run("golden", "remove", "human_uses").exit_code == 0
    assert json.loads(run("golden", "--json").stdout)["golden"] == []


def test_marking_errors_say_what_to_fix(run) -> None:
    r = run("golden", "mark", "x", "--definition", "nothing")
    assert r.exit_code == EXIT_NOT_FOUND and "no saved definition 'nothing'" in r.stderr
    r = run("golden", "mark", "x", "--definition", "uses")
    assert r.exit_code == EXIT_INVALID and "takes 1 argument(s) (n), got 0" in r.stderr
    r = run("golden", "mark", "x", "--definition", "uses", "--arg", "human", "--equals", "cup")
    assert r.exit_code == EXIT_INVALID and "--equals must be a JSON list" in r.stderr
    r = run("golden", "mark", "x", "--definition", "uses", "--arg", "human",
            "--belief-above", "2")
    assert r.exit_code == EXIT_INVALID and "belief in [0, 1)" in r.stderr
    assert run("golden", "remove", "x").exit_code == EXIT_NOT_FOUND
    assert json.loads(run("golden", "--json").stdout)["golden"] == []


def test_gaps_lists_the_most_asked_first(run, tmp_path: Path) -> None:
    book = GapBook(tmp_path / "data" / GAPS_FILE)
    book.observe("fetch ({name: 'teapot'})-[:'HasAffordance']->(v)", {}, "empty")
    for _ in range(2):
        book.observe("fetch ({handle: $h})-[:'CanUse']->(v)", {"h": "egg"}, "empty")
    book.close()
    rows = json.loads(run("gaps", "--json").stdout)
    assert [(g["asked"], g["params"]) for g in rows] == [(2, {"h": "egg"}), (1, {})]
    assert "teapot" in run("gaps").stdout
