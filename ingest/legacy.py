"""The legacy RoboBrain feed format, converted to the native one so old partner feeds load as
the original RoboBrain (2014-16: its Client's README, its Backend's feed inserter) accepted
them.

A legacy feed is a sentence with ``#hashtags`` (a hashtag ends at a space or '.'), edges in
``graphStructure`` as ``"edge_type: #i -> #j"`` over hashtag indexes (a leading ``#`` on the
type, as the Backend's own sample wrote ``#same_synset: #0 -> #1``, is accepted), and media
files tied to hashtags by ``mediamap`` (``"#0#1"``). Hashtags carry no identity but their
name, so they become name-only node specs. As in the original:

- a ``#$word`` hashtag names a media item: the file that ``mediamap`` ties to it becomes that
  node's own media (the node is the media node, typed by ``mediatype``, with its MIME type);
  a media file tied to no ``#$`` hashtag becomes a media node of its own, with a HasMedia
  edge from each hashtag it is tied to;
- ``nodeProps`` / ``edgeProps`` (``{"0": {...}}`` by hashtag / graphStructure index, as the
  PlanIt feeds carry their parameters) become node and edge props;
- ``source_text``, ``source_url`` and ``keywords`` are the provenance of every edge of the
  feed: the document's source, back pointer and keywords, shown as each edge's evidence.

Legacy edge names map through one table (``engine.model.LEGACY_EDGE_TYPES``); a name that
maps to another type keeps its own name in the edge's ``legacy_type`` prop. A field the
format does not know is kept in the feed's props under ``fields``: nothing is dropped.
"""

from __future__ import annotations

import re
from typing import Any

from engine.model import UnknownEdgeType, legacy_edge_type
from engine.normalize import display_name, name_key
from ingest.errors import FeedIssue

LEGACY_KEYS = {"graphStructure", "feedtype", "text"}
FORMAT_FIELDS = {"feedtype", "text", "source_text", "source_url", "mediashow", "media",
                 "mediatype", "keywords", "mediamap", "graphStructure", "nodeProps",
                 "edgeProps"}
# A hashtag ends at a space, '.' or another '#'; trailing punctuation of the sentence
# ("#cup, #mug and #plate;") is not part of it.
_HASHTAG = re.compile(r"#(\$?)([^\s.#]*[^\s.#,;:!?'\")\]}])")
_TYPE_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_.\-]*\Z")
_ENDS = re.compile(r"^#\s*(\d+)\s*-+>\s*#\s*(\d+)\Z")
_MEDIAMAP = re.compile(r"#(\d+)")


def is_legacy(obj: dict[str, Any]) -> bool:
    return "nodes" not in obj and bool(LEGACY_KEYS & obj.keys())


def parse_structure(entry: Any, path: str) -> tuple[str, int, int] | FeedIssue:
    """``(edge type, i, j)`` of one graphStructure entry, or the issue naming the bad part."""
    form = "'edge_type: #i -> #j'"
    if not isinstance(entry, str):
        return FeedIssue(path, f"expected a string {form}, got {type(entry).__name__}")
    if ":" not in entry:
        return FeedIssue(path, f"missing ':' after the edge type: expected {form}, "
                               f"got {entry!r}")
    head, _, tail = entry.partition(":")
    name = head.strip().lstrip("#").strip()
    if not name:
        return FeedIssue(path, f"the edge type before ':' is empty: expected {form}")
    if not _TYPE_NAME.match(name):
        return FeedIssue(path, f"edge type {name!r}: use letters, digits, '_', '-' or '.' "
                               f"(e.g. 'can_use')")
    ends = _ENDS.match(tail.strip())
    if ends is None:
        return FeedIssue(path, f"after '{name}:', expected '#i -> #j' (hashtag indexes, "
                               f"from 0), got {tail.strip()!r}")
    return name, int(ends.group(1)), int(ends.group(2))


def _props_by_index(obj: dict[str, Any], field: str, count: int, what: str,
                    issues: list[FeedIssue]) -> dict[int, dict[str, Any]]:
    """``nodeProps`` / ``edgeProps``: index (a string, as the original wrote it) -> props."""
    value = obj.get(field)
    if value is None:
        return {}
    if not isinstance(value, dict):
        issues.append(FeedIssue(field, f"expected an object {{\"0\": {{...}}}} by {what} "
                                       f"index, got {type(value).__name__}"))
        return {}
    out: dict[int, dict[str, Any]] = {}
    for key, props in value.items():
        path = f"{field}.{key}"
        if not str(key).isdigit() or int(key) >= count:
            issues.append(FeedIssue(path, f"no {what} #{key}: the feed has {count} "
                                          f"({what} indexes 0..{count - 1})"))
            continue
        if not isinstance(props, dict):
            issues.append(FeedIssue(path, f"expected an object of props, got "
                                          f"{type(props).__name__}"))
            continue
        out[int(key)] = props
    return out


def _node_type(kind: str, default: str) -> str:
    camel = "".join(p[:1].upper() + p[1:].lower() for p in re.split(r"[_\s-]+", kind) if p)
    return camel if camel and camel[0].isalpha() else default


def legacy_to_native(obj: dict[str, Any]) -> tuple[dict[str, Any], list[FeedIssue]]:
    """The native feed dict for a legacy feed, and the problems found (empty when valid)."""
    issues: list[FeedIssue] = []

    def field(name: str, kind: type, default: Any) -> Any:
        value = obj.get(name, default)
        if not isinstance(value, kind):
            issues.append(FeedIssue(name, f"expected {kind.__name__}, got {type(value).__name__}"))
            return default
        return value

    text = field("text", str, "")
    structure = obj.get("graphStructure", [])
    if isinstance(structure, str):  # the Backend joined the list with commas
        structure = [s for s in structure.split(",") if s.strip()]
    elif not isinstance(structure, list):
        issues.append(FeedIssue("graphStructure", f"expected list, got "
                                                  f"{type(structure).__name__}"))
        structure = []
    media = field("media", list, [])
    mediamap = field("mediamap", list, [])
    mediatype = field("mediatype", list, [])
    mediashow = field("mediashow", list, [])
    keywords = obj.get("keywords", [])
    if isinstance(keywords, str):  # the Backend joined lists with commas
        keywords = [k.strip() for k in keywords.split(",") if k.strip()]
    elif not isinstance(keywords, list):
        issues.append(FeedIssue("keywords", f"expected list, got {type(keywords).__name__}"))
        keywords = []
    if "text" not in obj:
        issues.append(FeedIssue("text", "missing field: the sentence with #hashtags"))

    tags = _HASHTAG.findall(text)
    if not tags and "text" in obj:
        issues.append(FeedIssue("text", "no #hashtags: a legacy feed names its nodes as #words"))
    node_props = _props_by_index(obj, "nodeProps", len(tags), "hashtag", issues)
    edge_props = _props_by_index(obj, "edgeProps", len(structure), "graphStructure entry",
                                 issues)

    # Which media file each #$ hashtag is (the first one mediamap ties to it).
    tied = [{int(j) for j in _MEDIAMAP.findall(str(m))} for m in mediamap]
    media_of = {i: next((k for k, t in enumerate(tied) if i in t and k < len(media)), None)
                for i, (is_media, _) in enumerate(tags) if is_media}

    nodes: list[dict[str, Any]] = []
    by_ref: dict[str, dict[str, Any]] = {}
    refs: list[str] = []
    for i, (is_media, word) in enumerate(tags):
        ref = name_key(word)
        if ref in by_ref and by_ref[ref]["is_media"] != bool(is_media):
            ref = f"${ref}" if is_media else f"{ref}.concept"  # #cup and #$cup: two nodes
        refs.append(ref)
        spec = by_ref.get(ref)
        if spec is None:  # the same hashtag twice is the same node
            spec = by_ref[ref] = {"ref": ref, "name": display_name(word),
                                  "type": "Media" if is_media else "Concept",
                                  "is_media": bool(is_media)}
            k = media_of.get(i)
            if k is not None and isinstance(media[k], str) and media[k].strip():
                kind = str(mediatype[k]) if k < len(mediatype) else "Image"
                spec["type"] = _node_type(kind, "Media")
                spec["media"] = [_media_ref(media[k], k, mediashow)]
                _keep_path(spec, media[k])
            nodes.append(spec)
        if i in node_props:
            spec.setdefault("props", {}).update(node_props[i])
    for spec in nodes:
        del spec["is_media"]

    edges: list[dict[str, Any]] = []
    for i, entry in enumerate(structure):
        path = f"graphStructure.{i}"
        got = parse_structure(entry, path)
        if isinstance(got, FeedIssue):
            issues.append(got)
            continue
        name, a, b = got
        try:
            etype = legacy_edge_type(name)
        except UnknownEdgeType as exc:
            issues.append(FeedIssue(path, str(exc)))
            continue
        bad = [x for x in (a, b) if x >= len(refs)]
        if bad:
            issues.append(FeedIssue(path, f"dangling node reference #{bad[0]}: the text has "
                                          f"{len(refs)} hashtag(s), #0..#{len(refs) - 1}"))
            continue
        edge: dict[str, Any] = {"src": refs[a], "type": etype, "dst": refs[b]}
        props = dict(edge_props.get(i, {}))
        if name_key(name).replace("_", "") != etype.lower():
            props["legacy_type"] = name
        if props:
            edge["props"] = props
        edges.append(edge)

    for name, values in (("mediamap", mediamap), ("mediatype", mediatype)):
        if values and len(values) != len(media):
            issues.append(FeedIssue(name, f"has {len(values)} entries but media has {len(media)}"))
    for k, filename in enumerate(media):
        path = f"media.{k}"
        if not isinstance(filename, str) or not filename.strip():
            issues.append(FeedIssue(path, "expected a file name"))
            continue
        targets = tied[k] if k < len(tied) else set()
        for j in sorted(targets):
            if j >= len(refs):
                issues.append(FeedIssue(f"mediamap.{k}", f"dangling node reference #{j}"))
        if any(tags[j][0] for j in targets if j < len(tags)):
            continue  # tied to a #$ hashtag: that node is this media (as in the original)
        kind = str(mediatype[k]) if k < len(mediatype) else "Image"
        base = _basename(filename)
        ref = f"media:{base}"
        spec = {"ref": ref, "handle": ref, "name": base, "type": _node_type(kind, "Media"),
                "media": [_media_ref(filename, k, mediashow)]}
        _keep_path(spec, filename)
        nodes.append(spec)
        for j in sorted(t for t in targets if t < len(refs)):
            edges.append({"src": refs[j], "type": "HasMedia", "dst": ref})

    props: dict[str, Any] = {"text": text, "keywords": keywords, "format": "legacy"}
    extra = {k: v for k, v in obj.items() if k not in FORMAT_FIELDS}
    if extra:
        props["fields"] = extra  # the original Backend's bookkeeping (_id, username, ...)
    feed = {
        "source": obj.get("source_text") or "legacy",
        "source_url": obj.get("source_url") or "",
        "feed_type": obj.get("feedtype") or "generic",
        "nodes": nodes,
        "edges": edges,
        "props": props,
    }
    return feed, issues


def _basename(path: str) -> str:
    """The file name of a media path (the original client sent local paths, ``/home/...``,
    and named the media node by its file name)."""
    return re.split(r"[/\\]", path.strip())[-1] or path.strip()


def _keep_path(spec: dict[str, Any], path: str) -> None:
    """Keep the path the feed gave, when it is more than the file name (as the original kept
    ``mediapath``)."""
    if _basename(path) != path.strip():
        spec.setdefault("props", {})["mediapath"] = path


def _media_ref(filename: str, k: int, mediashow: list[Any]) -> dict[str, Any]:
    """A media reference by file name (looked up in ``--media-dir``); its MIME type is found
    when the file is uploaded (from its content, else its name: engine.media.detect_mime)."""
    show = str(mediashow[k]).lower() != "false" if k < len(mediashow) else True
    return {"uri": _basename(filename), "show": show}
