"""The WordNet importer's output, byte for byte: digests of the feeds of all of WordNet and of
slices (every mode, pos and chunking path) against the digests the importer gave before its
inner loop was rewritten for speed (``ingest/wordnet.py`` at commit eab90fb). A change that
moves one key, one edge or one node spec fails here, and says which slice."""

from __future__ import annotations

import hashlib
from typing import Any

import orjson
import pytest

from ingest.wordnet import WORDNET_DIR, names_only_gold, wordnet_feeds

# name -> (wordnet_feeds arguments, sha256 of the feeds: orjson bytes in key order, one a line)
CASES: dict[str, tuple[dict[str, Any], str]] = {
    "full": ({}, "19cb7462441e019cee03d97c6bfa555109a0a33c6fe0d5e740298d13dc72a82a"),
    "names_only_adj": ({"names_only": True, "pos": "a", "limit": 4000},
                       "c859f975a7efddbf3f6cf30ab49a2e8ab3436b1db3263602c4a060f4e9aaf844"),
    "file_order_nouns": ({"limit": 3000, "chunk_size": 700},
                         "2ca0e84fef1a01c9cf697cca9b973692bdfa7a9803560ced15f7599760e686eb"),
    "seeds_all_pos": ({"seeds": ["mug.n.04", "good.a.01", "run.v.01", "quickly.r.01"],
                       "limit": 600, "chunk_size": 250},
                      "3e63db4f33b7fc7b7d0b6567e8d27c31a8619b1214a8b4f20be78f49bc65ce6c"),
    "verbs_adverbs": ({"pos": "vr", "limit": 2500, "chunk_size": 900},
                      "3009317dac7e486267090e7aa8535edf09189e7cf7e9067d00e95b729de043a1"),
    "satellites": ({"pos": "a", "limit": 2500},
                   "309d4031019d2f6267c17bed72d8e13df338011ddcc18cd78beb61999a21f9e1"),
}
GOLD_ADJ = "3a34fe5220c51c58e42af45d70c63ece3ab624c8c9a01b579fa40c72a84e4310"


def feeds_digest(**kwargs: Any) -> str:
    h = hashlib.sha256()
    for feed in wordnet_feeds(WORDNET_DIR, **kwargs):
        h.update(orjson.dumps(feed))
        h.update(b"\n")
    return h.hexdigest()


@pytest.mark.parametrize("name", list(CASES))
def test_feeds_are_byte_identical_to_the_reference(name):
    kwargs, digest = CASES[name]
    assert feeds_digest(**kwargs) == digest, f"the feeds of slice {name!r} changed"


def test_names_only_answer_key_is_unchanged():
    gold = names_only_gold(WORDNET_DIR, pos="a", limit=5000)
    assert hashlib.sha256(orjson.dumps(gold, option=orjson.OPT_SORT_KEYS)).hexdigest() == GOLD_ADJ
