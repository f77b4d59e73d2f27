"""WordNet 3.0 database reader: the wndb(5WN) files (Debian ``wordnet-base``), synsets by key
or handle, and the pointer -> edge rules with the one owner of each relation instance.

``ingest.wordnet`` turns what this reads into feeds; its docstring says how WordNet maps onto
the graph (nodes, handles, the pointer symbols and their edge types, chunks). Why a reader of
our own: plain ``str.split`` parsing, a key -> line table per data file, and no third-party
library between the files and the edge-type registry C.
"""

from __future__ import annotations

import hashlib
from collections import deque
from collections.abc import Iterable, Iterator
from functools import partial
from itertools import chain
from pathlib import Path
from typing import Any, NamedTuple

WORDNET_DIR = Path("/usr/share/wordnet")
ALL_POS = "nvar"
CONTEXT_MAX = 10

_FILES = {"n": "noun", "v": "verb", "a": "adj", "r": "adv"}
_SS_NUM = {"n": "1", "v": "2", "a": "3", "r": "4", "s": "5"}
_RANK = {"v": 0, "n": 1, "a": 2, "s": 3, "r": 4}
_DATA_POS = {"s": "a"}  # ss_type -> the data file's pos, where they differ
_LEX_ID = {f"{i:x}": f"{i:02d}" for i in range(16)}  # lex_id hex digit -> sense-key field
_GOLD_KEY = b"robobrain-wordnet-names-only"

# lexnames(5WN): used when the dict directory has no ``lexnames`` file (Debian ships none).
LEXNAMES = (
    "adj.all adj.pert adv.all noun.Tops noun.act noun.animal noun.artifact noun.attribute "
    "noun.body noun.cognition noun.communication noun.event noun.feeling noun.food noun.group "
    "noun.location noun.motive noun.object noun.person noun.phenomenon noun.plant "
    "noun.possession noun.process noun.quantity noun.relation noun.shape noun.state "
    "noun.substance noun.time verb.body verb.change verb.cognition verb.communication "
    "verb.competition verb.consumption verb.contact verb.creation verb.emotion verb.motion "
    "verb.perception verb.possession verb.social verb.stative verb.weather adj.ppl"
).split()

KEEP, SYMMETRIC, INVERSE = "keep", "symmetric", "inverse"
# When several pointer kinds link one pair, ``kind`` is the first of these (all in ``kinds``).
_KIND_ORDER = [None, "pertainym", "participle", "derivation", "instance", "part", "member",
               "substance", "topic", "region", "usage", "verb_group"]


class Rule(NamedTuple):
    edge_type: str
    kind: str | None
    mode: str
    inverse: str = ""  # for KEEP: the symbol WordNet stores in the other direction


# wninput(5WN) pointer symbols -> registry edges (see the module docstring).
POINTERS: dict[str, Rule] = {
    "@": Rule("IsTypeOf", None, KEEP, "~"),
    "@i": Rule("IsTypeOf", "instance", KEEP, "~i"),
    "~": Rule("IsTypeOf", None, INVERSE),
    "~i": Rule("IsTypeOf", "instance", INVERSE),
    "%p": Rule("HasPart", "part", KEEP, "#p"),
    "%m": Rule("HasPart", "member", KEEP, "#m"),
    "%s": Rule("HasPart", "substance", KEEP, "#s"),
    "#p": Rule("HasPart", "part", INVERSE),
    "#m": Rule("HasPart", "member", INVERSE),
    "#s": Rule("HasPart", "substance", INVERSE),
    ";c": Rule("InDomain", "topic", KEEP, "-c"),
    ";r": Rule("InDomain", "region", KEEP, "-r"),
    ";u": Rule("InDomain", "usage", KEEP, "-u"),
    "-c": Rule("InDomain", "topic", INVERSE),
    "-r": Rule("InDomain", "region", INVERSE),
    "-u": Rule("InDomain", "usage", INVERSE),
    "*": Rule("Entails", None, KEEP),
    ">": Rule("Causes", None, KEEP),
    "\\": Rule("IsDerivedFrom", "pertainym", KEEP),
    "<": Rule("IsDerivedFrom", "participle", KEEP),
    "!": Rule("IsAntonymOf", None, SYMMETRIC),
    "+": Rule("IsDerivedFrom", "derivation", SYMMETRIC),
    "&": Rule("SimilarTo", None, SYMMETRIC),
    "$": Rule("SimilarTo", "verb_group", SYMMETRIC),
    "^": Rule("AlsoSee", None, SYMMETRIC),
    "=": Rule("HasAttribute", None, SYMMETRIC),
}
# An inverse pointer is dropped when the other synset has any of these toward this one.
_FORWARD: dict[str, tuple[str, ...]] = {}
for _sym, _rule in POINTERS.items():
    if _rule.inverse:
        _FORWARD[_rule.edge_type] = (*_FORWARD.get(_rule.edge_type, ()), _sym)


class WordNetError(ValueError):
    """Missing or malformed WordNet files, or an unknown synset handle."""


class Synset(NamedTuple):
    """One parsed data line. ``key`` is data-file pos + offset (``n02084071``)."""

    key: str
    pos: str  # ss_type: n v a s r
    lex_filenum: int
    words: list[str]  # lemmas as written, syntactic markers removed
    lex_ids: list[str]  # hex digits
    markers: list[str]  # adjective syntactic marker per word ('' if none)
    pointers: list[tuple[str, str, str]]  # (symbol, target key, source/target hex)
    gloss: str


# Synset((fields...)) without the generated ``__new__``'s Python frame: one per data line.
_new_synset = partial(tuple.__new__, Synset)


def lex_id_field(hex_id: str) -> str:
    """A lemma's lex id (one hex digit in the data file) as a sense key writes it: ``00``."""
    return _LEX_ID.get(hex_id) or f"{int(hex_id, 16):02d}"


def _clean(word: str) -> tuple[str, str]:
    """Split the adjective syntactic marker off a lemma: ``galore(ip)`` -> (galore, ip)."""
    if word.endswith(")") and "(" in word:
        i = word.index("(")
        return word[:i], word[i + 1 : -1]
    return word, ""


def parse_line(key: str, line: str) -> Synset:
    """Parse one data.<pos> line (wndb(5WN) 'Data File Format')."""
    head, sep, gloss = line.partition(" | ")
    if not sep:
        head, _, gloss = line.partition("|")
    t = head.split(" ")
    try:
        w = int(t[3], 16)
        end = 4 + 2 * w
        words = t[4:end:2]
        markers = [""] * w
        if "(" in head:
            for j, raw in enumerate(words):
                words[j], markers[j] = _clean(raw)
        p = int(t[end])
        stop = end + 1 + 4 * p
        qs = t[end + 3 : stop : 4]  # target pos; a satellite's key is in data.adj
        targets = map(str.__add__, map(_DATA_POS.get, qs, qs), t[end + 2 : stop : 4])
        ptrs = list(zip(t[end + 1 : stop : 4], targets, t[end + 4 : stop : 4], strict=True))
        if len(ptrs) != p:
            raise ValueError(f"{p} pointers announced, {len(ptrs)} found")
        return _new_synset((key, t[2], int(t[1]), words, t[5:end:2], markers, ptrs,
                            gloss.strip()))
    except (IndexError, ValueError) as exc:
        raise WordNetError(f"malformed data line for {key}: {line[:80]!r} ({exc})") from None


class WordNet:
    """Lazy, random-access view of a WordNet 3.0 dict directory (files are read on first use).

    Synset keys are the data-file pos plus the 8-digit offset (``n03797390``). A data file
    is split once into a key -> line table (milliseconds); a slice parses only the synsets
    it needs.
    """

    def __init__(self, wordnet_dir: Path | str = WORDNET_DIR) -> None:
        self.dir = Path(wordnet_dir)
        if not (self.dir / "data.noun").exists():
            raise WordNetError(f"WordNet 3.0 not found in {self.dir} (need data.noun, ...): "
                               "install the Debian package wordnet-base")
        self._data: dict[str, str] = {}
        self._lines: dict[str, dict[str, str]] = {}  # pos -> key -> data line
        self._line_of: dict[str, str] = {}  # key -> data line, of every pos read so far
        self._index: dict[str, dict[str, str]] = {}
        self._ident: dict[str, tuple[str, str, str]] = {}  # key -> (handle, name, ss_type)
        self._refs: dict[str, str] = {}  # names-only ref -> key
        self._ref_of: dict[str, str] = {}  # key -> names-only ref
        self._context: dict[str, tuple[str, ...]] = {}
        self._words: dict[str, tuple[str, ...]] = {}
        self._heads: dict[str, str] = {}
        self._counts: dict[str, int] | None = None
        self._forms: dict[str, list[str]] | None = None
        self._lexnames: list[str] | None = None

    # -- files ------------------------------------------------------------------------------
    def data(self, p: str) -> str:
        text = self._data.get(p)
        if text is None:
            text = self._read(f"data.{_FILES[p]}")
            self._data[p] = text
        return text

    def _read(self, name: str) -> str:
        try:
            return (self.dir / name).read_text(encoding="latin-1")
        except OSError as exc:
            raise WordNetError(f"cannot read {self.dir / name}: {exc}") from None

    def index(self, p: str) -> dict[str, str]:
        """lemma -> its synset offsets in sense order, from index.<pos>, as one string
        (``"02084071 10114209 ..."``: 9 characters per sense). Strings, not lists, keep
        150,000 containers away from the garbage collector."""
        idx = self._index.get(p)
        if idx is None:
            idx = {}
            for line in self._read(f"index.{_FILES[p]}").splitlines():
                if line.startswith("  ") or not line:
                    continue
                line = line.rstrip()
                lemma, _, rest = line.partition(" ")
                n = int(rest.split(" ", 3)[1])
                idx[lemma] = line[len(line) - 9 * n + 1 :]
            self._index[p] = idx
        return idx

    def lexname(self, num: int) -> str:
        names = self.lexnames()
        return names[num] if num < len(names) else str(num)

    def lexnames(self) -> list[str]:
        """The lexicographer file names by number (``noun.artifact`` is 6)."""
        if self._lexnames is None:
            path = self.dir / "lexnames"
            if path.exists():
                names = dict(ln.split("\t")[:2] for ln in self._read("lexnames").splitlines()
                             if ln.count("\t") >= 1)
                self._lexnames = [names.get(f"{i:02d}", str(i)) for i in range(len(names))]
            else:
                self._lexnames = LEXNAMES
        return self._lexnames

    def tag_counts(self) -> dict[str, int]:
        """sense key -> times tagged in the semantic concordances (cntlist.rev)."""
        if self._counts is None:
            counts: dict[str, int] = {}
            if (self.dir / "cntlist.rev").exists():
                for line in self._read("cntlist.rev").splitlines():
                    t = line.split(" ")
                    if len(t) == 3:
                        counts[t[0]] = int(t[2])
            self._counts = counts
        return self._counts

    def inflections(self) -> dict[str, list[str]]:
        """base lemma -> irregular inflected forms, from the *.exc files (all pos)."""
        if self._forms is None:
            forms: dict[str, set[str]] = {}
            for p in _FILES.values():
                if not (self.dir / f"{p}.exc").exists():
                    continue
                for line in self._read(f"{p}.exc").splitlines():
                    t = line.split()
                    for base in t[1:]:
                        if base != t[0]:
                            forms.setdefault(base, set()).add(t[0])
            self._forms = {k: sorted(v) for k, v in forms.items()}
        return self._forms

    # -- synsets ----------------------------------------------------------------------------
    def lines(self, p: str) -> dict[str, str]:
        """key -> data line of every synset of data-file pos ``p``, in file order: one split
        of the file (milliseconds), then a dict lookup per synset instead of a search."""
        table = self._lines.get(p)
        if table is None:
            table = self._lines[p] = {p + ln[:8]: ln for ln in self.data(p).split("\n")
                                      if ln and not ln.startswith("  ")}
            self._line_of.update(table)
        return table

    def line(self, key: str) -> str:
        line = self._line_of.get(key) or (self._lines.get(key[0]) or self.lines(key[0])).get(key)
        if line is None:
            raise WordNetError(f"no synset at offset {key[1:]} of data.{_FILES[key[0]]}")
        return line

    def synset(self, key: str) -> Synset:
        return parse_line(key, self.line(key))

    def keys(self, pos: Iterable[str] = ALL_POS) -> Iterator[tuple[str, str]]:
        """(key, line) of every synset of the given parts of speech, in file order."""
        for p in _normalize_pos(pos):
            yield from self.lines(p).items()

    def count(self, pos: Iterable[str] = ALL_POS) -> int:
        return sum(len(self.lines(p)) for p in _normalize_pos(pos))

    def ident(self, key: str, syn: Synset | None = None) -> tuple[str, str, str]:
        """(handle, name, ss_type) of a synset, e.g. ('mug.n.04', 'mug', 'n')."""
        got = self._ident.get(key)
        if got is None:
            if syn is None:
                t = self.line(key).split(" ", 5)
                first = _clean(t[4])[0] if t[4].endswith(")") else t[4]
                ss_type = t[2]
            else:
                first, ss_type = syn.words[0], syn.pos
            lemma = first.lower()
            sense = self.sense_number(key[0], lemma, key[1:])
            got = (f"{lemma}.{ss_type}.{sense:02d}", first.replace("_", " "), ss_type)
            self._ident[key] = got
        return got

    def handle(self, key: str) -> str:
        return self.ident(key)[0]

    def words(self, key: str) -> tuple[str, ...]:
        """The lemmas of a synset (markers removed), without parsing its pointers."""
        got = self._words.get(key)
        if got is None:
            line = self.line(key)
            w = int(line[14:16], 16)
            got = tuple(_clean(x)[0] for x in line.split(" ", 4 + 2 * w)[4 : 4 + 2 * w : 2])
            self._words[key] = got
        return got

    def sense_number(self, p: str, lemma: str, offset: str) -> int:
        """1-based position of ``offset`` in the index entry of ``lemma`` (lower case)."""
        i = (self._index.get(p) or self.index(p)).get(lemma, "").find(offset)
        if i < 0:
            raise WordNetError(f"'{lemma}' has no sense {offset} in index.{_FILES[p]}")
        return i // 9 + 1

    def lookup(self, handle: str) -> str:
        """The key of an NLTK-style handle: ``mug.n.04`` -> ``n03797390``."""
        try:
            lemma, pos, num = handle.rsplit(".", 2)
            n = int(num)
        except ValueError:
            raise WordNetError(f"'{handle}' is not a synset handle like 'dog.n.01'") from None
        p = "a" if pos == "s" else pos
        if p not in _FILES:
            raise WordNetError(f"'{handle}': unknown pos '{pos}' (use n, v, a, s or r)")
        offsets = self.index(p).get(lemma.lower().replace(" ", "_"), "")
        if not 1 <= n <= (len(offsets) + 1) // 9:
            raise WordNetError(f"'{handle}': no such sense in WordNet 3.0")
        key = p + offsets[9 * (n - 1) : 9 * n - 1]
        real = self.ident(key)[2]
        if real != pos:
            raise WordNetError(f"'{handle}' is pos '{real}': {lemma}.{real}.{n:02d}")
        return key

    def ref(self, key: str) -> str:
        """The opaque names-only ref of a synset (same in every chunk)."""
        ref = self._ref_of.get(key)
        if ref is None:
            digest = hashlib.blake2b(key.encode(), key=_GOLD_KEY, digest_size=6).hexdigest()
            ref = self._ref_of[key] = "wn:" + digest
            self._refs[ref] = key
        return ref

    def context(self, key: str, syn: Synset | None = None) -> list[str]:
        """Names a crawler would see next to a concept: synonyms, then neighbours' names
        (pointer order: hypernyms first), at most CONTEXT_MAX, without the concept's own."""
        got = self._context.get(key)
        if got is None:
            syn = syn or self.synset(key)
            seen = {syn.words[0].replace("_", " ")}
            names: list[str] = []
            candidates = chain((w.replace("_", " ") for w in syn.words[1:]),
                               (self.ident(t)[1] for _, t, _ in syn.pointers))
            for name in candidates:
                if name not in seen:
                    seen.add(name)
                    names.append(name)
                    if len(names) >= CONTEXT_MAX:
                        break
            got = self._context[key] = tuple(names)
        return list(got)

    def pointer_fields(self, key: str, symbols: tuple[str, ...], target: str) -> list[str]:
        """The source/target fields of the pointers of ``key`` toward ``target`` whose
        symbol is one of ``symbols``: a search of the raw line for the target's offset."""
        return _fields(self.line(key), symbols, target[0], f" {target[1:]} ")

    def sense_key_prefix(self, syn: Synset) -> tuple[str, str]:
        """The parts of a senseidx(5WN) key shared by a synset's words, around the lex id:
        ``('%1:05:', '::')`` for ``dog%1:05:00::``; a satellite's ends with its head word
        and the head's lex id (``0%5:00:00:cardinal:00``)."""
        head = "::"
        if syn.pos == "s":
            for sym, t, _ in syn.pointers:
                if sym == "&":
                    head = self._heads.get(t, "")
                    if not head:
                        hs = self.synset(t)
                        head = f":{hs.words[0].lower()}:{lex_id_field(hs.lex_ids[0])}"
                        self._heads[t] = head
                    break
        return f"%{_SS_NUM[syn.pos]}:{syn.lex_filenum:02d}:", head

    def sense_key(self, syn: Synset, i: int) -> str:
        """senseidx(5WN) key of word ``i`` of ``syn``: ``dog%1:05:00::``."""
        mid, tail = self.sense_key_prefix(syn)
        return f"{syn.words[i].lower()}{mid}{lex_id_field(syn.lex_ids[i])}{tail}"

    def bfs(self, seeds: Iterable[str], limit: int | None) -> list[str]:
        """Keys of up to ``limit`` synsets reached from the seed handles over all pointers."""
        order: list[str] = []
        seen: set[str] = set()
        queue: deque[str] = deque()
        for s in seeds:
            k = self.lookup(s)
            if k not in seen:
                seen.add(k)
                queue.append(k)
        while queue and (limit is None or len(order) < limit):
            k = queue.popleft()
            order.append(k)
            for _, t, _ in self.synset(k).pointers:
                if t not in seen:
                    seen.add(t)
                    queue.append(t)
        return order

    def select(self, pos: Iterable[str] = ALL_POS, limit: int | None = None,
               seeds: Iterable[str] | None = None) -> Iterator[tuple[str, str]]:
        """(key, line) of the chosen slice: the first ``limit`` synsets of a breadth-first
        walk from ``seeds`` (over every pos; ``pos`` then filters), else of file order."""
        if seeds is not None:
            allowed = set(_normalize_pos(pos))
            for k in self.bfs(seeds, limit):
                if k[0] in allowed:
                    yield k, self.line(k)
            return
        for n, item in enumerate(self.keys(pos)):
            if limit is not None and n >= limit:
                return
            yield item

    # -- edges ------------------------------------------------------------------------------
    def edges_of(self, syn: Synset) -> dict[tuple[str, str, str], dict[str, Any]]:
        """(src key, type, dst key) -> props of the edges this synset owns.

        One edge per relation instance, owned by exactly one synset: a symmetric pair by the
        canonical end (the other end defers when it is pointed back at), an inverse pointer
        by the forward end. The owner adds the lemma pairs of the other end's pointers, so
        nothing WordNet says is lost and no two chunks assert the same edge. One search of
        the other end's line per pointer (for the offset of this synset)."""
        sk = syn.key
        sp, soff = sk[0], sk[1:]
        needle = f" {soff} "
        srank = (_RANK[syn.pos], soff)
        idents, line_of = self._ident, self._line_of
        out: dict[tuple[str, str, str], dict[str, Any]] = {}
        for sym, tk, st in syn.pointers:
            rule = POINTERS.get(sym)
            if rule is None:
                continue
            etype, kind, mode, inverse = rule
            back: list[str] | tuple[()] = ()  # the other end's fields toward this synset
            if mode is INVERSE:
                line = line_of.get(tk) or self.line(tk)
                if _points(line, _FORWARD[etype], sp, needle):
                    continue  # the forward end owns it
                src, dst, st = tk, sk, st[2:] + st[:2]
            else:
                src, dst = sk, tk
                if mode is SYMMETRIC and tk != sk:
                    line = line_of.get(tk) or self.line(tk)
                    # the other end's ss_type from its line's third field (fixed columns)
                    tpos = line[12] if line[8] == line[11] == line[13] == " " else \
                        (idents.get(tk) or self.ident(tk))[2]
                    if srank < (_RANK[tpos], tk[1:]):  # the canonical end owns it if pointed back
                        if _points(line, (sym,), sp, needle):
                            continue
                    else:
                        back = _fields(line, (sym,), sp, needle)
                elif inverse and st != "0000":
                    line = line_of.get(tk) or self.line(tk)
                    back = _fields(line, (inverse,), sp, needle)
            key = (src, etype, dst)
            props = out.get(key)
            if props is None:
                props = out[key] = {"kind": kind} if kind else {}
            elif kind and props.get("kind") != kind:
                kinds = set(props.get("kinds", [props.get("kind")])) | {kind}
                props["kinds"] = sorted(kinds, key=_KIND_ORDER.index)
                props["kind"] = props["kinds"][0]
            if st == "0000" and not back:
                continue
            fields = [st] if st != "0000" else []
            # the other end's lexical pointers, seen from this end
            fields += [f[2:] + f[:2] for f in back if f != "0000"]
            if fields:
                a = self.words(src) if src != sk else syn.words
                b = self.words(dst) if dst != sk else syn.words
                lemmas = props.setdefault("lemmas", [])
                for f in fields:
                    pair = [a[int(f[:2], 16) - 1], b[int(f[2:], 16) - 1]]
                    if pair not in lemmas:
                        lemmas.append(pair)
        return out


def _points(line: str, symbols: tuple[str, ...], pos: str, needle: str) -> bool:
    """Whether a data ``line`` has a pointer toward the synset of data pos ``pos`` and offset
    ``needle`` with a symbol in ``symbols`` (``_fields``, stopping at the first)."""
    bar = line.find(" | ")
    i = line.find(needle, 0, bar)
    while i >= 0:
        p = line[i + 10]  # the pointer's pos
        if (p == pos or p == "s" and pos == "a") and line[line.rfind(" ", 0, i) + 1 : i] in symbols:
            return True
        i = line.find(needle, i + 10, bar)
    return False


def _fields(line: str, symbols: tuple[str, ...], pos: str, needle: str) -> list[str]:
    """The source/target fields of the pointers in a data ``line`` toward the synset of data
    pos ``pos`` whose offset ``needle`` is (`` 02084071 ``), with a symbol in ``symbols``."""
    bar = line.find(" | ")
    out: list[str] = []
    i = line.find(needle, 0, bar)
    while i >= 0:
        j = i + 10  # the pointer's pos, then its source/target field
        p = line[j]
        if (p == pos or p == "s" and pos == "a") and line[line.rfind(" ", 0, i) + 1 : i] in symbols:
            out.append(line[j + 2 : j + 6])
        i = line.find(needle, j, bar)
    return out


def _normalize_pos(pos: Iterable[str]) -> list[str]:
    out: list[str] = []
    for p in pos:
        p = "a" if p == "s" else p
        if p not in _FILES:
            raise WordNetError(f"unknown part of speech '{p}' (use n, v, a, s or r)")
        if p not in out:
            out.append(p)
    return out
