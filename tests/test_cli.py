"""The robobrain command group, in-process: ingest, feeds, stats, rebuild, worker, exit codes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from fixtures_core import LEGACY_EXAMPLE, chain_feed
from typer.testing import CliRunner

from api.cli import EXIT_INVALID, EXIT_NOT_FOUND, app


@pytest.fixture
def run(tmp_path: Path):
    runner = CliRunner()
    data = tmp_path / "data"

    def invoke(*args: str):
        return runner.invoke(app, ["--data-dir", str(data), *args], catch_exceptions=False)

    return invoke


def write(tmp_path: Path, name: str, obj) -> Path:
    path = tmp_path / name
    path.write_text(obj if isinstance(obj, str) else json.dumps(obj))
    return path


def test_ingest_file_then_stats_and_feeds(run, tmp_path):
    result = run("ingest", str(write(tmp_path, "legacy.json", LEGACY_EXAMPLE)))
    assert result.exit_code == 0, result.output
    feed_id = result.stdout.strip().splitlines()[-1]
    stats = json.loads(run("stats", "--json").stdout)
    # the #$heatmap_12 hashtag is the image node itself (as the original RoboBrain did)
    assert (stats["nodes"], stats["edges"]) == (4, 4)
    assert stats["nodes_by_type"] == {"Concept": 2, "Image": 2}
    assert stats["edges_by_type"]["HasMedia"] == 1
    assert stats["nodes_by_source"] == {"Hallucinating Humans": 4}
    listed = json.loads(run("feeds", "--json").stdout)
    assert [(f["id"], f["status"]) for f in listed] == [(feed_id, "applied")]
    shown = json.loads(run("feeds", "show", feed_id, "--json").stdout)
    assert shown["body"]["feed_type"] == "Object Affordance"


def test_queue_then_worker_then_rebuild(run, tmp_path):
    lines = "\n".join(json.dumps(chain_feed("s", i)) for i in range(5))
    assert run("ingest", str(write(tmp_path, "f.jsonl", lines)), "--no-apply").exit_code == 0
    assert json.loads(run("stats", "--json").stdout)["queued"] == 5
    assert run("worker").exit_code == 0
    after = json.loads(run("stats", "--json").stdout)
    assert after["queued"] == 0 and after["edges"] == 6
    assert run("rebuild").exit_code == 0
    assert json.loads(run("stats", "--json").stdout)["edges"] == 6


def test_bad_feed_exits_3_with_located_message(run, tmp_path):
    result = run("ingest", str(write(tmp_path, "bad.json", '{"source": "s",\n "nodes": [}')))
    assert result.exit_code == EXIT_INVALID
    assert "line 2, column 12" in result.stderr and "invalid JSON" in result.stderr
    assert json.loads(run("stats", "--json").stdout)["feeds"] == {}


def test_missing_things_exit_4(run, tmp_path):
    assert run("ingest", str(tmp_path / "nope.json")).exit_code == EXIT_NOT_FOUND
    assert run("feeds", "show", "0" * 32).exit_code == EXIT_NOT_FOUND


def test_ingest_wordnet_slice(run):
    result = run("ingest", "wordnet", "--limit", "300")
    assert result.exit_code == 0, result.output
    stats = json.loads(run("stats", "--json").stdout)
    assert stats["nodes_by_type"]["Concept"] >= 300 and stats["edges_by_type"]["HasSense"] > 300
    assert stats["nodes_by_source"]["wordnet"] == stats["nodes"]
    again = run("ingest", "wordnet", "--limit", "300")
    assert "0 new" in again.stderr  # resubmission is a no-op


def test_ingest_wordnet_no_apply_then_both_paths_apply_the_queue(run, tmp_path):
    """--no-apply only queues; the pipelined default then applies what was queued before
    (the worker drains the whole queue), as --sequential does."""
    queued = run("ingest", "wordnet", "--limit", "300", "--no-apply")
    assert queued.exit_code == 0 and "applied" not in queued.stderr
    assert json.loads(run("stats", "--json").stdout)["queued"] == 1
    piped = run("ingest", "wordnet", "--limit", "300")
    assert "0 new, 1 already there" in piped.stderr and "applied 1 feed(s)" in piped.stderr
    other = tmp_path / "other"
    runner = CliRunner()
    for args in (["--no-apply"], ["--sequential"]):
        result = runner.invoke(app, ["--data-dir", str(other), "ingest", "wordnet", "--limit",
                                     "300", *args], catch_exceptions=False)
        assert result.exit_code == 0, result.output
    assert "applied 1 feed(s)" in result.stderr
    assert (json.loads(run("stats", "--json").stdout)["edges"]
            == json.loads(runner.invoke(app, ["--data-dir", str(other), "stats", "--json"]
                                        ).stdout)["edges"])
