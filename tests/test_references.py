"""Every repository file that the docs and the tests name exists, and every test they name by
node id (``tests/test_<file>.py::test_<name>``) is defined there: a renamed or deleted test file must
not leave a reference behind that promises checks which no longer run."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TOP = "tests|bench|tools|docs|engine|rql|ingest|api|learners|planners|ui"
# A path at a word start (not a URL's tail like '/ui/app.js'), with an optional test name.
REF = re.compile(rf"(?<![\w/.-])((?:{TOP})/[\w./-]+\.(?:py|yaml|md|lark|json|js|toml))"
                 r"\b(?:::(\w+))?")
GENERATED = ("bench/out/", "api/static/vendor/", "ui/node_modules/")


def references() -> list[tuple[str, str, str | None]]:
    """(file that names it, path, test name or None) for each reference."""
    texts = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")),
             *sorted((ROOT / "tests").glob("*.py")), *sorted((ROOT / "tools").glob("*.py"))]
    out = []
    for text in texts:
        for m in REF.finditer(text.read_text(encoding="utf-8")):
            path, test = m.group(1).rstrip("."), m.group(2)
            if not path.startswith(GENERATED):
                out.append((str(text.relative_to(ROOT)), path, test))
    return out


def test_the_scan_finds_references() -> None:
    found = {(path, test) for _, path, test in references()}
    assert ("ingest/schema.py", None) in found  # README.md
    assert ("tests/test_inference.py",
            "test_beliefs_move_with_feedback_and_trust_and_rebuild_identically") in found


def test_every_named_file_exists() -> None:
    missing = sorted({(where, path) for where, path, _ in references()
                      if not (ROOT / path).exists()})
    assert not missing, f"named but missing (where, path): {missing}"


def test_every_named_test_is_defined() -> None:
    missing = sorted({(where, f"{path}::{test}") for where, path, test in references()
                      if test and (ROOT / path).exists()
                      and not re.search(rf"^\s*def {test}\(", (ROOT / path).read_text(
                          encoding="utf-8"), re.M)})
    assert not missing, f"named but not defined (where, test): {missing}"
