"""The WordNet 3.0 importer against the real Debian ``wordnet-base`` files: exact counts,
NLTK-style handles, the pointer -> edge mapping, names-only mode, schema validity, slices."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from engine.normalize import display_name, normalize_handle
from ingest.parser import submit_feeds
from ingest.schema import Feed
from ingest.wordnet import (
    WORDNET_DIR,
    WordNet,
    WordNetError,
    count_synsets,
    counted_feeds,
    iter_feeds,
    names_only_gold,
    parse_line,
    wordnet_feeds,
)

AMBIGUOUS = ["plant.n.01", "plant.n.02", "plant.n.03", "plant.n.04", "bank.n.01", "bank.n.09",
             "bass.n.01", "bass.n.07", "bass.n.08"]
SEEDS = ["mug.n.04", "cup.n.01", "plant.n.02"]


def raw_pointer_counts(wordnet_dir: Path) -> Counter[str]:
    """Pointer symbols counted straight from the data files (independent of the importer)."""
    counts: Counter[str] = Counter()
    for p in ("noun", "verb", "adj", "adv"):
        for line in (wordnet_dir / f"data.{p}").read_text().splitlines():
            if line.startswith("  "):
                continue
            t = line.split(" ")
            i = 4 + 2 * int(t[3], 16)
            counts.update(t[i + 1 : i + 1 + 4 * int(t[i]) : 4])
    return counts


@dataclass
class Full:
    """What one pass over all of WordNet yields (kept small: no feed is retained)."""

    feeds: int = 0
    synsets: int = 0
    defined: dict[str, dict[str, Any]] = field(default_factory=dict)  # handle -> props
    words: dict[str, dict[str, Any]] = field(default_factory=dict)
    edges: dict[tuple[str, str, str], dict[str, Any]] = field(default_factory=dict)
    duplicate_edges: int = 0
    dangling: int = 0
    reference_specs_with_props: int = 0


@pytest.fixture(scope="module")
def wn() -> WordNet:
    return WordNet(WORDNET_DIR)


@pytest.fixture(scope="module")
def full() -> Full:
    out = Full()
    for feed in wordnet_feeds(WORDNET_DIR):
        out.feeds += 1
        out.synsets += feed["props"]["synsets"]
        refs = set()
        for node in feed["nodes"]:
            refs.add(node["handle"])
            if node["type"] == "Word":
                out.words[node["handle"]] = node
            elif "props" in node:
                assert node["handle"] not in out.defined, node["handle"]
                out.defined[node["handle"]] = node
        for e in feed["edges"]:
            key = (e["src"], e["type"], e["dst"])
            out.duplicate_edges += key in out.edges
            out.edges[key] = e.get("props", {})
            out.dangling += e["src"] not in refs or e["dst"] not in refs
    return out


# -- counts -------------------------------------------------------------------------------
def test_synset_counts_per_part_of_speech():
    assert count_synsets(pos="n") == 82_115
    assert count_synsets(pos="v") == 13_767
    assert count_synsets(pos="a") == 18_156  # 7,463 heads + 10,693 satellites
    assert count_synsets(pos="r") == 3_621
    assert count_synsets() == 117_659
    assert count_synsets(limit=500) == 500
    assert count_synsets(seeds=["mug.n.04"], limit=50) == 50


def test_all_of_wordnet_reads_into_valid_chunks(full):  # its time: bench/ingest_wordnet.py
    assert full.synsets == len(full.defined) == 117_659
    assert full.feeds == 59  # 2,000 synsets per feed
    assert full.dangling == 0 and full.duplicate_edges == 0
    pos = Counter(node["props"]["pos"] for node in full.defined.values())
    assert pos == {"n": 82_115, "v": 13_767, "a": 7_463, "s": 10_693, "r": 3_621}
    assert len(full.words) == 147_306  # distinct lemma strings of the four index files


def test_edge_counts_match_the_pointers_in_the_files(full):
    raw = raw_pointer_counts(WORDNET_DIR)
    by_kind = Counter((t, props.get("kind")) for (_, t, _), props in full.edges.items())
    by_type = Counter(t for _, t, _ in full.edges)
    # Hypernyms, meronyms and domains: one edge per forward pointer; every inverse pointer
    # (hyponym, holonym, member of domain) is the mirror of one, so it adds nothing.
    assert by_kind["IsTypeOf", None] == raw["@"] == 89_089
    assert by_kind["IsTypeOf", "instance"] == raw["@i"] == raw["~i"] == 8_577
    assert raw["~"] == raw["@"]
    for sym, kind in (("%p", "part"), ("%m", "member"), ("%s", "substance")):
        assert by_kind["HasPart", kind] == raw[sym] == raw["#" + sym[1]]
    assert by_type["HasPart"] == 22_187
    assert by_type["Entails"] == raw["*"] == 408
    assert by_type["Causes"] == raw[">"] == 220
    # Symmetric pointers: one edge per pair; every satellite is similar to its head.
    assert by_kind["SimilarTo", None] == raw["&"] // 2 == 10_693
    assert by_kind["SimilarTo", "verb_group"] == 875
    assert by_type["HasAttribute"] == raw["="] // 2 == 639
    assert by_type["HasSense"] == 206_941  # WordNet 3.0's word-sense pairs
    assert by_type == {
        "HasSense": 206_941, "IsTypeOf": 97_666, "IsDerivedFrom": 36_525, "HasPart": 22_187,
        "SimilarTo": 11_568, "InDomain": 9_297, "IsAntonymOf": 3_802, "AlsoSee": 1_971,
        "HasAttribute": 639, "Entails": 408, "Causes": 220,
    }
    assert "IsHolonym" not in by_type and "IsSynonymOf" not in by_type


def test_symmetric_relations_have_one_edge_per_pair(full):
    symmetric = {"IsAntonymOf", "SimilarTo", "AlsoSee", "HasAttribute", "IsDerivedFrom"}
    both = [k for k in full.edges
            if k[1] in symmetric and k[0] != k[2] and (k[2], k[1], k[0]) in full.edges]
    assert both == []


# -- handles ------------------------------------------------------------------------------
def test_handles_are_unique_normalized_and_round_trip(full, wn):
    handles = list(full.defined)
    assert len(set(handles)) == 117_659
    assert all(normalize_handle(h) == h for h in handles)
    for h in handles[::997]:
        assert wn.handle(wn.lookup(h)) == h
    for node in [*full.defined.values(), *full.words.values()]:
        assert display_name(node["name"]) == node["name"]
        assert normalize_handle(node["handle"]) == node["handle"]


@pytest.mark.parametrize("handle, offset, gloss", [
    ("dog.n.01", "02084071", "a member of the genus Canis (probably descended from the common"),
    ("frump.n.01", "10114209", "a dull unattractive unpleasant girl or woman"),  # dog, sense 2
    ("mug.n.01", "13768440", "the quantity that can be held in a mug"),
    ("mug.n.04", "03797390", "with handle and usually cylindrical"),
    ("bank.n.01", "09213565", "sloping land (especially the slope beside a body of water)"),
    ("depository_financial_institution.n.01", "08420278", "a financial institution that"),
    ("plant.n.01", "03956922", "buildings for carrying on industrial labor"),
    ("plant.n.02", "00017222", "(botany) a living organism lacking the power of locomotion"),
    ("good.a.01", "01123148", "having desirable or positive qualities"),
    ("good.s.06", "01586752", "agreeable or pleasing"),
    ("long.s.03", "02386126", "of relatively great height"),
    ("chase.v.01", "02001876", "go after with the intent to catch"),
    ("quickly.r.01", "00085811", "with rapid movements"),
    ("entity.n.01", "00001740", "that which is perceived or known or inferred"),
])
def test_known_nltk_handles(full, handle, offset, gloss):
    node = full.defined[handle]
    assert node["props"]["offset"] == offset
    assert node["props"]["gloss"].startswith(gloss)


def test_synset_node_props(full):
    assert full.defined["mug.n.04"] == {
        "handle": "mug.n.04", "name": "mug", "type": "Concept",
        "props": {"pos": "n", "offset": "03797390", "lexname": "noun.artifact",
                  "gloss": "with handle and usually cylindrical", "lemmas": ["mug"]}}
    dog = full.defined["dog.n.01"]["props"]
    assert dog["lemmas"] == ["dog", "domestic_dog", "Canis_familiaris"]
    assert dog["lexname"] == "noun.animal"
    assert full.defined["domestic_animal.n.01"]["name"] == "domestic animal"


def test_lookup_errors_say_what_is_wrong(wn, tmp_path):
    with pytest.raises(WordNetError, match="long.s.03"):
        wn.lookup("long.a.03")  # a satellite, as NLTK spells it
    with pytest.raises(WordNetError, match="no such sense"):
        wn.lookup("dog.n.08")
    with pytest.raises(WordNetError, match="not a synset handle"):
        wn.lookup("dog")
    with pytest.raises(WordNetError, match="wordnet-base"):
        WordNet(tmp_path)
    with pytest.raises(WordNetError, match="malformed"):
        parse_line("n00000001", "00000001 03 n zz")
    with pytest.raises(WordNetError, match="part of speech"):
        count_synsets(pos="x")


# -- relations ----------------------------------------------------------------------------
@pytest.mark.parametrize("src, type_, dst, props", [
    ("dog.n.01", "IsTypeOf", "canine.n.02", {}),
    ("dog.n.01", "IsTypeOf", "domestic_animal.n.01", {}),
    ("einstein.n.01", "IsTypeOf", "physicist.n.01", {"kind": "instance"}),
    ("snore.v.01", "IsTypeOf", "breathe.v.01", {}),
    ("canis.n.01", "HasPart", "dog.n.01", {"kind": "member"}),
    ("pack.n.06", "HasPart", "dog.n.01", {"kind": "member"}),
    ("dog.n.01", "HasPart", "flag.n.07", {"kind": "part"}),
    ("mug.n.04", "HasPart", "handle.n.01", {"kind": "part"}),
    ("water.n.01", "HasPart", "hydrogen.n.01", {"kind": "substance"}),
    ("bad.a.01", "IsAntonymOf", "good.a.01", {"lemmas": [["bad", "good"]]}),
    ("light.a.01", "IsAntonymOf", "heavy.a.01", {"lemmas": [["light", "heavy"]]}),
    ("slowly.r.01", "IsAntonymOf", "quickly.r.01", {"lemmas": [["slowly", "quickly"]]}),
    ("killer.n.01", "IsDerivedFrom", "kill.v.01",
     {"kind": "derivation", "lemmas": [["killer", "kill"]]}),
    ("aqueous.a.01", "IsDerivedFrom", "water.n.01",
     {"kind": "pertainym", "lemmas": [["aqueous", "water"]]}),
    ("atomic.a.01", "IsDerivedFrom", "atom.n.01",
     {"kind": "pertainym", "kinds": ["pertainym", "derivation"], "lemmas": [["atomic", "atom"]]}),
    ("beaten.a.01", "IsDerivedFrom", "beat.v.05",
     {"kind": "participle", "lemmas": [["beaten", "beat"]]}),
    ("heavily.r.06", "IsDerivedFrom", "heavy.a.01",
     {"kind": "pertainym", "lemmas": [["heavily", "heavy"]]}),
    ("full.s.06", "SimilarTo", "ample.a.01", {}),
    ("galore.s.01", "SimilarTo", "many.a.01", {}),
    ("kill.v.10", "SimilarTo", "kill.v.01", {"kind": "verb_group"}),
    ("kill.v.01", "AlsoSee", "exterminate.v.01", {"lemmas": [["kill", "kill_off"]]}),
    ("good.a.01", "AlsoSee", "best.a.01", {}),
    ("snore.v.01", "Entails", "sleep.v.01", {}),
    ("kill.v.01", "Causes", "die.v.01", {}),
    ("plant.n.02", "InDomain", "botany.n.02", {"kind": "topic"}),
    ("clanger.n.01", "InDomain", "united_kingdom.n.01", {"kind": "region"}),
    ("blind_alley.n.02", "InDomain", "trope.n.01", {"kind": "usage"}),
    ("heavy.a.01", "HasAttribute", "weight.n.01", {}),
    ("good.a.01", "HasAttribute", "quality.n.01", {}),
])
def test_pointer_mapping(full, src, type_, dst, props):
    assert full.edges[(src, type_, dst)] == props
    if type_ != "HasPart" or src != dst:
        assert (dst, type_, src) not in full.edges  # no mirrored inverse edge


def test_lemma_pairs_of_both_ends_merge_into_one_edge(full):
    # WordNet links farness/remoteness/farawayness to far, but far points back only once.
    pairs = full.edges[("far.s.02", "IsDerivedFrom", "farness.n.01")]["lemmas"]
    assert sorted(pairs) == [["far", "farawayness"], ["far", "farness"]]
    assert ("farness.n.01", "IsDerivedFrom", "far.s.02") not in full.edges


def test_words_and_senses(full):
    senses = {dst: p for (src, t, dst), p in full.edges.items()
              if t == "HasSense" and src == "word:dog"}
    assert {h: p["sense"] for h, p in senses.items()} == {
        "dog.n.01": 1, "frump.n.01": 2, "dog.n.03": 3, "cad.n.01": 4, "frank.n.02": 5,
        "pawl.n.01": 6, "andiron.n.01": 7, "chase.v.01": 1}
    assert senses["dog.n.01"]["count"] == 42 and senses["chase.v.01"]["count"] == 2
    # synonymy: the words of one synset share it
    assert full.edges[("word:canis_familiaris", "HasSense", "dog.n.01")]["sense"] == 1
    assert full.edges[("word:galore", "HasSense", "galore.s.01")]["marker"] == "ip"
    assert full.words["word:goose"] == {"handle": "word:goose", "name": "goose",
                                        "type": "Word", "props": {"forms": ["geese"]}}
    assert full.words["word:hot_dog"]["name"] == "hot dog"


# -- slices, chunks, schema ---------------------------------------------------------------
def test_slices_read_only_what_they_need_and_every_feed_validates():
    wn = WordNet(WORDNET_DIR)
    feeds = list(iter_feeds(wn, seeds=SEEDS, limit=300, chunk_size=100))
    assert len(wn._ident) < 3_000  # random access by offset: no pass over all synsets
    assert [f["props"]["synsets"] for f in feeds] == [100, 100, 100]
    for f in feeds:
        Feed.model_validate(f)
    defined = [n["handle"] for f in feeds for n in f["nodes"] if "props" in n and
               n["type"] == "Concept"]
    assert defined[0] == SEEDS[0] and set(SEEDS) <= set(defined) and len(set(defined)) == 300
    # a synset defined elsewhere appears as a reference: handle, name, type only
    refs = [n for f in feeds for n in f["nodes"] if n["type"] == "Concept" and "props" not in n]
    assert refs and all(set(n) == {"handle", "name", "type"} for n in refs)


def test_chunking_limit_and_parts_of_speech():
    feeds = list(wordnet_feeds(limit=120, chunk_size=50))
    assert [f["props"]["synsets"] for f in feeds] == [50, 50, 20]
    assert [f["props"]["chunk"] for f in feeds] == [0, 1, 2]
    adverbs = list(wordnet_feeds(pos="r"))
    assert sum(f["props"]["synsets"] for f in adverbs) == 3_621
    for f in feeds + adverbs:
        parsed = Feed.model_validate(f)
        assert (parsed.source, parsed.source_version, parsed.feed_type) == (
            "wordnet", "3.0", "lexical")
        assert parsed.source_url == "https://wordnet.princeton.edu/"
    with pytest.raises(ValueError):
        next(wordnet_feeds(chunk_size=0))


def test_feeds_are_deterministic(wn):
    a = list(iter_feeds(wn, seeds=["dog.n.01"], limit=150))
    b = list(wordnet_feeds(seeds=["dog.n.01"], limit=150))
    assert a == b


# -- names-only mode ----------------------------------------------------------------------
def test_names_only_feeds_are_ambiguous_and_keep_identity_out_of_band(wn):
    feeds = list(wordnet_feeds(names_only=True, seeds=AMBIGUOUS, limit=400, chunk_size=150))
    gold = names_only_gold(seeds=AMBIGUOUS, limit=400)
    specs: dict[str, dict[str, Any]] = {}
    for f in feeds:
        Feed.model_validate(f)
        assert f["props"]["mode"] == "names_only"
        for node in f["nodes"]:
            assert set(node) == {"ref", "name", "type", "context"}  # no handle, no props
            assert node["ref"].startswith("wn:") and "." not in node["ref"]
            assert specs.setdefault(node["ref"], node) == node  # same spec in every chunk
        assert all(e["type"] != "HasSense" for e in f["edges"])
    assert set(specs) == set(gold)
    assert len(set(gold.values())) == len(gold)
    by_name = Counter(node["name"] for node in specs.values())
    assert by_name["plant"] >= 4 and by_name["bank"] >= 2 and by_name["bass"] >= 3
    for ref, node in specs.items():
        assert node["name"] == wn.ident(wn.lookup(gold[ref]))[1]
    plant1 = next(n for r, n in specs.items() if gold[r] == "plant.n.01")
    assert plant1["context"][:2] == ["works", "industrial plant"]
    assert "building complex" in plant1["context"]


def test_names_only_edges_are_the_exact_edges_under_the_gold_map():
    kwargs: dict[str, Any] = {"seeds": ["bass.n.07"], "limit": 120}
    gold = names_only_gold(**kwargs)
    named = {(gold[e["src"]], e["type"], gold[e["dst"]])
             for f in wordnet_feeds(names_only=True, **kwargs) for e in f["edges"]}
    exact = {(e["src"], e["type"], e["dst"])
             for f in wordnet_feeds(**kwargs) for e in f["edges"] if e["type"] != "HasSense"}
    assert named == exact


# -- into the graph -----------------------------------------------------------------------
def test_slice_ingests_in_any_chunk_order(engine):
    feeds = list(wordnet_feeds(seeds=SEEDS, limit=200, chunk_size=50))
    submit_feeds(engine.kb, reversed(feeds))  # references arrive before definitions
    report = engine.drain()
    assert (report.applied, report.rejected) == (4, 0)
    store = engine.store
    mug = store.get_nodes(["mug.n.04"])["mug.n.04"]
    assert mug.props["gloss"] == "with handle and usually cylindrical" and mug.type == "Concept"
    defined = [n["handle"] for f in feeds for n in f["nodes"] if "props" in n and
               n["type"] == "Concept"]
    nodes = store.get_nodes(defined)
    assert all("gloss" in nodes[h].props for h in defined)  # references never erase props
    edges = {(e["src"], e["type"], e["dst"]) for f in feeds for e in f["edges"]}
    assert store.count_edges() == len(edges)
    assert ("mug.n.04", "HasPart", "handle.n.01") in store.get_edges(edges)


@pytest.mark.parametrize("names_only", [False, True])
def test_no_collection_runs_while_a_chunk_is_built_and_the_collector_is_back_between_feeds(
        names_only):
    """A chunk is millions of acyclic dicts for all of WordNet: the cyclic collector would
    rescan them again and again while they are made (the pipelined ingest reads with it on),
    so the reader pauses it per chunk and gives it back as it was before each feed."""
    import gc

    collections: list[str] = []

    def seen(phase: str, info: dict[str, int]) -> None:
        if phase == "start":
            collections.append(phase)

    assert gc.isenabled()
    gc.callbacks.append(seen)
    try:
        feeds = wordnet_feeds(WORDNET_DIR, names_only=names_only, limit=1500, chunk_size=500)
        while True:
            collections.clear()
            feed = next(feeds, None)
            assert collections == [], "the collector ran while a chunk was built"
            assert gc.isenabled()
            if feed is None:
                break
            assert len(feed["nodes"]) >= 500
            junk = [[] for _ in range(5000)]  # between feeds the collector is the caller's
            del junk
        gc.disable()
        try:
            for _ in wordnet_feeds(WORDNET_DIR, names_only=names_only, limit=600):
                assert not gc.isenabled()  # a caller's paused collector stays paused
        finally:
            gc.enable()
    finally:
        gc.callbacks.remove(seen)


def test_a_count_over_the_readers_wordnet_is_the_feeds_and_splits_the_files_once():
    """The progress total counted on the WordNet the feeds are then read from (the data
    files split once, not once for the count and once for the reader)."""
    wn = WordNet(WORDNET_DIR)
    total = count_synsets(wn, limit=1500)
    assert total == count_synsets(WORDNET_DIR, limit=1500) == 1500
    tables = dict(wn._lines)
    feeds = list(iter_feeds(wn, limit=1500, chunk_size=700))
    assert sum(f["props"]["synsets"] for f in feeds) == total
    assert all(wn._lines[p] is table for p, table in tables.items())  # reused, not redone
    assert count_synsets(wn, pos="v") == count_synsets(WORDNET_DIR, pos="v")


def test_counted_feeds_are_the_feeds_of_wordnet_feeds_with_their_total():
    """What ``robobrain ingest wordnet`` and its benchmark read: the same feeds, the total
    first, exact and names-only."""
    for names_only in (False, True):
        total, feeds = counted_feeds(WORDNET_DIR, names_only=names_only, limit=2500)
        got = list(feeds)
        assert total == 2500 == sum(f["props"]["synsets"] for f in got)
        assert got == list(wordnet_feeds(names_only=names_only, limit=2500))
