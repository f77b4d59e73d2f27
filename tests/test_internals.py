"""No module of the project reaches into networkx's or lark's private internals.

They change without notice (``nx._clear_cache`` is absent before networkx 3.3, which
pyproject allows): the project uses their public APIs or owns the data structure
(engine/memory.py's dicts, rql/lexer.py's lexer behind lark's public ``lexer=`` hook).
tests/test_install.py runs the store and lexer tests on the lowest versions allowed.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("engine", "rql", "ingest", "planners", "learners", "api")
LIBRARIES = ("networkx", "lark")
# internals the project once used, and lark's internal lexer classes
PRIVATE_ATTRS = {"_succ", "_pred", "_node", "_adj", "_clear_cache", "_mres", "_future_new",
                 "_plugins", "_scanner"}
PRIVATE_IMPORTS = {"UnlessCallback", "Scanner", "CallChain", "LexerThread"}


def _problems(text: str, where: str) -> list[str]:
    tree = ast.parse(text)
    out: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and \
                node.module.split(".")[0] in LIBRARIES:
            for alias in node.names:
                if alias.name.startswith("_") or alias.name in PRIVATE_IMPORTS:
                    out.append(f"{where}:{node.lineno} imports {node.module}.{alias.name}")
        elif isinstance(node, ast.Attribute) and node.attr in PRIVATE_ATTRS:
            out.append(f"{where}:{node.lineno} reads .{node.attr}")
        elif isinstance(node, ast.keyword) and node.arg in PRIVATE_ATTRS:
            out.append(f"{where}:{getattr(node, 'lineno', '?')} passes {node.arg}=")
    return out


def test_no_private_name_of_networkx_or_lark() -> None:
    found = [p for package in PACKAGES for path in sorted((ROOT / package).rglob("*.py"))
             for p in _problems(path.read_text(encoding="utf-8"), str(path.relative_to(ROOT)))]
    assert not found, "private networkx / lark internals in use (use the public API):\n" + \
        "\n".join(found)


def test_the_check_sees_what_it_looks_for() -> None:
    """The scanner itself: each kind of use the project once had is reported."""
    sample = ("import networkx as nx\nfrom lark.lexer import UnlessCallback\n"
              "def f(g, Lark, s):\n    nx._clear_cache(g)\n    return g._succ, s._mres, "
              "Lark('x', _plugins={})\n")
    found = _problems(sample, "sample.py")
    assert [p.split(" ", 1)[1] for p in found] == [
        "imports lark.lexer.UnlessCallback", "reads ._clear_cache", "reads ._succ",
        "reads ._mres", "passes _plugins="]
