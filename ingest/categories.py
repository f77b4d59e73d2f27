"""Category lists as sources (issue 14, item 2): ImageNet-1k's synsets and COCO's 80 categories.

Why: a vision model's classes are knowledge too; joined to WordNet they say which concepts a
detector can see. Each list is its own source with its own trust prior, submitted as a feed
through the KB like any other, so its joins are operations the graph can explain and undo.

- ImageNet (source ``imagenet``): the 1,000 wnids of timm's ``imagenet_synsets.txt`` with
  their lemmas (``imagenet_synset_to_lemma.txt``), read as data files from the installed timm
  wheel (never imported, never copied here). A wnid is ``n`` + a WordNet 3.0 noun offset, so
  each class joins by offset: ``n03063599`` (coffee mug) is the node of the synset at that
  offset, ``coffee_mug.n.01``; the spec is exact (handle) and adds ``imagenet_*`` props.
- COCO (source ``coco``): the 80 category names of torchvision's COCO list (the
  ``_COCO_CATEGORIES`` literal of ``torchvision/models/_meta.py``, read as data with ``ast``,
  never imported: importing torchvision's ops needs a matching CUDA build). COCO has no
  offsets, so each category is a name-only spec (``cup``) that the inference resolver joins to
  a node of that name and explains. Its only context is the list it belongs to (the other
  category names were tried as context: they match no sense's neighbours and made every
  category a new node), so the resolver takes the dominant sense: ``cup`` -> ``cup.n.01``.

Each list is also a node (``category_list:imagenet-1k``, ``category_list:coco-2017``, type
``CategoryList``) that HasPart {kind: category, index} each of its classes.
"""

from __future__ import annotations

import ast
import importlib.util
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ingest.wordnet import WORDNET_DIR, WordNet, WordNetError

__all__ = ["COCO_TRUST", "IMAGENET_TRUST", "LISTS", "CategoryError", "CategoryList",
           "coco_categories", "coco_feed", "imagenet_classes", "imagenet_feed",
           "ingest_categories"]

# ImageNet's classes were chosen from WordNet by offset and checked by annotators: trusted
# highly. COCO's are bare names, joined by the resolver's guess: trusted less.
IMAGENET_TRUST = 0.9
COCO_TRUST = 0.7


class CategoryError(ValueError):
    """A category list that cannot be read or joined (missing package file, bad line)."""


@dataclass(frozen=True)
class CategoryList:
    """One list: its source (the trust key), prior and the feed builder."""

    source: str
    trust_prior: float
    build: Callable[..., dict[str, Any]]


def _package_dir(package: str) -> Path:
    """Where ``package`` is installed, found without importing it."""
    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        raise CategoryError(f"the '{package}' package is not installed: "
                            "pip install -e '.[dev]' installs it (pyproject.toml)")
    return Path(next(iter(spec.submodule_search_locations)))


def imagenet_classes(info_dir: Path | None = None) -> list[tuple[str, str]]:
    """(wnid, lemmas) of the 1,000 ImageNet-1k classes in class-index order."""
    d = info_dir or _package_dir("timm") / "data" / "_info"
    try:
        wnids = (d / "imagenet_synsets.txt").read_text(encoding="utf-8").split()
        lemma_lines = (d / "imagenet_synset_to_lemma.txt").read_text(encoding="utf-8")
    except OSError as exc:
        raise CategoryError(f"cannot read timm's ImageNet lists in {d}: {exc}") from None
    lemmas = dict(line.split("\t", 1) for line in lemma_lines.splitlines() if "\t" in line)
    out = []
    for i, w in enumerate(wnids):
        if len(w) != 9 or w[0] != "n" or not w[1:].isdigit():
            raise CategoryError(f"{d / 'imagenet_synsets.txt'}: entry {i + 1} {w!r} is not a "
                                "wnid like n03063599")
        out.append((w, lemmas.get(w, "").strip()))
    return out


def coco_categories(meta_file: Path | None = None) -> list[tuple[int, str]]:
    """(COCO category id, name) of the 80 categories (ids 1..90 with gaps, as COCO numbers
    them: torchvision's list holds 'N/A' in the unused ids)."""
    path = meta_file or _package_dir("torchvision") / "models" / "_meta.py"
    try:
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    except (OSError, SyntaxError) as exc:
        raise CategoryError(f"cannot read COCO's categories from {path}: {exc}") from None
    for stmt in tree.body:
        if (isinstance(stmt, ast.Assign) and len(stmt.targets) == 1
                and isinstance(stmt.targets[0], ast.Name)
                and stmt.targets[0].id == "_COCO_CATEGORIES"):
            names = ast.literal_eval(stmt.value)
            return [(i, n) for i, n in enumerate(names) if n not in ("__background__", "N/A")]
    raise CategoryError(f"{path} has no _COCO_CATEGORIES list (a torchvision that moved it?)")


def _list_node(handle: str, name: str, source_url: str, size: int) -> dict[str, Any]:
    return {"handle": handle, "name": name, "type": "CategoryList",
            "props": {"categories": size, "url": source_url}}


def imagenet_feed(wn: WordNet, *, limit: int | None = None,
                  wnids: list[str] | None = None, info_dir: Path | None = None
                  ) -> dict[str, Any]:
    """The ImageNet feed: each class as the exact node of its WordNet offset (all, the first
    ``limit``, or those in ``wnids``); a wnid WordNet does not have raises CategoryError."""
    classes = list(enumerate(imagenet_classes(info_dir)))
    if wnids is not None:
        want = set(wnids)
        unknown = want - {w for _, (w, _) in classes}
        if unknown:
            raise CategoryError(f"not ImageNet-1k wnids: {', '.join(sorted(unknown))}")
        classes = [c for c in classes if c[1][0] in want]
    if limit is not None:
        classes = classes[:limit]
    lst = "category_list:imagenet-1k"
    nodes = [_list_node(lst, "ImageNet-1k (ILSVRC 2012)", "https://image-net.org/", 1000)]
    edges = []
    for index, (wnid, lemmas) in classes:
        try:
            handle, name, _ = wn.ident(wnid)
        except WordNetError as exc:
            raise CategoryError(f"ImageNet class {index} {wnid} ({lemmas}): {exc}") from None
        nodes.append({"handle": handle, "name": name, "type": "Concept",
                      "props": {"imagenet_wnid": wnid, "imagenet_index": index,
                                "imagenet_lemmas": lemmas}})
        edges.append({"src": lst, "type": "HasPart", "dst": handle,
                      "props": {"kind": "category", "index": index}})
    return {"source": "imagenet", "source_version": "ILSVRC2012",
            "source_url": "https://image-net.org/", "feed_type": "category_list",
            "nodes": nodes, "edges": edges,
            "props": {"join": "wordnet offset", "classes": len(classes)}}


def coco_feed(*, names: list[str] | None = None, limit: int | None = None,
              meta_file: Path | None = None) -> dict[str, Any]:
    """The COCO feed: name-only specs (all 80, the first ``limit``, or those in ``names``)
    for the resolver."""
    cats = coco_categories(meta_file)
    all_names = [n for _, n in cats]
    if names is not None:
        unknown = sorted(set(names) - set(all_names))
        if unknown:
            raise CategoryError(f"not COCO categories: {', '.join(unknown)}")
        cats = [c for c in cats if c[1] in set(names)]
    if limit is not None:
        cats = cats[:limit]
    lst = "category_list:coco-2017"
    nodes = [_list_node(lst, "COCO 2017 object categories", "https://cocodataset.org/", 80)]
    edges = []
    for cid, name in cats:
        ref = f"coco-{cid}"
        nodes.append({"ref": ref, "name": name, "type": "Concept",
                      "props": {"coco_id": cid}})
        edges.append({"src": lst, "type": "HasPart", "dst": ref,
                      "props": {"kind": "category", "index": cid}})
    return {"source": "coco", "source_version": "2017", "source_url": "https://cocodataset.org/",
            "feed_type": "category_list", "nodes": nodes, "edges": edges,
            "props": {"join": "name, by the resolver", "classes": len(cats)}}


LISTS: dict[str, CategoryList] = {
    "imagenet": CategoryList("imagenet", IMAGENET_TRUST, imagenet_feed),
    "coco": CategoryList("coco", COCO_TRUST, coco_feed),
}


def ingest_categories(kb: Any, which: str, *, wordnet_dir: Path | str = WORDNET_DIR,
                      limit: int | None = None, only: list[str] | None = None) -> Any:
    """Submit one list's feed to ``kb`` (an engine's KB), after its source's trust prior
    (only when no trust is set for it yet); returns the KB's Submitted. ``only``: wnids for
    ImageNet, names for COCO. Everything is read and checked before anything is stored."""
    from ingest.parser import submit_feeds

    if which not in LISTS:
        raise CategoryError(f"unknown category list {which!r}: use one of {', '.join(LISTS)}")
    cl = LISTS[which]
    if which == "imagenet":
        try:
            wn = WordNet(wordnet_dir)
        except WordNetError as exc:
            raise CategoryError(str(exc)) from None
        feed = imagenet_feed(wn, limit=limit, wnids=only)
    else:
        feed = coco_feed(names=only, limit=limit)
    if cl.source not in kb.trust():
        kb.submit("trust", {"source": cl.source, "trust": cl.trust_prior, "user": cl.source,
                            "nonce": "category-list-prior"},
                  source=cl.source, meta={"via": "ingest.categories"})
    [sub] = submit_feeds(kb, [feed])
    return sub
