"""The lemmatizer (morphy(7WN)) on a WordNet dict directory small enough to check by hand:
how the exception and index files are read, each detachment rule, collocations, and the
fallback without files. Built per test (not the process-wide ``get_morphy``), so a mutation
run sees every read."""

from __future__ import annotations

from pathlib import Path

import pytest

from engine.inference.morphy import Morphy

LICENSE = "  1 This software and database is being provided to you, the LICENSEE, by\n"
FILES = {
    "index.noun": LICENSE + "box n 1 1 @ 1 0 02883344\nglass n 1 0 1 0 03438257\n"
                            "man n 1 0 1 0 10287213\nmouse n 1 0 1 0 02330245\n"
                            "jean n 1 0 1 0 03594734\nblue_jean n 1 0 1 0 02767433\n"
                            "fly n 1 0 1 0 02190166\nwatch n 1 0 1 0 04555897\n"
                            "dish n 1 0 1 0 03206908\nbus n 1 0 1 0 02924116\n"
                            "fez n 1 0 1 0 03325088\nfireman n 1 0 1 0 10091651\n"
                            "caf\xe9 n 1 0 1 0 02931294\n\n",  # Latin-1, as WordNet's files
    "noun.exc": "mice mouse\ngeese goose goose\nmice mouse mouse2\nlonely\n\n",
    "index.verb": LICENSE + "run v 1 0 1 0 01926311\nbake v 1 0 1 0 01664172\n"
                            "cry v 1 0 1 0 00064889\nwalk v 1 0 1 0 01904930\n"
                            "hop v 1 0 1 0 01963942\n",
    "verb.exc": "ran run\n",
    "index.adj": LICENSE + "tall a 1 0 1 0 02385102\nlarge a 1 0 1 0 01382086\n",
    # no adv files: a missing file reads as empty
}


@pytest.fixture
def wn(tmp_path: Path) -> Path:
    for name, text in FILES.items():
        (tmp_path / name).write_text(text, encoding="latin-1")
    return tmp_path


def test_the_files_as_read(wn):
    m = Morphy(wn)
    assert m.dir == wn and m.available
    assert m.exceptions == {"n": {"mice": ["mouse", "mouse2"], "geese": ["goose"]},
                            "v": {"ran": ["run"]}, "a": {}, "r": {}}
    assert m.lemmas["n"] == {"box", "glass", "man", "mouse", "jean", "blue_jean", "fly",
                             "watch", "dish", "bus", "fez", "fireman", "caf\xe9"}  # no licence
    assert m.lemmas["v"] == {"run", "bake", "cry", "walk", "hop"}
    assert m.lemmas["a"] == {"tall", "large"} and m.lemmas["r"] == set()


@pytest.mark.parametrize("word, pos, forms", [
    ("mice", "n", ["mouse", "mouse2"]), ("Geese", "n", ["goose"]),    # exceptions
    ("glass", "n", ["glass"]),                    # a lemma itself: 's' would give 'glas'
    ("boxes", "n", ["box"]), ("glasses", "n", ["glass"]), ("buses", "n", ["bus"]),
    ("fezes", "n", ["fez"]), ("watches", "n", ["watch"]), ("dishes", "n", ["dish"]),
    ("firemen", "n", ["fireman"]), ("flies", "n", ["fly"]), ("jeans", "n", ["jean"]),
    ("men", "n", []),                             # a rule never takes the whole word
    ("Blue Jeans", "n", ["blue_jean"]), ("light blue_jeans", "n", []),
    ("runs", "v", ["run"]), ("ran", "v", ["run"]), ("cries", "v", ["cry"]),
    ("bakes", "v", ["bake"]), ("baked", "v", ["bake"]), ("walked", "v", ["walk"]),
    ("baking", "v", ["bake"]), ("walking", "v", ["walk"]), ("hops", "v", ["hop"]),
    ("taller", "a", ["tall"]), ("tallest", "a", ["tall"]), ("larger", "a", ["large"]),
    ("largest", "a", ["large"]), ("runs", "r", []), ("mice", "x", []),
])
def test_base_forms(wn, word, pos, forms):
    assert Morphy(wn).base_forms(word, pos) == forms


def test_lemma_falls_back_to_the_name_key_and_is_memoized(wn):
    m = Morphy(wn)
    assert m.lemma("Mice") == "mouse" and m.lemma("Mice") == "mouse"  # the second memoized
    assert m.lemma("Coffee  Mugs") == "coffee_mugs"  # not in the index: the key itself
    assert m.lemma("runs", "v") == "run" and m.lemma("runs") == "runs"


def test_without_the_files_no_rule_is_applied(tmp_path):
    m = Morphy(tmp_path / "nowhere")
    assert not m.available and m.exceptions == {"n": {}, "v": {}, "a": {}, "r": {}}
    assert m.base_forms("glasses") == [] and m.lemma("Glasses") == "glasses"


def test_a_collocation_is_lemmatized_by_its_last_word(tmp_path):
    """When no rule takes the whole phrase, its head noun (the last word) is lemmatized and
    the phrase with that base form must be a lemma: ``field_mice`` -> ``field_mouse``."""
    (tmp_path / "index.noun").write_text(
        LICENSE + "mouse n\nfield_mouse n\nbig_blue_mouse n\nhouse_mice n\nhouse_mouse n\n"
        "jean n\n", encoding="latin-1")
    (tmp_path / "noun.exc").write_text("mice mouse\ncaf\xe9s caf\xe9\n", encoding="latin-1")
    m = Morphy(tmp_path)
    assert m.exceptions["n"]["caf\xe9s"] == ["caf\xe9"]  # the exception files are Latin-1 too
    assert m.base_forms("field mice") == ["field_mouse"]
    assert m.base_forms("field mice", "v") == []  # the last word's forms in the same part
    assert m.base_forms("big blue mice") == ["big_blue_mouse"]  # the last word, not the first
    assert m.base_forms("house mice") == ["house_mice"]  # a lemma itself: no collocation rule
    assert m.base_forms("wool jeans") == []  # wool_jean is no lemma
    assert m.lemma("Field Mice") == "field_mouse"
    (tmp_path / "index.verb").write_text(LICENSE + "run v\ntake_run v\n", encoding="latin-1")
    (tmp_path / "verb.exc").write_text("ran run\n", encoding="latin-1")
    # the last word's verb forms ('ran' is no noun form of anything)
    assert Morphy(tmp_path).base_forms("take ran", "v") == ["take_run"]
