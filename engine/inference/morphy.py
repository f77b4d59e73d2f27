"""Lemmatization after WordNet's morphy(7WN): exception lists (``*.exc``), then suffix rules
whose results must be lemmas of the index files.

Why our own: the resolver lemmatizes every name it compares (``jeans`` and ``jean``,
``mice`` and ``mouse`` are one concept), and it must do so without a third-party NLP
library, deterministically, from the WordNet 3.0 files the project already installs.
Without the WordNet files it degrades to the name key itself (no rules are applied, since
an unchecked rule would turn ``glass`` into ``glas``).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from engine.normalize import name_key

WORDNET_DIR = Path("/usr/share/wordnet")

_FILES = {"n": "noun", "v": "verb", "a": "adj", "r": "adv"}

# morphy(7WN) "Rules of Detachment".
SUFFIX_RULES: dict[str, tuple[tuple[str, str], ...]] = {
    "n": (("s", ""), ("ses", "s"), ("xes", "x"), ("zes", "z"), ("ches", "ch"),
          ("shes", "sh"), ("men", "man"), ("ies", "y")),
    "v": (("s", ""), ("ies", "y"), ("es", "e"), ("es", ""), ("ed", "e"), ("ed", ""),
          ("ing", "e"), ("ing", "")),
    "a": (("er", ""), ("est", ""), ("er", "e"), ("est", "e")),
    "r": (),
}


class Morphy:
    """Base forms of words from one WordNet dict directory; ``lemma`` is memoized."""

    def __init__(self, wordnet_dir: Path | str = WORDNET_DIR) -> None:
        self.dir = Path(wordnet_dir)
        self.exceptions: dict[str, dict[str, list[str]]] = {}
        self.lemmas: dict[str, set[str]] = {}
        for p, name in _FILES.items():
            self.exceptions[p] = _read_exc(self.dir / f"{name}.exc")
            self.lemmas[p] = _read_index(self.dir / f"index.{name}")
        self.available = any(self.lemmas.values())
        self._memo: dict[tuple[str, str], str] = {}

    def base_forms(self, word: str, pos: str = "n") -> list[str]:
        """Every base form of ``word`` (lower case, words joined by '_') in WordNet's
        order: the word itself if it is a lemma, its exceptions, then rule results.
        Example: ``base_forms('mice') == ['mouse']``."""
        w = name_key(word)
        lemmas = self.lemmas.get(pos, set())
        out: list[str] = []
        if w in lemmas:
            out.append(w)
        for base in self.exceptions.get(pos, {}).get(w, ()):
            if base not in out:
                out.append(base)
        for suffix, ending in SUFFIX_RULES.get(pos, ()):
            if w.endswith(suffix) and len(w) > len(suffix):
                cand = w[: len(w) - len(suffix)] + ending
                if cand in lemmas and cand not in out:
                    out.append(cand)
        if not out and "_" in w:
            # A collocation: WordNet lemmatizes word by word; the head of an English noun
            # phrase is its last word (``blue_jeans`` -> ``blue_jean``).
            head, _, last = w.rpartition("_")
            for base in self.base_forms(last, pos):
                cand = f"{head}_{base}"
                if cand in lemmas and cand not in out:
                    out.append(cand)
        return out

    def lemma(self, word: str, pos: str = "n") -> str:
        """The first base form, else the name key itself: the key names are compared by."""
        key = (word, pos)
        got = self._memo.get(key)
        if got is None:
            forms = self.base_forms(word, pos)
            got = forms[0] if forms else name_key(word)
            if len(self._memo) < 1_000_000:
                self._memo[key] = got
        return got


def _read_exc(path: Path) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    try:
        text = path.read_text(encoding="latin-1")
    except OSError:
        return out
    for words in map(str.split, text.splitlines()):
        if len(words) >= 2:  # 'mice mouse': an inflected form, then its base forms
            known = out.setdefault(words[0], [])
            known.extend(b for b in dict.fromkeys(words[1:]) if b not in known)
    return out


def _read_index(path: Path) -> set[str]:
    try:
        text = path.read_text(encoding="latin-1")
    except OSError:
        return set()
    # Each lemma line starts with the lemma; the licence lines at the top start with spaces.
    return {line.partition(" ")[0] for line in text.splitlines()
            if line and not line.startswith(" ")}


@lru_cache(maxsize=4)
def get_morphy(wordnet_dir: str = str(WORDNET_DIR)) -> Morphy:
    """The process-wide lemmatizer for a dict directory (the files are read once)."""
    return Morphy(wordnet_dir)
