"""WordNet 3.0 importer: feeds from our own reader of the wndb(5WN) files
(``ingest.wordnet_db``, Debian ``wordnet-base``).

Why our own: the importer must be fast (all 117,659 synsets in seconds: plain
``str.split`` parsing, a key -> line table per data file, one loop per synset with the caches
in locals) and must map WordNet onto the edge-type registry C without a third-party library
in between. ``tests/test_wordnet_digest.py`` pins its output byte for byte.

What it yields: native feed dicts (valid ``ingest.schema.Feed``), one per chunk of synsets.

Nodes
- Synset: handle ``lemma.pos.NN`` as NLTK spells it (``dog.n.01``, ``mug.n.04``,
  ``long.s.03``, ``frump.n.01`` = dog's 2nd sense): the synset's first lemma, lower-cased; pos ``n v a s r`` (``s`` for
  adjective satellites); NN = the synset's position in that lemma's ``index.<pos>`` entry
  (satellites use ``index.adj``). Type ``Concept``, name = first lemma with spaces, props
  ``pos, offset`` (8 digits), ``lexname`` (``noun.artifact``), ``gloss`` (definition and
  examples, as in the data file: the gloss is a property, not a HasDescription node, so a
  concept is one node and a query gets its meaning without a hop), ``lemmas`` (as written,
  underscores and case kept).
- Word: one per lemma *spelling* across all parts of speech (``word:plant`` covers plant/n
  and plant/v): what a robot hears or reads is a string, not a (string, pos) pair. Lower
  case, as in the index files. Props ``forms``: irregular inflections from ``*.exc``.
  ``word -HasSense-> synset`` with props ``sense`` (the sense number within the synset's
  pos), ``count`` (tag count from ``cntlist.rev``) and ``marker`` (adjective syntactic
  marker, when there is one). Synonymy is two words with a HasSense edge to one synset.

Relations (pointer symbol -> edge). Each WordNet relation becomes one edge; a pointer whose
inverse is also stored is skipped (it would make a redundant pair):
- ``@`` -> IsTypeOf, ``@i`` -> IsTypeOf {kind: instance}; hyponyms ``~ ~i`` skipped.
- ``%p %m %s`` meronyms -> whole HasPart part {kind: part|member|substance}; the holonym
  pointers ``#p #m #s`` are their inverses and skipped (so IsHolonym is not used: it would
  restate HasPart in the same direction).
- ``;c ;r ;u`` -> InDomain {kind: topic|region|usage}; the members-of-domain ``-c -r -u``
  skipped.
- ``*`` -> Entails, ``>`` -> Causes, ``\\`` -> IsDerivedFrom {kind: pertainym} (adjective ->
  noun, adverb -> adjective), ``<`` -> IsDerivedFrom {kind: participle} (adjective -> verb).
- Symmetric pointers, stored by WordNet in both directions, become ONE edge per pair:
  ``!`` -> IsAntonymOf, ``+`` -> IsDerivedFrom {kind: derivation}, ``&`` -> SimilarTo,
  ``$`` -> SimilarTo {kind: verb_group}, ``^`` -> AlsoSee, ``=`` -> HasAttribute. The kept
  direction goes from the higher to the lower ``(pos rank, offset)`` with ranks
  ``v < n < a < s < r``: noun IsDerivedFrom verb, adverb IsDerivedFrom adjective, satellite
  SimilarTo its head, adjective HasAttribute noun (``heavy HasAttribute weight``). Query them
  undirected, ``(u) - ['IsAntonymOf'] - (v)``. A symmetric pointer nobody points back is
  kept as it is; an inverse pointer without its forward one becomes the forward edge.
- Lexical pointers (between words, not synsets) connect the two synsets and carry
  ``lemmas``: the [src lemma, dst lemma] pairs, e.g. ``bad.a.01 IsAntonymOf good.a.01``
  {lemmas: [[bad, good]]}. All pointers between one pair (from either end) merge into one
  edge; when two pointer kinds do (``\\`` and ``+``), ``kinds`` lists both.

Chunks: every edge end is a node spec of the same feed. A synset defined in another chunk
appears as a reference spec (handle, name, type, no props), so feeds can be applied in any
order; the builder merges props, so references never erase them.

``--names-only`` mode (for the inference evaluation): concept specs carry only ``name``
(first lemma), ``type`` and ``context`` (synonyms, then neighbours' names; at most
CONTEXT_MAX), no handle and no props, so "plant", "bank", "bass" are ambiguous. Each spec's
``ref`` is opaque (``wn:`` + a keyed hash of the synset), identical in every chunk, and
meaningful only inside a feed; the answer key comes out of band from ``names_only_gold``.
No Word nodes or HasSense edges in this mode: the names are the words.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from engine.perf import gc_paused
from ingest.wordnet_db import (
    ALL_POS,
    CONTEXT_MAX,
    POINTERS,
    WORDNET_DIR,
    Synset,
    WordNet,
    WordNetError,
    lex_id_field,
    parse_line,
)

__all__ = ["ALL_POS", "CONTEXT_MAX", "POINTERS", "WORDNET_DIR", "Synset", "WordNet",
           "WordNetError", "count_synsets", "counted_feeds", "iter_feeds", "names_only_gold",
           "parse_line", "wordnet_feeds"]

SOURCE = "wordnet"
SOURCE_VERSION = "3.0"
SOURCE_URL = "https://wordnet.princeton.edu/"
FEED_TYPE = "lexical"


# -- feeds ----------------------------------------------------------------------------------
def _feed(nodes: list[dict[str, Any]], edges: list[dict[str, Any]], *, synsets: int,
          chunk: int, names_only: bool) -> dict[str, Any]:
    return {
        "source": SOURCE, "source_version": SOURCE_VERSION, "source_url": SOURCE_URL,
        "feed_type": FEED_TYPE, "nodes": nodes, "edges": edges,
        "props": {"chunk": chunk, "synsets": synsets,
                  "mode": "names_only" if names_only else "exact"},
    }


def iter_feeds(wn: WordNet, *, names_only: bool = False, chunk_size: int = 2000,
               pos: Iterable[str] = ALL_POS, limit: int | None = None,
               seeds: Iterable[str] | None = None) -> Iterator[dict[str, Any]]:
    """Feeds of a slice read through ``wn`` (which keeps its caches between calls).

    Each chunk is built with the cyclic collector paused (``engine.perf.gc_paused``): a
    chunk is tens of thousands of acyclic dicts, which the collector, when on (as while the
    pipelined ingest reads), rescanned again and again while they were made
    (``bench/ingest_producer.py``). Between feeds the collector is as the caller had it."""
    if chunk_size < 1:
        raise ValueError("chunk_size must be at least 1")
    selected = wn.select(pos, limit, seeds)
    chunks = (_names_only_feeds if names_only else _exact_feeds)(wn, selected, chunk_size)
    while True:
        with gc_paused():
            feed = next(chunks, None)
        if feed is None:
            return
        yield feed


def _exact_feeds(wn: WordNet, selected: Iterable[tuple[str, str]],
                 chunk_size: int) -> Iterator[dict[str, Any]]:
    """Exact feeds: each synset's spec (handle, props), its Word specs and HasSense edges, its
    relation edges and a reference spec for each end defined elsewhere. One loop with the
    caches bound to locals: this is the inner loop of an ingest of all of WordNet."""
    counts, forms = wn.tag_counts(), wn.inflections()
    counted = {k[: k.index("%")] for k in counts if "%" in k}  # lemmas with a tag count
    idents, index = wn._ident, wn._index
    lexnames = wn.lexnames()
    edges_of, sense_key_prefix, ident = wn.edges_of, wn.sense_key_prefix, wn.ident
    nodes: dict[str, dict[str, Any]] = {}  # synset key or word handle -> spec
    edges: list[dict[str, Any]] = []
    add_edge = edges.append
    n = chunk = 0
    last_p, offsets = "", {}
    for key, line in selected:
        syn = parse_line(key, line)
        p, off, ss, num = key[0], key[1:], syn.pos, syn.lex_filenum
        if p != last_p:  # a slice runs through one pos after the other
            last_p, offsets = p, index.get(p) or wn.index(p)
        got = idents.get(key)
        if got is None:  # ident(key, syn), sharing the first lemma's sense lookup below
            first = syn.words[0]
            lemma = first.lower()
            i = offsets.get(lemma, "").find(off)
            sense = i // 9 + 1 if i >= 0 else wn.sense_number(p, lemma, off)  # raises
            got = idents[key] = (f"{lemma}.{ss}.{sense:02d}", first.replace("_", " "), ss)
        handle = got[0]
        nodes[key] = {"handle": handle, "name": got[1], "type": "Concept", "props": {
            "pos": ss, "offset": off,
            "lexname": lexnames[num] if num < len(lexnames) else str(num),
            "gloss": syn.gloss, "lemmas": syn.words}}
        # Word specs and ``word -HasSense-> synset`` edges for the lemmas of the synset.
        prefix: tuple[str, str] | None = None  # the sense keys' parts: only for tag counts
        words = syn.words
        seen: set[str] | None = set() if len(words) > 1 else None
        for word, lex_id, marker in zip(words, syn.lex_ids, syn.markers, strict=True):
            lemma = word.lower()
            if seen is not None:
                if lemma in seen:  # two spellings of one word in a synset ('Sun', 'sun')
                    continue
                seen.add(lemma)
            wh = "word:" + lemma
            if wh not in nodes:
                if lemma in forms:
                    nodes[wh] = {"handle": wh, "name": lemma.replace("_", " "), "type": "Word",
                                 "props": {"forms": forms[lemma]}}
                else:
                    nodes[wh] = {"handle": wh, "name": lemma.replace("_", " "), "type": "Word"}
            i = offsets.get(lemma, "").find(off)
            sense = i // 9 + 1 if i >= 0 else wn.sense_number(p, lemma, off)  # raises
            count = 0
            if lemma in counted:
                mid, tail = prefix = prefix or sense_key_prefix(syn)
                count = counts.get(lemma + mid + (lex_id_field(lex_id)) + tail,
                                   0)
            if marker:
                add_edge({"src": wh, "type": "HasSense", "dst": handle, "props": {
                    "sense": sense, "count": count, "marker": marker}})
            else:
                add_edge({"src": wh, "type": "HasSense", "dst": handle, "props": {
                    "sense": sense, "count": count}})
        for (a, etype, b), props in edges_of(syn).items():
            # one end is this synset (its spec is in ``nodes``); the other may need a
            # reference spec, added as the first look-up of it would add it
            other = b if a == key else a
            spec = nodes.get(other)
            if spec is None:
                h, nm, _ = idents.get(other) or ident(other)
                spec = nodes[other] = {"handle": h, "name": nm, "type": "Concept"}
            if a == key:
                src, dst = handle, spec["handle"]
            else:
                src, dst = spec["handle"], handle
            if props:
                add_edge({"src": src, "type": etype, "dst": dst, "props": props})
            else:
                add_edge({"src": src, "type": etype, "dst": dst})
        n += 1
        if n == chunk_size:
            yield _feed(list(nodes.values()), edges, synsets=n, chunk=chunk, names_only=False)
            nodes, edges, n = {}, [], 0
            add_edge = edges.append
            chunk += 1
    if n:
        yield _feed(list(nodes.values()), edges, synsets=n, chunk=chunk, names_only=False)


def _names_only_feeds(wn: WordNet, selected: Iterable[tuple[str, str]],
                      chunk_size: int) -> Iterator[dict[str, Any]]:
    """Names-only feeds: concept specs by name and context under opaque refs, no Words."""
    idents = wn._ident
    nodes: dict[str, dict[str, Any]] = {}  # synset key -> spec
    edges: list[dict[str, Any]] = []
    n = chunk = 0

    def spec(key: str, syn: Synset | None = None) -> dict[str, Any]:
        name = (idents.get(key) or wn.ident(key, syn))[1]
        return {"ref": wn.ref(key), "name": name, "type": "Concept",
                "context": wn.context(key, syn)}

    for key, line in selected:
        syn = parse_line(key, line)
        nodes[key] = spec(key, syn)
        for (a, etype, b), props in wn.edges_of(syn).items():
            sa = nodes.get(a)
            if sa is None:
                sa = nodes[a] = spec(a)
            sb = nodes.get(b)
            if sb is None:
                sb = nodes[b] = spec(b)
            e: dict[str, Any] = {"src": sa["ref"], "type": etype, "dst": sb["ref"]}
            if props:
                e["props"] = props
            edges.append(e)
        n += 1
        if n == chunk_size:
            yield _feed(list(nodes.values()), edges, synsets=n, chunk=chunk, names_only=True)
            nodes, edges, n = {}, [], 0
            chunk += 1
    if n:
        yield _feed(list(nodes.values()), edges, synsets=n, chunk=chunk, names_only=True)


def wordnet_feeds(wordnet_dir: Path | str = WORDNET_DIR, *, names_only: bool = False,
                  chunk_size: int = 2000, pos: Iterable[str] = ALL_POS,
                  limit: int | None = None,
                  seeds: Iterable[str] | None = None) -> Iterator[dict[str, Any]]:
    """Native feed dicts (valid ``ingest.schema.Feed``) for WordNet 3.0, ``chunk_size``
    synsets each; ``feed['props']['synsets']`` is how many, for progress bars.

    ``pos``: any of ``n v a r`` (``s`` means ``a``). ``limit``: the first N synsets in file
    order, or, with ``seeds`` (handles like ``mug.n.04``), the first N of a breadth-first
    walk over all pointers from them. Example::

        for feed in wordnet_feeds(seeds=["mug.n.04"], limit=200):
            submit(feed)
    """
    return iter_feeds(WordNet(wordnet_dir), names_only=names_only, chunk_size=chunk_size,
                      pos=pos, limit=limit, seeds=seeds)


def count_synsets(wordnet_dir: Path | str | WordNet = WORDNET_DIR, *,
                  pos: Iterable[str] = ALL_POS, limit: int | None = None,
                  seeds: Iterable[str] | None = None) -> int:
    """How many synsets ``wordnet_feeds`` with the same arguments covers (progress total).

    Given the ``WordNet`` that ``iter_feeds`` then reads, the count splits the data files
    into that object's tables, so the reader does not read and split them a second time."""
    wn = wordnet_dir if isinstance(wordnet_dir, WordNet) else WordNet(wordnet_dir)
    if seeds is not None:
        return sum(1 for _ in wn.select(pos, limit, seeds))
    total = wn.count(pos)
    return total if limit is None else min(total, limit)


def counted_feeds(wordnet_dir: Path | str = WORDNET_DIR, *, names_only: bool = False,
                  limit: int | None = None) -> tuple[int, Iterator[dict[str, Any]]]:
    """The progress total and the lazy feeds of ``wordnet_feeds``, from one ``WordNet``: the
    count splits the data files into the tables the feeds then read, not a second time.
    What ``robobrain ingest wordnet`` reads (and its benchmark, so both time the same)."""
    wn = WordNet(wordnet_dir)
    return count_synsets(wn, limit=limit), iter_feeds(wn, names_only=names_only, limit=limit)


def names_only_gold(wordnet_dir: Path | str = WORDNET_DIR, *, pos: Iterable[str] = ALL_POS,
                    limit: int | None = None,
                    seeds: Iterable[str] | None = None) -> dict[str, str]:
    """The answer key of the names-only feeds of the same slice: ref -> synset handle, for
    every ref those feeds use. Keep it away from the inference being evaluated."""
    wn = WordNet(wordnet_dir)
    refs: set[str] = set()
    for feed in iter_feeds(wn, names_only=True, pos=pos, limit=limit, seeds=seeds):
        refs.update(node["ref"] for node in feed["nodes"])
    return {r: wn.handle(wn._refs[r]) for r in sorted(refs)}
