"""Golden queries: saved RQL programs with an expected answer that guard every ingest.

A golden query is a KB document (kind ``golden``), so it is ordered with the feeds and a
rebuild replays it: ``{"name", "program", "params", "expect", "user", "nonce"}`` (or
``{"name", "delete": true, ...}`` to retire one). The latest applied document of a name is
the golden query in force. ``expect`` is a predicate on the answer; every key present must
hold (docs/golden.md):

- ``equals``: the answer's values by identity (node handles, edge keys ``[src, type, dst]``,
  paths as their node handles, records field by field), order and beliefs aside;
- ``contains``: a node handle or name, or an edge key, that must be in the answer;
- ``at_least``: the answer has at least N values;
- ``belief_above``: every believed value (node, edge, path) is above b: the ``contains``
  ones when ``contains`` is given; an empty answer fails.

The guard (``engine.golden_guard``) runs them after each feed; this module is the pure part:
documents, predicates and the golden queries in force.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from engine.documents import BuildError, Op
from engine.kb import KB, Document

if TYPE_CHECKING:  # annotations only: the builder applies golden documents with this module
    from engine.builder import GraphBuilder

KIND = "golden"
PREDICATES = ("equals", "contains", "at_least", "belief_above")
MAX_PROGRAM = 20_000
NAME_CHARS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_.-")


class GoldenError(ValueError):
    """A golden document or predicate that cannot be accepted; the message says what to fix."""


@dataclass(frozen=True, slots=True)
class Golden:
    """One golden query in force: run ``program`` with ``params``; ``expect`` must hold."""

    name: str
    program: str
    params: dict[str, Any]
    expect: dict[str, Any]
    user: str
    doc_id: str = ""
    applied_order: int | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "program": self.program, "params": self.params,
                "expect": self.expect, "user": self.user, "doc_id": self.doc_id,
                "applied_order": self.applied_order}


# -- documents ------------------------------------------------------------------------------
def check_name(name: object) -> str:
    """The name of a golden query (a saved definition's name, or a label with ``.-``)."""
    if not isinstance(name, str) or not name or len(name) > 100 or set(name) - NAME_CHARS:
        raise GoldenError(f"golden: the name must be 1-100 letters, digits or '_.-', got "
                          f"{name!r}")
    return name


def check_expect(expect: object) -> dict[str, Any]:
    """A valid predicate (GoldenError naming the key and the allowed form otherwise)."""
    if not isinstance(expect, dict) or not expect:
        raise GoldenError(f"golden: 'expect' must be an object with one or more of "
                          f"{', '.join(PREDICATES)}, got {expect!r}")
    unknown = sorted(set(expect) - set(PREDICATES))
    if unknown:
        raise GoldenError(f"golden: unknown predicate '{unknown[0]}' in 'expect' (use "
                          f"{', '.join(PREDICATES)})")
    if "equals" in expect and not isinstance(expect["equals"], list):
        raise GoldenError("golden: 'equals' is the list of the answer's values by identity "
                          "(node handles, [src, type, dst] edge keys), e.g. [\"cup\", \"bowl\"]")
    if "contains" in expect:
        c = expect["contains"]
        if not (isinstance(c, str) and c) and not (
                isinstance(c, list) and len(c) == 3 and all(isinstance(x, str) for x in c)):
            raise GoldenError("golden: 'contains' is a node handle or name, or an edge key "
                              f"[src, type, dst], got {c!r}")
    if "at_least" in expect:
        n = expect["at_least"]
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise GoldenError(f"golden: 'at_least' is a count >= 0, got {n!r}")
    if "belief_above" in expect:
        b = expect["belief_above"]
        if isinstance(b, bool) or not isinstance(b, int | float) or not 0.0 <= b < 1.0:
            raise GoldenError(f"golden: 'belief_above' is a belief in [0, 1), got {b!r}")
    return dict(expect)


def golden_body(name: str, program: str, expect: dict[str, Any], *, params: dict[str, Any]
                | None = None, user: str, nonce: str) -> dict[str, Any]:
    """The body of a ``golden`` document (validated: GoldenError says what is wrong)."""
    body = {"name": name, "program": program, "params": dict(params or {}), "expect": expect,
            "user": user, "nonce": nonce}
    parse_golden(body)
    return body


def retire_body(name: str, *, user: str, nonce: str) -> dict[str, Any]:
    """The body of a ``golden`` document that retires the golden query ``name``."""
    return {"name": check_name(name), "delete": True, "user": user, "nonce": nonce}


def parse_golden(body: dict[str, Any], doc: Document | None = None) -> Golden | None:
    """The golden query a document sets (None: it retires its name)."""
    name = check_name(body.get("name"))
    if body.get("delete") is True:
        return None
    program = body.get("program")
    if not isinstance(program, str) or not program.strip() or len(program) > MAX_PROGRAM:
        raise GoldenError(f"golden '{name}': 'program' must be RQL text of 1-{MAX_PROGRAM} "
                          "characters")
    params = body.get("params", {})
    if not isinstance(params, dict):
        raise GoldenError(f"golden '{name}': 'params' must be an object ($name -> value)")
    expect = check_expect(body.get("expect"))
    return Golden(name, program, params, expect, str(body.get("user", "?")),
                  doc.id if doc else "", doc.applied_order if doc else None)


def apply_golden(builder: GraphBuilder, doc: Document) -> list[Op]:
    """A golden document changes no graph record; it only has to be valid here (the guard
    reads the golden queries in force from the KB)."""
    try:
        parse_golden(doc.body, doc)
    except GoldenError as exc:
        raise BuildError(str(exc)) from None
    return []


def goldens_in_force(kb: KB) -> dict[str, Golden]:
    """The golden queries in force: the latest applied document of each name, in KB order."""
    docs = sorted(kb.list_documents(kind=KIND, status="applied", limit=10**9),
                  key=lambda d: d.applied_order or 0)
    out: dict[str, Golden] = {}
    for doc in docs:
        try:
            golden = parse_golden(doc.body, doc)
        except GoldenError:
            continue
        name = doc.body["name"]
        if golden is None:
            out.pop(name, None)
        else:
            out[name] = golden
    return out


# -- predicates -----------------------------------------------------------------------------
def identity(value: Any) -> Any:
    """What ``equals`` compares: a value without beliefs, props or timestamps."""
    if isinstance(value, list):
        return [identity(v) for v in value]
    if not isinstance(value, dict):
        return value
    kind = value.get("kind")
    if kind == "node":
        return value.get("handle")
    if kind == "edge":
        return [value.get("src"), value.get("type"), value.get("dst")]
    if kind == "path":
        return [n.get("handle") for n in value.get("nodes", [])]
    if kind == "record":
        return {k: identity(v) for k, v in sorted(value.get("fields", {}).items())}
    if kind == "map":
        return value.get("entries")
    return value


def _values(result: Any) -> list[Any]:
    """The answer's values: a list's items (nested lists flattened), else the one value."""
    if not isinstance(result, list):
        return [] if result is None else [result]
    out: list[Any] = []
    for v in result:
        out.extend(_values(v) if isinstance(v, list) else [v])
    return out


def _believed(value: Any) -> Iterable[dict[str, Any]]:
    """The node / edge / path objects in a value (records searched field by field)."""
    if isinstance(value, dict):
        if value.get("kind") in ("node", "edge", "path"):
            yield value
        elif value.get("kind") == "record":
            for v in value.get("fields", {}).values():
                yield from _believed(v)
    elif isinstance(value, list):
        for v in value:
            yield from _believed(v)


def _mentions(value: Any, target: str | list[str]) -> bool:
    if isinstance(target, list):
        return any(o.get("kind") == "edge" and identity(o) == target for o in _believed(value))
    if value == target:
        return True
    return any(o.get("kind") == "node" and target in (o.get("handle"), o.get("name"))
               for o in _believed(value))


def _label(value: Any) -> str:
    ident = identity(value)
    return ident if isinstance(ident, str) else repr(ident)


def _sorted(items: list[Any]) -> list[Any]:
    return sorted(items, key=repr)


def judge(expect: dict[str, Any], answer: dict[str, Any]) -> list[str]:
    """How the answer fails the predicate: one line per failed key ([]: it holds)."""
    values = _values(answer.get("result"))
    fails: list[str] = []
    if "equals" in expect:
        want = _sorted(list(expect["equals"]))
        got = _sorted([identity(v) for v in values])
        if want != got:
            lost = [w for w in want if w not in got]
            gained = [g for g in got if g not in want]
            fails.append(f"equals: lost {lost or 'nothing'}, gained {gained or 'nothing'}")
    target = expect.get("contains")
    hits = values
    if target is not None:
        hits = [v for v in values if _mentions(v, target)]
        if not hits:
            fails.append(f"contains {target!r}: not in the answer ({len(values)} values)")
    if "at_least" in expect and len(values) < expect["at_least"]:
        fails.append(f"at_least {expect['at_least']}: the answer has {len(values)}")
    if "belief_above" in expect:
        b = expect["belief_above"]
        objs = [o for v in hits for o in _believed(v)]
        low = [o for o in objs if float(o.get("belief", 0.0)) <= b]
        if not objs and target is None:
            fails.append(f"belief_above {b}: the answer has no believed values")
        elif low:
            shown = ", ".join(f"{_label(o)} {float(o.get('belief', 0.0)):.3f}" for o in low[:3])
            fails.append(f"belief_above {b}: {shown}")
    return fails


def expect_now(answer: dict[str, Any]) -> dict[str, Any]:
    """The predicate 'equals the answer as it is now' (the default when marking)."""
    return {"equals": [identity(v) for v in _values(answer.get("result"))]}
