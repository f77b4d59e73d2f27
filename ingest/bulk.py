"""Bulk validation of native feed dicts: the schema's answer for a large, well-formed feed
(WordNet's 2000-synset chunks) without a Python validator call per field.

Why: ``Feed.model_validate`` calls a Python function for every handle, ref, name and type of
every spec (750K specs for all of WordNet) and ``model_dump`` then copies every record; that
was most of the time of an embedded ingest. Here the same rules are checked column by column
in C-level passes: orjson for the input policy's text and number rules, ``map`` over the
specs' fields for types and ``str.isprintable`` for the characters, substring tests over all
the feed's handles and all its names at once, set operations for references and edge types,
and one level at a time over the values of ``props``.

This is a fast path, not a second schema: :func:`fast_body` returns the canonical body only
when every value is already what ``ingest.schema`` would make of it (normalized handles and
names, exact JSON types, no explicit ``media``, no ``created_at``), and ``None`` otherwise, so
the caller validates with the schema, which also words every error. The body it returns is
the one ``feed_body(validate(obj))`` gives, key for key (``tests/test_builder_fastpath.py``
checks it on WordNet slices and on generated feeds).
"""

from __future__ import annotations

import math
from itertools import chain, repeat
from operator import itemgetter
from typing import Any

from engine import input_policy as policy
from engine.kb import Encoded, encode
from engine.normalize import name_key
from ingest.schema import _registered_edge_type

_FEED_KEYS = frozenset({"source", "source_version", "source_url", "feed_type", "created_at",
                        "nodes", "edges", "props"})
_NODE_KEYS = frozenset({"ref", "handle", "name", "type", "context", "props", "media"})
_EDGE_KEYS = frozenset({"src", "type", "dst", "props"})
# Feed fields whose default ``model_dump(exclude_defaults=True)`` leaves out.
_FEED_DEFAULTS = (("source_version", ""), ("source_url", ""), ("feed_type", "generic"))

_SCALARS = frozenset({str, int, bool, type(None)})
_JSON_KINDS = _SCALARS | {float, dict, list}
_STRINGS = frozenset({str, type(None)})
# The deepest container the fast path itself uses: feed 0, nodes 1, spec 2, props 3.
_STRUCTURE_DEPTH = 4


def fast_body(obj: Any) -> dict[str, Any] | None:
    """The canonical body (``feed_body(validate(obj))``) of a well-formed native feed dict, or
    None where the schema must judge it (a problem, a value it would normalize, or a shape
    this path leaves to it). O(size of the feed), in a few passes over it."""
    encoded = fast_encoded(obj)
    return None if encoded is None else encoded.body


def fast_encoded(obj: Any) -> Encoded | None:
    """``fast_body(obj)`` with its canonical JSON, written once (the KB stores, hashes and seals
    that text), or None where the schema must judge the feed. The serializer is the last
    check: lone surrogates, integers past 64 bits and non-JSON values (in C, in orjson) send
    the feed to the schema too. Every value of ``obj`` the body leaves out is an empty
    container or a default string, so checking the body's text checks all of ``obj``."""
    body = _body(obj)
    if body is None:
        return None
    try:
        return encode(body)
    except policy.InputRejected:
        return None


def _body(obj: Any) -> dict[str, Any] | None:
    """The canonical body of ``obj`` before its serialization is checked, or None."""
    if type(obj) is not dict or not obj.keys() <= _FEED_KEYS:
        return None
    limit = policy.max_depth()
    if limit <= _STRUCTURE_DEPTH:
        return None
    source = obj.get("source")
    if type(source) is not str or not source or source != source.strip() \
            or policy.name_problem(source, "a source") is not None:
        return None
    body: dict[str, Any] = {"source": source}
    for key, default in _FEED_DEFAULTS:
        if key in obj:
            value = obj[key]
            if type(value) is not str:
                return None
            if value != default:
                body[key] = value
    if obj.get("created_at") is not None:
        return None  # a datetime: the schema parses it
    props = obj.get("props", {})
    if type(props) is not dict or not _plain([props], 1, limit):
        return None
    if props:
        body["props"] = props
    nodes = _nodes(obj.get("nodes"), limit)
    if nodes is None:
        return None
    body["nodes"], handles, names, types, refs = nodes
    edges = obj.get("edges", [])
    if type(edges) is not list:
        return None
    checked = _edges(edges, limit)
    if checked is None:
        return None
    kept, srcs, dsts, edge_types = checked
    ref_set = set(refs)
    if len(ref_set) != len(refs) or not (ref_set.issuperset(srcs) and ref_set.issuperset(dsts)):
        return None  # a repeated ref or a dangling edge end: the schema says which
    if not (_handles_ok(handles) and _names_ok(names)):
        return None
    for type_ in types:
        if policy.name_problem(type_, "a node type") or policy.node_type_problem(type_):
            return None
    for type_ in edge_types:
        try:
            _registered_edge_type(type_)
        except ValueError:
            return None
    if kept:
        body["edges"] = kept
    return body


def _nodes(specs: Any, limit: int) -> tuple[list, list, list, set, list] | None:
    """(node bodies, handle-like strings to check, names, node types, refs) or None. Every
    ref is checked as a handle (a default ``name_key`` one too), so edge ends, which must be
    refs, are then checked as well. Column by column, in C-level passes where it can."""
    if type(specs) is not list or not specs or set(map(type, specs)) != {dict}:
        return None
    keys = set(chain.from_iterable(specs))  # iterating a dict gives its keys
    if not keys <= _NODE_KEYS:
        return None
    n = len(specs)
    columns = []
    for key in ("handle", "name", "ref", "type"):
        if key not in keys:
            columns.append([None] * n)
            continue
        values = list(map(dict.get, specs, repeat(key)))
        if not set(map(type, values)) <= _STRINGS:
            return None
        if None in values and \
                sum(map(dict.__contains__, specs, repeat(key))) != n - values.count(None):
            return None  # a field given as null: the schema judges it
        columns.append(values)
    hs, ns, rs, ts = columns
    handles = [h for h in hs if h is not None] if None in hs else hs
    names = [x for x in ns if x is not None] if None in ns else ns
    if len(handles) == n and rs.count(None) == n:
        refs = hs  # every spec exact: each ref is its handle (the schema's default)
    else:
        if any(h is None and x is None for h, x in zip(hs, ns, strict=True)):
            return None  # neither handle nor name
        refs = [r if r is not None else h if h is not None else name_key(x)
                for r, h, x in zip(rs, hs, ns, strict=True)]
        handles = handles + [r for r, h in zip(refs, hs, strict=True) if r is not h]
    contexts = [s["context"] for s in specs if "context" in s] if "context" in keys else []
    props = [s["props"] for s in specs if "props" in s] if "props" in keys else []
    if not (set(map(type, contexts)) <= {list}
            and set(map(type, chain.from_iterable(contexts))) <= {str}
            and set(map(type, props)) <= {dict} and _plain(props, 3, limit)):
        return None
    media = [s["media"] for s in specs if "media" in s] if "media" in keys else []
    if any(type(m) is not list or m for m in media):
        return None  # media references: the schema checks each
    if all(contexts) and all(props) and not media:
        bodies = [{**s, "ref": r} for s, r in zip(specs, refs, strict=True)]
    else:  # leave out what the schema's body leaves out: empty context, props, media
        bodies = [{**{k: v for k, v in s.items() if v or k not in _EMPTY_DEFAULTS}, "ref": r}
                  for s, r in zip(specs, refs, strict=True)]
    return bodies, handles, names, set(ts) - {None}, refs


_EMPTY_DEFAULTS = frozenset({"context", "props", "media"})


def _edges(specs: list, limit: int) -> tuple[list, list[str], list[str], set[str]] | None:
    """(edge bodies, their sources, their destinations, edge types) or None. The ends as
    lists: testing them against the refs needs no set of them."""
    if not specs:
        return [], [], [], set()
    if set(map(type, specs)) != {dict}:
        return None
    keys = set(chain.from_iterable(specs))  # iterating a dict gives its keys
    if not keys <= _EDGE_KEYS:
        return None
    try:
        srcs = list(map(itemgetter("src"), specs))
        dsts = list(map(itemgetter("dst"), specs))
        types = list(map(itemgetter("type"), specs))
    except KeyError:
        return None
    if not set(map(type, chain(srcs, dsts, types))) <= {str}:
        return None
    props = [e["props"] for e in specs if "props" in e] if "props" in keys else []
    if not set(map(type, props)) <= {dict} or not _plain(props, 3, limit):
        return None
    if not all(props):  # leave out empty props, as the schema's body does
        specs = [e if e.get("props", True) else {"src": e["src"], "type": e["type"],
                                                  "dst": e["dst"]} for e in specs]
    return specs, srcs, dsts, set(types)


def _plain(dicts: list[dict], level: int, limit: int) -> bool:
    """Whether every value under ``dicts`` (at nesting ``level``) is an exact JSON type,
    finite, and nested within ``limit``: the input policy's rules that orjson lets by. One
    level at a time, its dicts and its lists apart, each in C-level passes."""
    lists: list[list] = []
    while dicts or lists:
        if level >= limit:
            return False
        values = list(chain(chain.from_iterable(map(dict.values, dicts)),
                            chain.from_iterable(lists)))
        kinds = set(map(type, values))
        if not kinds <= _JSON_KINDS:
            return False  # tuples, subclasses, dates, ...: the policy's full walk judges them
        if float in kinds and not all(map(math.isfinite, [v for v in values if type(v) is float])):
            return False
        dicts = [v for v in values if type(v) is dict] if dict in kinds else []
        lists = [v for v in values if type(v) is list] if list in kinds else []
        level += 1
    return True


def _handles_ok(strings: list[str]) -> bool:
    """Whether each string is a handle as ``normalize_handle`` leaves it and as the policy
    takes it: not empty; printable (``str.isprintable``: no control, format or separator
    character, so no whitespace but ' ', a little stricter than the policy); no ' ', no '__'."""
    if not all(strings) or not all(map(str.isprintable, strings)):
        return False
    joined = "\x00".join(strings)
    return " " not in joined and "__" not in joined


def _names_ok(names: list[str]) -> bool:
    """Whether each name is as ``collapse_spaces`` leaves it and the policy takes it: not
    empty, printable, single spaces between words only."""
    if not all(names) or not all(map(str.isprintable, names)):
        return False
    joined = "\x00".join(names)
    return ("  " not in joined and "\x00 " not in joined and " \x00" not in joined
            and not joined.startswith(" ") and not joined.endswith(" "))
