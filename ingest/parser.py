"""The knowledge parser: reads feeds (native or legacy; JSON, JSON arrays or JSON Lines),
validates and normalizes them, and stamps the metadata the KB keeps with each document."""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from engine import input_policy as policy
from engine.kb import KB, Submitted, canonical_json
from engine.perf import gc_paused
from ingest.bulk import fast_body
from ingest.errors import FeedError, FeedIssue
from ingest.legacy import is_legacy, legacy_to_native
from ingest.schema import POLICY_CHECKED, Feed

M = TypeVar("M", bound=BaseModel)
# In a feed document's meta: who validated the body (a label; what lets the builder skip
# validating it again is the KB's seal, ``KB.submit_many(seal=True)``, which a label is not).
VALIDATED = "ingest.parser"


@dataclass(frozen=True, slots=True)
class ParsedFeed:
    feed: Feed
    format: str  # "native" | "legacy"
    original: str | None  # the legacy document as received


def parse_text(text: str, *, filename: str = "<input>") -> list[ParsedFeed]:
    """All feeds in ``text``; raises FeedError (with positions) if any is invalid."""
    issues: list[FeedIssue] = []
    objects: list[tuple[str, Any, int | None]] = []  # (path prefix, object, line)
    try:
        data = policy.loads(text, check=False)
    except json.JSONDecodeError as exc:
        if exc.msg != "Extra data":
            raise FeedError([FeedIssue("", f"invalid JSON: {exc.msg}", exc.lineno, exc.colno)],
                            source=filename) from None
        data = None
        for lineno, line in enumerate(text.splitlines(), start=1):
            if not line.strip():
                continue
            try:
                objects.append((f"line {lineno}", policy.loads(line, check=False), lineno))
            except json.JSONDecodeError as exc:
                issues.append(FeedIssue("", f"invalid JSON: {exc.msg}", lineno, exc.colno))
            except policy.InputRejected as exc:
                issues += [FeedIssue(i.path, i.message, lineno) for i in exc.issues]
    except policy.InputRejected as exc:
        raise FeedError([FeedIssue(i.path, i.message) for i in exc.issues],
                        source=filename) from None
    if data is not None:
        if isinstance(data, list):
            objects = [(f"[{i}]", obj, None) for i, obj in enumerate(data)]
        else:
            objects = [("", data, None)]
    feeds: list[ParsedFeed] = []
    for prefix, obj, line in objects:
        try:
            feeds.append(parse_object(obj))
        except FeedError as exc:
            for issue in exc.issues:
                path = ".".join(p for p in (prefix if line is None else "", issue.path) if p)
                issues.append(FeedIssue(path, issue.message, line or issue.line, issue.column))
    if issues:
        raise FeedError(issues, source=filename)
    if not feeds:
        raise FeedError([FeedIssue("", "no feed found: the input is empty")], source=filename)
    return feeds


def check_policy(obj: Any) -> None:
    """FeedError naming each field that breaks the input policy (``engine.input_policy``)."""
    issues = policy.json_issues(obj)
    if issues:
        raise FeedError([FeedIssue(i.path, i.message) for i in issues])


def parse_object(obj: Any) -> ParsedFeed:
    """One feed object, native or legacy."""
    if not isinstance(obj, dict):
        raise FeedError([FeedIssue("", f"a feed is a JSON object, got {type(obj).__name__}")])
    check_policy(obj)
    if is_legacy(obj):
        native, issues = legacy_to_native(obj)
        if issues:
            raise FeedError(issues)
        return ParsedFeed(validate(native, checked=True), "legacy", canonical_json(obj))
    return ParsedFeed(validate(obj, checked=True), "native", None)


def validate(obj: dict[str, Any], *, checked: bool = False) -> Feed:
    """A native feed dict as a Feed, or FeedError naming each field path and problem."""
    return validate_model(Feed, obj, checked=checked)


def validate_model(model: type[M], obj: Any, *, checked: bool = False) -> M:
    """``obj`` as ``model`` (a KB document schema), or FeedError naming each field and problem:
    one rule for every document, at submission and again at the graph builder. The input
    policy is checked first (once: ``checked`` says the caller did)."""
    if not checked:
        check_policy(obj)
    try:
        return model.model_validate(obj, context={POLICY_CHECKED: True})
    except ValidationError as exc:
        raise FeedError([_issue(err) for err in exc.errors()]) from None


def _issue(err: Any) -> FeedIssue:
    path = ".".join(str(p) for p in err["loc"])
    msg = err["msg"].removeprefix("Value error, ")
    if err["type"] == "missing":
        msg = "missing field"
    elif err["type"] == "extra_forbidden":
        msg = "unknown field (check the spelling against the feed schema)"
    elif err["type"].endswith("_type") or err["type"].endswith("_parsing"):
        msg = f"wrong type: {msg} (got {type(err.get('input')).__name__})"
    return FeedIssue(path, msg)


def parse_file(path: Path) -> list[ParsedFeed]:
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise FeedError([FeedIssue("", f"not UTF-8 text: {exc.reason} at byte {exc.start}")],
                        source=str(path)) from None
    return parse_text(text, filename=str(path))


def feed_body(feed: Feed) -> dict[str, Any]:
    """The canonical document body the KB stores and the builder applies."""
    return feed.model_dump(mode="json", exclude_defaults=True)


def submit_feeds(kb: KB, feeds: Iterable[ParsedFeed | Feed | dict[str, Any]], *,
                 bulk: bool = True) -> list[Submitted]:
    """Store feeds in the KB and queue them, in one transaction (all or nothing). ``bulk``
    off validates every dict with the schema, field by field (the reference path)."""
    with gc_paused():
        return kb.submit_many([_document(item, bulk=bulk) for item in feeds], seal=True)


def _document(item: ParsedFeed | Feed | dict[str, Any], *, bulk: bool = True) -> tuple:
    """The KB document (kind, body, source, meta, original) of one feed. A dict is checked in
    bulk first (``ingest.bulk``: the same body, without a validator call per field); what
    that fast path leaves (``bulk`` off: all) is validated by the schema."""
    if isinstance(item, dict):
        body = fast_body(item) if bulk else None
        if body is not None:
            meta = {"format": "native", "source_version": body.get("source_version", ""),
                    "source_url": body.get("source_url", ""),
                    "feed_type": body.get("feed_type", "generic"), "validated": VALIDATED}
            return ("feed", body, body["source"], meta, None)
        item = ParsedFeed(validate(item), "native", None)
    elif isinstance(item, Feed):
        item = ParsedFeed(item, "native", None)
    feed = item.feed
    meta = {"format": item.format, "source_version": feed.source_version,
            "source_url": feed.source_url, "feed_type": feed.feed_type, "validated": VALIDATED}
    return ("feed", feed_body(feed), feed.source, meta, item.original)
