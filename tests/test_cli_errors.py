"""How the CLI says an error, read from a real process's stderr: ``error: <message>``, the
message verbatim (no ``[red]error:[/]`` markup left in the text, brackets in the message
kept) and never wrapped at the terminal width, even on a narrow terminal."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from api.cli import EXIT_INVALID, EXIT_NOT_FOUND
from ingest.parser import FeedError, parse_file

ROOT = Path(__file__).resolve().parent.parent


def robobrain(data: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "COLUMNS": "40", "ROBOBRAIN_STARTER_KNOWLEDGE": "none"}
    return subprocess.run(
        [sys.executable, "-c", "from api.cli import app; app(prog_name='robobrain')",
         "--data-dir", str(data), *args],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)


def test_a_missing_file_is_one_plain_line(tmp_path: Path) -> None:
    missing = tmp_path / ("a-rather-long-directory-name-" * 3) / "feed.json"
    got = robobrain(tmp_path / "data", "ingest", str(missing))
    assert got.returncode == EXIT_NOT_FOUND
    assert got.stderr == f"error: no such file: {missing} (give 'wordnet' or a feed file)\n"


def test_a_rejected_feed_keeps_its_brackets_and_lines(tmp_path: Path) -> None:
    feed = tmp_path / "bad.json"
    feed.write_text(json.dumps({"source": "x", "nodes": [{"handle": "a"}],
                                "edges": [{"src": "a", "type": "[bold]CanUze[/]", "dst": "a"}]}))
    got = robobrain(tmp_path / "data", "ingest", str(feed))
    assert got.returncode == EXIT_INVALID
    with pytest.raises(FeedError) as rejected:  # the same message, made in-process
        parse_file(feed)
    assert "[bold]CanUze[/]" in str(rejected.value) and len(max(str(rejected.value).splitlines())) > 40
    assert got.stderr == f"error: {rejected.value}\n"  # verbatim: no markup, no wrapping


def test_markup_like_text_in_a_message_is_printed_as_is(tmp_path: Path) -> None:
    got = robobrain(tmp_path / "data", "trust", "wordnet", "2")
    assert got.returncode == EXIT_INVALID
    assert got.stderr == "error: trust must be in [0, 1], got 2.0\n"


def test_an_unknown_feed_id(tmp_path: Path) -> None:
    got = robobrain(tmp_path / "data", "feeds", "show", "feed:no-such-id")
    assert got.returncode == EXIT_NOT_FOUND
    assert got.stderr == ("error: no feed with id feed:no-such-id (list them with: "
                          "robobrain feeds)\n")


def test_an_rql_error_keeps_its_caret_under_the_column(tmp_path: Path) -> None:
    program = "x := 1\nfetch ({name: 'Human'}) -> ['CanUze'] -> (v)  # a long line, past 40"
    got = robobrain(tmp_path / "data", "query", program)
    assert got.returncode == EXIT_INVALID, got.stderr
    lines = got.stderr.splitlines()
    src = next(i for i, line in enumerate(lines) if "['CanUze']" in line)
    caret = lines[src + 1]
    assert caret.strip().startswith("^")
    assert lines[src].index("'CanUze'") == caret.index("^"), got.stderr


def test_stdout_lines_are_not_wrapped_either(tmp_path: Path) -> None:
    """``query --explain`` prints the program and plan as lines of text: on a 40-column
    terminal each stays one line (a Cypher statement or a program is not cut)."""
    program = "fetch ({name: 'Human'}) -> ['CanUse'] -> (v)"
    got = robobrain(tmp_path / "data", "query", "--explain", program)
    assert got.returncode == 0, got.stderr
    assert max(map(len, got.stdout.splitlines())) > 60, got.stdout  # wrapped: all <= 40
