"""The input policy: one set of rules for what comes from outside (API bodies, feed files, KB
documents, RQL programs and parameters), checked where it comes in.

Why one module: the same hostile value (a lone surrogate, props nested 300 deep, NaN) used to
pass validation and fail later in a serializer (orjson in ``canonical_json``, pydantic, the
RQL answer writer) as a 500, at a different depth in each. Every entry point now asks these
functions first and answers 4xx with the field path; nothing is stored.

The rules:
- JSON values nest at most ``max_depth`` levels (the ``input_max_depth`` setting);
- text is valid Unicode scalar values (no lone surrogates), so it can be written as UTF-8;
- numbers are finite (NaN / Infinity are refused, not stored as null) and integers fit 64 bits;
- handles, refs, node and edge types and sources are one line of printable text: no control
  characters, line or paragraph separators, or bidi overrides;
- node types are CamelCase, checked with ``fullmatch`` (a ``^...$`` pattern lets a trailing
  newline through).
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from datetime import date
from typing import Any

import orjson

DEFAULT_MAX_DEPTH = 64
_limits = {"max_depth": DEFAULT_MAX_DEPTH}
MAX_ISSUES = 20
_INT_MIN, _INT_MAX = -(2**63), 2**64 - 1  # what orjson (the KB's serializer) can write

# C0 and C1 controls, DEL, line / paragraph separators, bidi embeddings / overrides / isolates.
_CONTROL = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029\u202a-\u202e\u2066-\u2069]")
NODE_TYPE = re.compile(r"[A-Z][A-Za-z0-9]*")


@dataclass(frozen=True, slots=True)
class Issue:
    """One refused value: where (a dotted field path) and what is wrong with it."""

    path: str
    message: str

    def __str__(self) -> str:
        return f"{self.path}: {self.message}" if self.path else self.message


class InputRejected(ValueError):
    """Input that breaks the policy; ``issues`` name each field and problem."""

    def __init__(self, issues: list[Issue]) -> None:
        self.issues = issues
        super().__init__("; ".join(str(i) for i in issues))


def max_depth() -> int:
    """The nesting limit in force (``configure`` sets it from the settings)."""
    return _limits["max_depth"]


def configure(*, max_depth: int) -> None:
    """Set the nesting limit (from ``Settings.input_max_depth``, by the engine)."""
    if not 2 <= max_depth <= 200:
        raise ValueError(f"input_max_depth must be in [2, 200], got {max_depth}")
    _limits["max_depth"] = max_depth


NESTED_PROGRAM = ("program is nested too deeply: flatten it (name the inner parts with "
                  "definitions)")


def answer_problem(exc: Exception) -> str:
    """The limit an answer broke when it could not be written as JSON (``orjson``'s error)."""
    text = str(exc)
    if "ecursion" in text:
        return ("the answer is nested too deeply to write as JSON (about 250 levels); "
                "flatten the program's values")
    if "64-bit" in text or "nteger" in text:
        return "the answer holds an integer beyond 64 bits; keep numbers within 64 bits"
    return f"the answer cannot be written as JSON: {text}"


def text_problem(text: str) -> str | None:
    """Why ``text`` is not valid Unicode text (a lone surrogate), or None."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError as exc:
        return (f"not valid Unicode: a lone surrogate U+{ord(text[exc.start]):04X} at "
                f"character {exc.start}; send UTF-8 text (characters beyond U+FFFF as one "
                "code point, or as a surrogate pair such as \\ud83d\\ude00)")
    return None


def name_problem(text: str, what: str = "a handle") -> str | None:
    """Why ``text`` cannot be a handle, ref, type or source (one line of printable text)."""
    problem = text_problem(text)
    if problem is not None:
        return problem
    found = _CONTROL.search(text)
    if found is not None:
        return (f"{what} cannot contain the control character U+{ord(found.group()):04X} (at "
                f"character {found.start()}); use one line of printable text")
    return None


def node_type_problem(name: str) -> str | None:
    """Why ``name`` is not a node type (CamelCase: a capital letter, then letters and digits)."""
    if NODE_TYPE.fullmatch(name):
        return None
    return (f"node type {name!r} must be CamelCase (a capital letter, then letters and "
            "digits), e.g. 'PointCloud'")


def json_issues(value: Any, path: str = "", *, depth: int | None = None) -> list[Issue]:
    """Every way ``value`` (parsed JSON, or a dict from a Python caller) breaks the policy, up
    to ``MAX_ISSUES``; an empty list when it is fine. Iterative: any depth is safe to walk.

    O(size of value). Fast path for good input (bulk feeds such as WordNet's): orjson, in C,
    writes the value or fails on any lone surrogate, 64-bit overflow or foreign type; then
    only containers and floats are visited. Field paths are worked out only when something
    is wrong."""
    limit = max_depth() if depth is None else depth
    try:
        orjson.dumps(value)
    except TypeError:
        return _issues(value, path, limit)
    return _issues(value, path, limit) if _shape_problem(value, limit) else []


def _shape_problem(value: Any, limit: int) -> bool:
    """Whether a value orjson could write nests past ``limit`` or holds NaN / Infinity."""
    if type(value) is not dict and type(value) is not list:
        return True  # a scalar or another container at the top: the full walk is cheap
    stack: list[tuple[Any, int]] = [(value, 0)]
    isfinite = math.isfinite
    while stack:
        item, level = stack.pop()
        if level >= limit:
            return True
        subs = item.values() if type(item) is dict else item
        for sub in subs:
            kind = type(sub)
            if kind is dict or kind is list:
                stack.append((sub, level + 1))
            elif kind is float and not isfinite(sub):
                return True
            elif kind is not str and isinstance(sub, dict | list | tuple | float):
                return True  # subclasses and tuples: let the full walk judge them
    return False


def _issues(value: Any, path: str, limit: int) -> list[Issue]:
    issues: list[Issue] = []
    stack: list[tuple[Any, str, int]] = [(value, path, 0)]
    while stack and len(issues) < MAX_ISSUES:
        item, where, level = stack.pop()
        kind = type(item)
        if kind is str:
            problem = text_problem(item)
            if problem is not None:
                issues.append(Issue(where, problem))
        elif kind is dict or kind is list or isinstance(item, dict | list | tuple):
            if level >= limit:
                issues.append(Issue(where, f"nested deeper than {limit} levels (the "
                                    "input_max_depth setting); flatten the value"))
                continue
            if isinstance(item, dict):
                for key, sub in item.items():
                    if not isinstance(key, str):
                        issues.append(Issue(where, f"object keys must be text, got {key!r}"))
                        continue
                    problem = text_problem(key)
                    sub_path = f"{where}.{key}" if where else key
                    if problem is not None:
                        issues.append(Issue(where, f"key {key!r}: {problem}"))
                        continue
                    stack.append((sub, sub_path, level + 1))
            else:
                for i, sub in enumerate(item):
                    stack.append((sub, f"{where}.{i}" if where else str(i), level + 1))
        elif kind is float:
            if not math.isfinite(item):
                issues.append(Issue(where, f"{item} is not a JSON number (NaN and Infinity "
                                    "are refused, not stored as null); send a finite number"))
        elif kind is int:
            if not _INT_MIN <= item <= _INT_MAX:
                issues.append(Issue(where, "integer out of range: at most 64 bits (send "
                                    "larger numbers as text)"))
        elif item is None or kind is bool or isinstance(item, date):
            pass  # dates: a Python caller's (orjson writes them as ISO text)
        elif isinstance(item, int | float | str):  # subclasses (IntEnum, ...): check as base
            stack.append(((float if isinstance(item, float) else int if isinstance(item, int)
                           else str)(item), where, level))
        else:
            issues.append(Issue(where, f"not a JSON value (a {kind.__name__})"))
    return issues


def check_json(value: Any, path: str = "") -> None:
    """Raise ``InputRejected`` unless ``value`` keeps the policy."""
    issues = json_issues(value, path)
    if issues:
        raise InputRejected(issues)


def _refuse_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number (NaN and Infinity are refused, not stored "
                     "as null); send a finite number")


def loads(text: str, *, check: bool = True) -> Any:
    """``json.loads`` under the policy: NaN / Infinity, integers of more than 4300 digits
    and nesting past the interpreter's stack raise ``InputRejected`` (not a stored null, a
    bare RecursionError or ValueError); with ``check`` the value is then walked with
    ``json_issues``. ``json.JSONDecodeError`` (bad syntax, line and column) passes through."""
    try:
        value = json.loads(text, parse_constant=_refuse_constant)
    except RecursionError:
        raise InputRejected([Issue("", f"nested deeper than {max_depth()} levels (the "
                                   "input_max_depth setting); flatten the value")]) from None
    except json.JSONDecodeError:
        raise
    except ValueError as exc:  # NaN / Infinity, or an integer over 4300 digits
        raise InputRejected([Issue("", str(exc))]) from None
    if check:
        check_json(value)
    return value
