"""The RQL conformance suite's one loader: cases as data files, fixture graphs, comparison.

A case file (``tests/rql_cases/*.yaml``) is::

    graph: paper            # a graph in tests/rql_cases/graphs/, or inline {nodes, edges}
    cases:
      - name: paper 6.6.1 (ASCII)
        program: fetch(({name: 'Human'}) -> ['CanUse'] -> (v))
        expect: ['@cup', '@mug']       # compact form, see ``compact``
        ordered: true                  # default: compare in order (a fetch's answers have
                                       # one order on every backend, docs/rql.md); false:
                                       # lists as multisets (deep)
        params: {x: 1}                 # optional
        limits: {limit: 2}             # optional overrides of the rql_* settings
        truncated: true                # optional; default false when `expect` is given
        reason: "result limit"         # optional substring of the answer's reason
      - name: an error
        program: fetch (a) -> ['CanUs'] -> (b)
        error: {kind: analysis, line: 1, column: 15, message: unknown edge type,
                excerpt: "...", expected: ["'CanUse'"], hint: "did you mean"}

Graph files list ``nodes`` as ``[handle, name, type, belief]`` or dicts (``props``), and
``edges`` as ``[src, Type, dst, belief]``. They are loaded with the store's own
``put_nodes`` / ``put_edges`` and engine.model Node / Edge (no KB involved).

Compact form of an answer value: node ``@handle``; edge ``src -Type-> dst``; path
``{path: "a -T-> b <-U- c", belief: 0.63}`` (belief rounded to 4 places); record a dict
of its fields; map ``{map: {...}}``; lists and scalars as they are.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from engine.model import Edge, Node

CASES_DIR = Path(__file__).with_name("rql_cases")
GRAPHS_DIR = CASES_DIR / "graphs"


@dataclass
class Case:
    file: str
    name: str
    graph: dict[str, Any]
    program: str
    expect: Any = None
    has_expect: bool = False
    ordered: bool = True
    params: dict[str, Any] = field(default_factory=dict)
    limits: dict[str, Any] = field(default_factory=dict)
    truncated: bool | None = None
    reason: str | None = None
    error: dict[str, Any] | None = None

    @property
    def id(self) -> str:
        return f"{self.file}:{self.name}"


def _graph(spec: Any) -> dict[str, Any]:
    if isinstance(spec, str):
        return yaml.safe_load((GRAPHS_DIR / f"{spec}.yaml").read_text(encoding="utf-8"))
    return spec or {"nodes": [], "edges": []}


def load_cases(pattern: str = "*.yaml") -> list[Case]:
    """Every case of every case file, in file order."""
    out: list[Case] = []
    for path in sorted(CASES_DIR.glob(pattern)):
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
        graph = _graph(doc.get("graph"))
        for c in doc["cases"]:
            unknown = set(c) - {"name", "program", "expect", "ordered", "params", "limits",
                                "truncated", "reason", "error", "graph"}
            assert not unknown, f"{path.name}: {c.get('name')}: unknown keys {unknown}"
            out.append(Case(
                file=path.stem, name=c["name"],
                graph=_graph(c["graph"]) if "graph" in c else graph,
                program=c["program"], expect=c.get("expect"), has_expect="expect" in c,
                ordered=c.get("ordered", True), params=c.get("params") or {},
                limits=c.get("limits") or {}, truncated=c.get("truncated"),
                reason=c.get("reason"), error=c.get("error"),
            ))
    names = [c.id for c in out]
    dupes = {n for n in names if names.count(n) > 1}
    assert not dupes, f"duplicate case names: {dupes}"
    return out


def build_graph(store: Any, spec: dict[str, Any]) -> None:
    """Put a fixture graph into ``store`` through the GraphStore protocol."""
    nodes = []
    for n in spec.get("nodes") or []:
        if isinstance(n, dict):
            nodes.append(Node(handle=n["handle"], name=n.get("name", n["handle"]),
                              type=n.get("type", "Concept"), belief=n.get("belief", 0.5),
                              props=n.get("props") or {}, media=n.get("media") or []))
        else:
            handle, name, type_, belief = (list(n) + [None, None, None])[:4]
            nodes.append(Node(handle=handle, name=name or handle, type=type_ or "Concept",
                              belief=0.5 if belief is None else belief))
    edges = []
    for e in spec.get("edges") or []:
        if isinstance(e, dict):
            edges.append(Edge(src=e["src"], type=e["type"], dst=e["dst"],
                              belief=e.get("belief", 0.5), props=e.get("props") or {}))
        else:
            src, type_, dst, belief = (list(e) + [None])[:4]
            edges.append(Edge(src=src, type=type_, dst=dst, belief=0.5 if belief is None else belief))
    store.put_nodes(nodes)
    store.put_edges(edges)


def _edge_text(e: dict[str, Any]) -> str:
    return f"{e['src']} -{e['type']}-> {e['dst']}"


def compact(v: Any) -> Any:
    """An answer value (JSON) in the compact form the case files use."""
    if isinstance(v, list):
        return [compact(x) for x in v]
    if isinstance(v, dict):
        kind = v.get("kind")
        if kind == "node":
            return "@" + v["handle"]
        if kind == "edge":
            return _edge_text(v)
        if kind == "path":
            nodes = [n["handle"] for n in v["nodes"]]
            text = nodes[0]
            for e, (a, b) in zip(v["edges"], zip(nodes, nodes[1:], strict=False), strict=True):
                text += f" -{e['type']}-> {b}" if (e["src"], e["dst"]) == (a, b) else \
                    f" <-{e['type']}- {b}"
            return {"path": text, "belief": round(v["belief"], 4)}
        if kind == "record":
            return {k: compact(x) for k, x in v["fields"].items()}
        if kind == "map":
            return {"map": v["entries"]}
        return {k: compact(x) for k, x in v.items()}
    if isinstance(v, float):
        return round(v, 4)
    return v


def canonical(v: Any) -> Any:
    """Order-insensitive form: every list sorted by its elements' JSON."""
    if isinstance(v, list):
        items = [canonical(x) for x in v]
        return sorted(items, key=lambda x: json.dumps(x, sort_keys=True, default=str))
    if isinstance(v, dict):
        return {k: canonical(x) for k, x in v.items()}
    if isinstance(v, float):
        return round(v, 4)
    return v


def _norm_expected(v: Any) -> Any:
    if isinstance(v, float):
        return round(v, 4)
    if isinstance(v, list):
        return [_norm_expected(x) for x in v]
    if isinstance(v, dict):
        return {k: _norm_expected(x) for k, x in v.items()}
    return v


def run_case(store: Any, case: Case) -> None:
    """Load the case's graph into ``store``, run the program, check the answer or error."""
    import rql
    from rql.errors import RQLError

    build_graph(store, case.graph)
    if case.error is not None:
        try:
            answer = rql.execute(store, case.program, params=case.params, limits=case.limits)
        except RQLError as err:
            check_error(err, case.error, case.program)
            return
        raise AssertionError(f"{case.id}: expected a {case.error['kind']} error, got "
                             f"{compact(answer['result'])!r}")
    answer = rql.execute(store, case.program, params=case.params, limits=case.limits)
    json.dumps(answer)  # the answer is JSON as it is
    got = compact(answer["result"])
    if case.has_expect:
        want = _norm_expected(case.expect)
        if case.ordered:
            assert got == want, f"{case.id}:\n got  {got!r}\n want {want!r}"
        else:
            assert canonical(got) == canonical(want), f"{case.id}:\n got  {got!r}\n want {want!r}"
    want_trunc = case.truncated if case.truncated is not None else False
    assert answer["truncated"] is want_trunc, f"{case.id}: truncated={answer['truncated']} " \
                                              f"({answer['reason']})"
    if case.reason is not None:
        assert answer["reason"] and case.reason in answer["reason"], \
            f"{case.id}: reason {answer['reason']!r}"


def check_error(err: Any, want: dict[str, Any], program: str) -> None:
    """An RQLError matches the case's expectation: kind, position, excerpt, expected, hint."""
    d = err.to_dict()
    assert d["kind"] == want["kind"], f"kind {d['kind']} != {want['kind']}: {err}"
    for key in ("line", "column", "end_column"):
        if key in want:
            assert d[key] == want[key], f"{key} {d[key]} != {want[key]}:\n{err}"
    if "message" in want:
        assert want["message"] in d["message"], f"message {d['message']!r}"
    if "excerpt" in want:
        assert d["excerpt"] == want["excerpt"].rstrip("\n"), \
            f"excerpt:\n{d['excerpt']}\n!=\n{want['excerpt']}"
    if "expected" in want:
        for x in want["expected"]:
            assert x in d["expected"], f"{x!r} not in expected {d['expected']}"
    if "hint" in want:
        assert d["hint"] and want["hint"] in d["hint"], f"hint {d['hint']!r}"
    assert d["http_status"] == type(err).http_status
    if d["line"]:
        assert d["excerpt"], "a positioned error has an excerpt"
        line = program.split("\n")[d["line"] - 1]
        assert d["excerpt"].split("\n")[0] == line.rstrip("\r")
        caret = d["excerpt"].split("\n")[1]
        assert caret.lstrip(" \t").startswith("^")
        assert len(caret) - len(caret.lstrip(" \t")) == d["column"] - 1
