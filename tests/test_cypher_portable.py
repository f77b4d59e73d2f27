"""Every Cypher statement the generator emits passes Neo4j's own parser and semantic checker
(``@neo4j-cypher/language-support``, run by node from tests/cypher_lint/, installed by
``make setup``), so "portable" is checked against Neo4j 5 itself; the same statements run on
ArcadeDB in tests/test_rql_bolt.py and tests/test_rql_differential.py."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from rql_conformance import load_cases
from test_rql_differential import programs

from rql.cypher import to_cypher
from rql.errors import RQLError

LINT_DIR = Path(__file__).with_name("cypher_lint")
PARAM = re.compile(r"\$([A-Za-z_][A-Za-z0-9_]*)")


def lint(texts: list[str]) -> list[list[dict]]:
    """Neo4j's diagnostics for each statement (parameters declared as they are used)."""
    node = shutil.which("node")
    assert node, "node (Node.js 20) is needed: it runs Neo4j's Cypher checker"
    assert (LINT_DIR / "node_modules" / "@neo4j-cypher").is_dir(), \
        "Neo4j's Cypher checker is not installed: make setup (npm ci in tests/cypher_lint)"
    payload = [{"text": t, "params": sorted(set(PARAM.findall(t)))} for t in texts]
    done = subprocess.run([node, "lint.mjs"], cwd=LINT_DIR, input=json.dumps(payload),
                          capture_output=True, text=True, timeout=600, check=True)
    return json.loads(done.stdout)


def errors_of(texts: list[str]) -> list[tuple[str, list[str]]]:
    """(statement, error messages) of the statements Neo4j refuses."""
    return [(t, [d["message"] for d in ds if d["severity"] == 1])
            for t, ds in zip(texts, lint(texts), strict=True)
            if any(d["severity"] == 1 for d in ds)]


def statements(program: str, params: dict | None = None) -> list[str]:
    try:
        return [q.text for q in to_cypher(program, params)]
    except RQLError:
        return []  # not expressible: the interpreter runs it, no Cypher is emitted


def generated(n: int) -> set[str]:
    """The statements of ``n`` programs of the differential test (the shapes it runs on
    ArcadeDB)."""
    texts: set[str] = set()

    @settings(max_examples=n, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow])
    @given(programs())
    def collect(program: str) -> None:
        texts.update(statements(program))

    collect()
    return texts


BROKEN = "MATCH (n:Node) RETURN m"


@pytest.fixture(scope="module")
def checked() -> dict[str, list[str]]:
    """Statement -> Neo4j's error messages, for every statement below, in one run of the
    checker (its set-up costs seconds)."""
    conformance = {t for c in load_cases() if c.error is None
                   for t in statements(c.program, c.params)}
    texts = sorted(conformance | generated(80) | {BROKEN})
    found = dict.fromkeys(texts, [])
    found.update(errors_of(texts))
    found["<conformance>"] = sorted(conformance)
    return found


def test_the_checker_finds_an_error(checked: dict[str, list[str]]) -> None:
    """The checker is live: a statement that is not Cypher is reported."""
    assert checked[BROKEN] == ["Variable `m` not defined"]


def test_every_statement_the_generator_emits_is_neo4j_cypher(
        checked: dict[str, list[str]]) -> None:
    """Over the conformance suite and the differential test's generated programs."""
    assert len(checked["<conformance>"]) > 60 and len(checked) > 100
    bad = {t: e for t, e in checked.items() if e and t not in (BROKEN, "<conformance>")}
    assert bad == {}
