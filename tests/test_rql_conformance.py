"""The RQL conformance suite: every case file under tests/rql_cases/, on every backend."""

from __future__ import annotations

import re

import pytest
from rql_conformance import Case, load_cases, run_case

CASES = load_cases()


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_case(rql_store, case: Case) -> None:
    run_case(rql_store, case)


def test_case_ids_are_printable_ascii() -> None:
    """pytest escapes other characters in a test id (``’`` shows as ``\\u2019``), and the
    escaped id selects nothing: tools that rerun tests by id (mutmut) would fail on it."""
    odd = [c.id for c in CASES if not re.fullmatch(r"[ -~]+", c.id)]
    assert not odd, f"case names with characters other than printable ASCII: {odd}"


def test_every_case_file_has_cases() -> None:
    files = {c.file for c in CASES}
    for required in ("paper", "sweet_tea", "paths", "builtins", "limits", "errors"):
        assert required in files, f"tests/rql_cases/{required}.yaml is missing"
