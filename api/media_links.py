"""Media links in RQL answers: each node value that names media keys also gets, per key, its
MIME type, size and the URLs that download it (the body GET /media/{key}/link answers).

Why at the API edge and not in the interpreter: the interpreter's answer is the same on every
graph store, in the slow lane and offline, and knows nothing of the media store; URLs (a
presigned one on S3) belong to the deployment that serves the answer. So the answer's JSON is
read back here only when it holds a node with media (a byte search decides that, so the
answers without media cost nothing), and each node gains ``media_links`` beside its ``media``
keys, which stay as they were.

Media never change (the key is their sha256), so a key's size and type are looked up once and
kept (``CACHE_KEYS`` of them per server); a presigned URL is reused while it has more than
half of its lifetime left. At most ``MAX_KEYS`` distinct keys are linked per answer; past that
(or with ``media_links: false`` in the request) nodes keep only their keys and the answer says
``media_links_truncated``.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import orjson

from engine.media import MediaError, MediaNotFound, MediaStore

__all__ = ["CACHE_KEYS", "MAX_KEYS", "link_answer", "link_of", "nodes_with_media",
           "with_media_links"]

CACHE_KEYS = 50_000  # distinct keys whose size / type a server keeps (about 200 B each)
MAX_KEYS = 2_000  # distinct keys linked in one answer (an S3 HEAD each the first time)
LOOKUPS_AT_ONCE = 8  # store look-ups run side by side for an answer with more keys
_LOCK = threading.Lock()
_MARK = b'"media":["'  # orjson writes no spaces: a node with at least one media key


def link_of(media: MediaStore, key: str, *, presign_expires_s: float = 3600.0,
            cache: OrderedDict[str, Any] | None = None) -> dict[str, Any]:
    """The link of one stored medium: ``{key, size, mime, url, thumbnail_url, direct_url}``
    (``url``: the API's download path; ``direct_url``: presigned on S3, null on the file
    store). Raises ``MediaNotFound`` / ``MediaError`` from the store."""
    from api.thumbnails import IMAGE_TYPES  # (the client imports this module: no FastAPI)

    now = time.monotonic()
    hit = _cached(cache, key, now, presign_expires_s)
    if hit is not None:
        return hit
    obj, direct = media.link(key)
    image = obj.mime.split(";", 1)[0].strip().lower() in IMAGE_TYPES
    out = {"key": obj.key, "size": obj.size, "mime": obj.mime, "url": f"/media/{obj.key}",
           "thumbnail_url": f"/media/{obj.key}/thumbnail" if image else None,
           "direct_url": direct if direct and direct.startswith("http") else None}
    if cache is not None:
        with _LOCK:
            cache[key] = {**out, "_at": now}
            if len(cache) > CACHE_KEYS:
                cache.popitem(last=False)
    return out


def _cached(cache: OrderedDict[str, Any] | None, key: str, now: float,
            presign_expires_s: float) -> dict[str, Any] | None:
    """The cached link of ``key`` if it is still good (a presigned URL: half its life left)."""
    if cache is None:
        return None
    with _LOCK:  # request threads share the cache
        hit = cache.get(key)
        if hit is None or (hit["direct_url"] is not None
                           and now - hit["_at"] >= presign_expires_s / 2):
            return None
        cache.move_to_end(key)
    return {k: v for k, v in hit.items() if k != "_at"}


def nodes_with_media(value: Any) -> list[dict[str, Any]]:
    """Every node value (at any depth: lists, records, maps, paths) with media keys."""
    out, stack = [], [value]
    while stack:
        v = stack.pop()
        if isinstance(v, list):
            stack.extend(reversed(v))
        elif isinstance(v, dict):
            if v.get("kind") == "node" and v.get("media"):
                out.append(v)
            stack.extend(x for x in v.values() if isinstance(x, (list, dict)))
    return out


def link_answer(answer: dict[str, Any], media: MediaStore, *, presign_expires_s: float = 3600.0,
                cache: OrderedDict[str, Any] | None = None, max_keys: int = MAX_KEYS) -> int:
    """Add ``media_links`` to each node of ``answer["result"]`` that has media (in place);
    the number of distinct keys linked. A key the store lacks gets ``{key, missing: true}``;
    a store that fails gets ``{key, error}`` (the answer itself still stands)."""
    chosen: list[tuple[dict[str, Any], list[str]]] = []
    wanted: dict[str, None] = {}  # distinct keys, in answer order
    truncated = False
    for node in nodes_with_media(answer.get("result")):
        keys = [k for k in node["media"] if isinstance(k, str)]
        new = {k: None for k in keys if k not in wanted}
        if len(wanted) + len(new) > max_keys:
            truncated = True
            continue
        wanted.update(new)
        chosen.append((node, keys))

    def one(k: str) -> dict[str, Any]:
        try:
            return link_of(media, k, presign_expires_s=presign_expires_s, cache=cache)
        except MediaNotFound:
            return {"key": k, "missing": True}
        except MediaError as exc:  # S3 down, a bad key: say so, keep the answer
            return {"key": k, "error": str(exc)}

    now = time.monotonic()
    links: dict[str, dict[str, Any]] = {}
    for k in wanted:
        hit = _cached(cache, k, now, presign_expires_s)
        if hit is not None:
            links[k] = hit
    todo = [k for k in wanted if k not in links]
    if len(todo) > LOOKUPS_AT_ONCE:  # keys not cached cost a request each on S3: overlap them
        with ThreadPoolExecutor(LOOKUPS_AT_ONCE, thread_name_prefix="media-links") as pool:
            links.update(zip(todo, pool.map(one, todo), strict=True))
    else:
        links.update((k, one(k)) for k in todo)
    for node, keys in chosen:
        node["media_links"] = [links[k] for k in keys]
    if truncated:
        answer["media_links_truncated"] = True
    return len(links)


def with_media_links(body: bytes, service: Any) -> bytes:
    """The answer JSON ``body`` with media links (``service``: api.service.Service, for its
    media store, settings and cache); the same bytes when no node in it has media. Blocking
    (an S3 request per key not seen before): call it off the event loop."""
    if _MARK not in body:
        return body
    answer = orjson.loads(body)
    cache = service.cache.setdefault("media_links", OrderedDict())
    n = link_answer(answer, service.media, cache=cache,
                    presign_expires_s=float(service.settings.s3_presign_expires_s))
    return orjson.dumps(answer, option=orjson.OPT_NON_STR_KEYS) if n or \
        answer.get("media_links_truncated") else body
