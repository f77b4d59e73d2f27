"""The knowledge parser: reads feeds (native or legacy; JSON, JSON arrays or JSON Lines),
validates and normalizes them, and stamps the metadata the KB keeps with each document."""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from engine import input_policy as policy
from engine.kb import KB, Encoded, Submitted, canonical_json
from engine.perf import gc_paused
from ingest.bulk import fast_encoded
from ingest.errors import FeedError, FeedIssue
from ingest.legacy import is_legacy, legacy_to_native
from ingest.schema import POLICY_CHECKED, Feed

M = TypeVar("M", bound=BaseModel)
# In a feed document's meta: who validated the body (a label; what lets the builder skip
# validating it again is the KB's seal, ``KB.submit_many(seal=True)``, which a label is not).
VALIDATED = "ingest.parser"


class ParsedFeed:
    """A feed that passed validation: the schema's model, or, for a well-formed native feed
    checked in bulk (``ingest.bulk``), its canonical body and JSON (``encoded``), the model
    then made from that body only if someone asks for ``feed``. Why: the API and
    ``robobrain ingest`` store such a feed without a validator call per field."""

    __slots__ = ("_feed", "format", "original", "encoded")

    def __init__(self, feed: Feed | None, format: str, original: str | None,
                 encoded: Encoded | None = None) -> None:
        if feed is None and encoded is None:
            raise ValueError("a ParsedFeed needs the feed's model or its encoded body")
        self._feed = feed
        self.format = format  # "native" | "legacy"
        self.original = original  # the legacy document as received
        self.encoded = encoded

    @property
    def feed(self) -> Feed:
        """The schema's model of the feed (from the checked body, on first use)."""
        if self._feed is None:
            assert self.encoded is not None
            self._feed = validate(self.encoded.body)
        return self._feed

    def has_media(self) -> bool:
        """Whether a node references media (a bulk-checked feed never does: the schema
        checks each reference)."""
        return self._feed is not None and any(n.media for n in self._feed.nodes)

    def __repr__(self) -> str:
        return f"ParsedFeed({self.format}, {'bulk' if self._feed is None else 'schema'})"


def parse_text(text: str, *, filename: str = "<input>", bulk: bool = True
               ) -> list[ParsedFeed]:
    """All feeds in ``text``; raises FeedError (with positions) if any is invalid. ``bulk``
    off validates every feed with the schema, field by field (the reference path)."""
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
            feeds.append(parse_object(obj, bulk=bulk))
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


def parse_object(obj: Any, *, bulk: bool = True) -> ParsedFeed:
    """One feed object, native or legacy. A well-formed native feed is checked in bulk
    (``ingest.bulk``: the schema's body, without a validator call per field); any other, and
    every feed with ``bulk`` off, by the input policy and the schema, which word each error."""
    if not isinstance(obj, dict):
        raise FeedError([FeedIssue("", f"a feed is a JSON object, got {type(obj).__name__}")])
    if bulk and not is_legacy(obj):
        encoded = fast_encoded(obj)
        if encoded is not None:
            return ParsedFeed(None, "native", None, encoded)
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


def parse_file(path: Path, *, bulk: bool = True) -> list[ParsedFeed]:
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise FeedError([FeedIssue("", f"not UTF-8 text: {exc.reason} at byte {exc.start}")],
                        source=str(path)) from None
    return parse_text(text, filename=str(path), bulk=bulk)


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
        encoded = fast_encoded(item) if bulk else None
        item = (ParsedFeed(None, "native", None, encoded) if encoded is not None
                else ParsedFeed(validate(item), "native", None))
    elif isinstance(item, Feed):
        item = ParsedFeed(item, "native", None)
    if item.encoded is not None:  # its canonical JSON written once, stored as it is
        body = item.encoded.body
        meta = {"format": item.format, "source_version": body.get("source_version", ""),
                "source_url": body.get("source_url", ""),
                "feed_type": body.get("feed_type", "generic"), "validated": VALIDATED}
        return ("feed", item.encoded, body["source"], meta, item.original)
    feed = item.feed
    meta = {"format": item.format, "source_version": feed.source_version,
            "source_url": feed.source_url, "feed_type": feed.feed_type, "validated": VALIDATED}
    return ("feed", feed_body(feed), feed.source, meta, item.original)
