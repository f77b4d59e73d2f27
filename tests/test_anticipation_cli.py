"""``robobrain anticipate FILE`` on a model published by ``robobrain learn frnn_el``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from api.cli import app
from learners.anticipation.data import load


def _run(data: Path, *args: str):
    return CliRunner().invoke(app, ["--data-dir", str(data), *args], catch_exceptions=False)


def test_anticipate_streams_the_published_model(tmp_path: Path) -> None:
    data = tmp_path / "data"
    events = tmp_path / "events.npz"
    ds = load("all", 13)
    np.savez(events, features=ds.X[:6])
    missing = _run(data, "anticipate", str(events))
    assert missing.exit_code == 4 and "robobrain learn frnn_el --publish" in missing.output
    learned = _run(data, "learn", "frnn_el", "--quick", "--publish")
    assert learned.exit_code == 0, learned.output
    done = _run(data, "anticipate", str(events), "--json")
    assert done.exit_code == 0, done.output
    rows = [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]
    assert [r["event"] for r in rows] == list(range(6))
    assert all(r["maneuver"] in ds.classes for r in rows)
    text = _run(data, "anticipate", str(events), "--pick", "believed")
    assert text.exit_code == 0 and "model frnn_el.driver@" in text.output


def test_a_bad_file_is_a_clear_error_and_exit_3(tmp_path: Path) -> None:
    bad = tmp_path / "bad.npz"
    np.savez(bad, other=np.zeros(3))
    res = _run(tmp_path / "data", "anticipate", str(bad))
    assert res.exit_code == 3 and "'features'" in res.output
    res = _run(tmp_path / "data", "anticipate", str(bad), "--pick", "oldest")
    assert res.exit_code == 3 and "--pick" in res.output
