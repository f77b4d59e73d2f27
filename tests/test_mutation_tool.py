"""tools/mutation.py's own arithmetic (what docs/mutation.md's figures are made of): which
survivors count as letter-case only, and the scores with and without them."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent.parent / "tools"))

from mutation import MODULES, ModuleResult, case_only, report, run_error  # noqa: E402

COUNTS = {"killed": 88, "survived": 10, "timeout": 2, "no_tests": 5, "suspicious": 0,
          "skipped": 0, "segfault": 0}


def diff(old: str, new: str) -> str:
    return f"--- a/engine/kb.py\n+++ b/engine/kb.py\n@@ -1 +1 @@\n-{old}\n+{new}\n"


def test_case_only_changes():
    assert case_only(diff('db.execute("SELECT id FROM ops")', 'db.execute("select id from ops")'))
    assert not case_only(diff('x = "SELECT"', 'x = "XXSELECTXX"'))
    assert not case_only(diff("a < b", "a <= b"))
    assert not case_only(diff("same", "same"))
    assert not case_only("--- a\n+++ b\n")


def test_scores_with_and_without_the_case_survivors():
    r = ModuleResult("engine/kb.py", [], counts=dict(COUNTS), survivors=[f"m{i}" for i in
                                                                        range(10)],
                     case_only=["m0", "m1", "m2", "m3"])
    assert r.total == 105
    assert r.score == 90 / 100  # killed + timed out over what ran (no_tests left out)
    assert r.score_without_case == 90 / 96
    lines = report([r]).splitlines()
    assert lines[0].split() == ["module", "killed", "surv.", "t/out", "other", "total",
                                "score", "secs", "-case"]
    assert lines[1].split() == ["engine/kb.py", "88", "10", "2", "5", "105", "90.0%", "0.0",
                                "93.8%"]
    assert lines[2].startswith("survivors in engine/kb.py (4 only change letter case): m0, ")
    assert ModuleResult("x", []).score == 0.0 == ModuleResult("x", []).score_without_case


def test_every_module_names_test_files_that_exist():
    root = Path(__file__).parent.parent
    for module, args in MODULES.items():
        assert (root / module).exists(), module
        files = [a for a in args if a.endswith(".py")]
        assert files and all((root / f).exists() for f in files), (module, files)


def test_a_run_without_figures_says_why_instead_of_zero_of_zero():
    zero = dict.fromkeys(COUNTS, 0)
    assert run_error(0, dict(COUNTS), "done") is None
    assert run_error(1, zero, "a\nFAILED one clean test").startswith(
        "mutmut ran no mutant (exit 1; a failing clean test stops it before mutating): a | "
        "FAILED one clean test")
    assert run_error(2, None, "boom") == "mutmut run exited 2: boom"
    r = ModuleResult("engine/kb.py", [], error=run_error(1, zero, "FAILED x"))
    assert report([r]).splitlines()[1].split()[:4] == ["engine/kb.py", "not", "run:", "mutmut"]
