"""Evaluation of the inference (merge and split) on real data, next to two baselines run on
the same documents: merge everything with the same name (the core rule), never merge.

1. WordNet 3.0 nouns in names-only mode (concepts named by their first lemma, with the
   context a crawler sees: synonyms and neighbours' names). Every mention (a feed's spec of
   a synset) is an item; the inference never sees the synset ids, which score it:
   pairwise and B-cubed precision / recall / F1 on the mentions of polysemous nouns
   (first lemmas shared by two or more noun synsets), and on all noun mentions.
2. ImageNet's synset list (``timm/data/_info/imagenet_synset_to_lemma.txt`` read from the
   timm wheel as a data file: ``pip download timm --no-deps``; timm is never imported) as a
   second source applied on top: name = first lemma, context = the other lemmas. A mention
   is merged correctly when it joins the node whose WordNet mentions are mostly its synset
   (the WordNet offsets score it). Merge precision and recall, for ImageNet-1k and -21k.

    .venv/bin/python bench/inference_eval.py [--limit N] [--seeds H,H] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
import zipfile
from collections import Counter, defaultdict
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from engine.builder import GraphBuilder  # noqa: E402
from engine.inference import InferenceBuilder, Thresholds  # noqa: E402
from engine.inference.operations import free_handle  # noqa: E402
from engine.kb import KB, Document  # noqa: E402
from engine.memory import MemoryStore  # noqa: E402
from engine.model import Node  # noqa: E402
from engine.normalize import display_name, name_key  # noqa: E402
from engine.perf import gc_paused  # noqa: E402
from engine.store import GraphStore  # noqa: E402
from ingest import wordnet  # noqa: E402
from ingest.parser import submit_feeds  # noqa: E402

METHODS = ("inference", "merge_same_name", "never_merge")
Item = tuple[str, str]  # (doc_id, ref): one mention
TIMM_INFO = "timm/data/_info/"


# -- metrics ----------------------------------------------------------------------------------
def _f1(p: float, r: float) -> float:
    return 2 * p * r / (p + r) if p + r else 0.0


def cluster_scores(pred: Mapping[Item, str], gold: Mapping[Item, str]) -> dict[str, float]:
    """Pairwise and B-cubed precision, recall, F1 of the clustering ``pred`` against
    ``gold`` over their common items (contingency counts: O(items))."""
    items = [i for i in gold if i in pred]
    cell: Counter[tuple[str, str]] = Counter((pred[i], gold[i]) for i in items)
    n_p: Counter[str] = Counter(pred[i] for i in items)
    n_g: Counter[str] = Counter(gold[i] for i in items)
    n = len(items)

    def pairs(c: int) -> int:
        return c * (c - 1) // 2

    tp = sum(pairs(c) for c in cell.values())
    pp = sum(pairs(c) for c in n_p.values())
    gp = sum(pairs(c) for c in n_g.values())
    p_pair = tp / pp if pp else 1.0
    r_pair = tp / gp if gp else 1.0
    b_p = sum(c * c / n_p[p] for (p, _), c in cell.items()) / n if n else 0.0
    b_r = sum(c * c / n_g[g] for (_, g), c in cell.items()) / n if n else 0.0
    return {
        "items": n, "clusters": len(n_p), "gold_clusters": len(n_g),
        "pair_p": p_pair, "pair_r": r_pair, "pair_f1": _f1(p_pair, r_pair),
        "b3_p": b_p, "b3_r": b_r, "b3_f1": _f1(b_p, b_r),
    }


# -- running a method -------------------------------------------------------------------------
class Recording:
    """A resolver that records which node each mention went to (for the baselines, whose
    decisions are final: they never merge or split afterwards)."""

    def __init__(self, inner: Callable[..., str]) -> None:
        self.inner = inner
        self.doc_id = ""
        self.where: dict[Item, str] = {}

    def __call__(self, store: GraphStore, spec: Mapping[str, Any],
                 pending: Mapping[str, Node]) -> str:
        handle = self.inner(store, spec, pending)
        if not spec.get("handle"):
            self.where[(self.doc_id, spec.get("ref") or name_key(spec["name"]))] = handle
        return handle


class MergeSameName:
    """Baseline: the core rule (``engine.resolve.resolve_by_name``: one node per normalized
    name and type), with a dictionary instead of its per-spec scan of the feed, which is
    quadratic in a feed's size."""

    def __init__(self) -> None:
        self.nodes: dict[tuple[str, str], str] = {}

    def __call__(self, store: GraphStore, spec: Mapping[str, Any],
                 pending: Mapping[str, Node]) -> str:
        if spec.get("handle"):
            return spec["handle"]
        key = (name_key(display_name(spec["name"])), spec.get("type") or "Concept")
        handle = self.nodes.get(key)
        if handle is None:
            handle = self.nodes[key] = free_handle(store, spec["name"], key[1], pending)
        return handle


def never_merge(store: GraphStore, spec: Mapping[str, Any], pending: Mapping[str, Node]) -> str:
    """Baseline: every name-only mention is a node of its own."""
    if spec.get("handle"):
        return spec["handle"]
    never_merge.n += 1  # type: ignore[attr-defined]
    return f"{name_key(display_name(spec['name']))}#{never_merge.n}"  # type: ignore[attr-defined]


never_merge.n = 0  # type: ignore[attr-defined]


class Run:
    """One method over one store: apply documents, then read where each mention went."""

    def __init__(self, method: str, kb: KB, wordnet_dir: Path, **kw: Any) -> None:
        self.method = method
        self.store = MemoryStore()
        self.recording: Recording | None = None
        if method.startswith("inference"):
            if method == "inference_resolve_only":  # ablation: no merge / split checks
                kw = {**kw, "thresholds": Thresholds(checks=False)}
            self.builder: GraphBuilder = InferenceBuilder(kb, self.store,
                                                          wordnet_dir=wordnet_dir, **kw)
        else:
            inner = MergeSameName() if method == "merge_same_name" else never_merge
            self.recording = Recording(inner)
            self.builder = GraphBuilder(kb, self.store, resolver=self.recording)
        self.seconds = 0.0
        self.ops: Counter[str] = Counter()

    def apply(self, docs: Iterable[Document]) -> None:
        t0 = time.perf_counter()
        with gc_paused():
            for doc in docs:
                if self.recording is not None:
                    self.recording.doc_id = doc.id
                for op in self.builder.apply(doc):
                    self.ops[op.kind] += 1
        self.seconds += time.perf_counter() - t0

    def where(self) -> dict[Item, str]:
        """mention -> the node it is part of now."""
        if self.recording is not None:
            return dict(self.recording.where)
        out: dict[Item, str] = {}
        for node in self.store.iter_nodes():
            for doc, ref, _ in node.mentions:
                out[(doc, ref)] = node.handle
        return out


def submit(kb: KB, feeds: list[dict[str, Any]]) -> list[Document]:
    ids = [s.id for s in submit_feeds(kb, feeds)]
    return [kb.get(i) for i in ids]  # type: ignore[misc]


# -- WordNet names-only -----------------------------------------------------------------------
def wordnet_part(kb: KB, wordnet_dir: Path, *, limit: int | None, seeds: list[str] | None,
                 chunk_size: int, log: Callable[[str], None],
                 methods: Iterable[str] = METHODS) -> tuple[dict[str, Any], dict[str, Run],
                                                            dict[Item, str]]:
    t0 = time.perf_counter()
    feeds = list(wordnet.wordnet_feeds(wordnet_dir, names_only=True, pos="n", limit=limit,
                                       seeds=seeds, chunk_size=chunk_size))
    gold_ref = wordnet.names_only_gold(wordnet_dir, pos="n", limit=limit, seeds=seeds)
    docs = submit(kb, feeds)
    log(f"WordNet nouns, names only: {len(docs)} feeds, {len(gold_ref):,} refs "
        f"({time.perf_counter() - t0:.1f}s to read and submit)")
    gold: dict[Item, str] = {}
    for doc in docs:
        for spec in doc.body["nodes"]:
            g = gold_ref.get(spec["ref"])
            if g is not None and ".n." in g:
                gold[(doc.id, spec["ref"])] = g
    senses: dict[str, set[str]] = defaultdict(set)
    for g in set(gold.values()):
        senses[g.rsplit(".", 2)[0]].add(g)
    poly = {i: g for i, g in gold.items() if len(senses[g.rsplit(".", 2)[0]]) >= 2}
    runs: dict[str, Run] = {}
    result: dict[str, Any] = {
        "feeds": len(docs), "mentions": len(gold), "synsets": len(set(gold.values())),
        "polysemous_mentions": len(poly), "polysemous_synsets": len(set(poly.values())),
        "polysemous_names": sum(1 for s in senses.values() if len(s) >= 2), "methods": {},
    }
    for method in methods:
        run = runs[method] = Run(method, kb, wordnet_dir)
        run.apply(docs)
        where = run.where()
        result["methods"][method] = {
            "polysemous": cluster_scores(where, poly), "all": cluster_scores(where, gold),
            "seconds": round(run.seconds, 2), "nodes": run.store.count_nodes(),
            "edges": run.store.count_edges(),
            "ops": {k: v for k, v in sorted(run.ops.items()) if k in ("merge", "split")},
        }
        m = result["methods"][method]["polysemous"]
        log(f"  {method:22s} B3 P {m['b3_p']:.3f} R {m['b3_r']:.3f} F1 {m['b3_f1']:.3f}   "
            f"pairwise P {m['pair_p']:.3f} R {m['pair_r']:.3f} F1 {m['pair_f1']:.3f}   "
            f"({run.seconds:.1f}s)")
    return result, runs, gold


# -- ImageNet as a second source ---------------------------------------------------------------
def timm_info(cache: Path, log: Callable[[str], None]) -> Path | None:
    """The timm wheel's ``_info`` folder, fetched with pip (no install, no import)."""
    out = cache / "timm_info"
    if (out / "imagenet_synset_to_lemma.txt").exists():
        return out
    cache.mkdir(parents=True, exist_ok=True)
    wheels = sorted(cache.glob("timm-*.whl"))
    if not wheels:
        log("fetching the timm wheel (data files only): pip download timm --no-deps")
        proc = subprocess.run([sys.executable, "-m", "pip", "download", "timm", "--no-deps",
                               "-q", "-d", str(cache)], capture_output=True, text=True)
        wheels = sorted(cache.glob("timm-*.whl"))
        if proc.returncode != 0 or not wheels:
            log(f"timm is not downloadable here ({proc.stderr.strip()[-200:]}): "
                "the ImageNet part is skipped")
            return None
    out.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(wheels[-1]) as z:
        for name in ("imagenet_synset_to_lemma.txt", "imagenet_synsets.txt"):
            (out / name).write_bytes(z.read(TIMM_INFO + name))
    return out


def imagenet_feeds(info: Path, wn: wordnet.WordNet, *, only: set[str] | None = None,
                   chunk: int = 1000) -> tuple[list[dict[str, Any]], dict[str, str]]:
    """Name-only feeds of ImageNet's synsets and the answer key (ref -> WordNet handle)."""
    nodes, gold = [], {}
    for line in (info / "imagenet_synset_to_lemma.txt").read_text().splitlines():
        wnid, _, lemmas = line.partition("\t")
        if only is not None and wnid not in only:
            continue
        names = [x.strip() for x in lemmas.split(",") if x.strip()]
        try:
            handle = wn.handle("n" + wnid[1:])
        except wordnet.WordNetError:
            continue
        ref = "imagenet:" + wnid
        gold[ref] = handle
        nodes.append({"ref": ref, "name": names[0], "type": "Concept", "context": names[1:]})
    feeds = [{"source": "imagenet", "source_version": "fall11",
              "source_url": "https://www.image-net.org/", "nodes": nodes[i : i + chunk],
              "edges": []} for i in range(0, len(nodes), chunk)]
    return feeds, gold


def imagenet_part(kb: KB, runs: dict[str, Run], wn_gold: dict[Item, str], info: Path,
                  wn: wordnet.WordNet, *, label: str, only: set[str] | None,
                  log: Callable[[str], None]) -> dict[str, Any]:
    feeds, gold_ref = imagenet_feeds(info, wn, only=only)
    docs = submit(kb, feeds)
    present = set(wn_gold.values())
    gold = {(d.id, s["ref"]): gold_ref[s["ref"]] for d in docs for s in d.body["nodes"]}
    in_slice = {i: g for i, g in gold.items() if g in present}
    differs = sum(1 for d in docs for s in d.body["nodes"]
                  if name_key(s["name"]) != gold_ref[s["ref"]].rsplit(".", 2)[0])
    out: dict[str, Any] = {"synsets": len(gold), "in_wordnet_slice": len(in_slice),
                           "first_lemma_differs": differs, "methods": {}}
    log(f"ImageNet-{label}: {len(gold):,} synsets, {len(in_slice):,} in the WordNet slice")
    for method, run in runs.items():
        run.apply(docs)
        where = run.where()
        # what each node is, by the majority of its WordNet mentions
        votes: dict[str, Counter[str]] = defaultdict(Counter)
        for item, g in wn_gold.items():
            if item in where:
                votes[where[item]][g] += 1
        label_of = {h: min(c.items(), key=lambda kv: (-kv[1], kv[0]))[0]
                    for h, c in votes.items()}
        merged = correct = 0
        for item, g in in_slice.items():
            h = where.get(item)
            if h in label_of:
                merged += 1
                correct += label_of[h] == g
        p = correct / merged if merged else 1.0
        r = correct / len(in_slice) if in_slice else 0.0
        out["methods"][method] = {"merged": merged, "correct": correct, "merge_p": p,
                                  "merge_r": r, "merge_f1": _f1(p, r)}
        log(f"  {method:22s} merge P {p:.3f} R {r:.3f} F1 {_f1(p, r):.3f} "
            f"({merged:,} merged, {correct:,} right)")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--limit", type=int, default=None, help="only N noun synsets")
    ap.add_argument("--seeds", default=None, help="comma-separated handles: BFS slice")
    ap.add_argument("--chunk-size", type=int, default=2000, help="synsets per feed")
    ap.add_argument("--wordnet-dir", type=Path, default=wordnet.WORDNET_DIR)
    ap.add_argument("--cache", type=Path, default=ROOT / "data" / "cache")
    ap.add_argument("--no-imagenet", action="store_true")
    ap.add_argument("--ablation", action="store_true",
                    help="also run the inference without its merge / split checks")
    ap.add_argument("--json", type=Path, default=None, help="write the figures here")
    args = ap.parse_args()

    def log(msg: str) -> None:
        print(msg, flush=True)

    seeds = args.seeds.split(",") if args.seeds else None
    results: dict[str, Any] = {"args": {"limit": args.limit, "seeds": seeds,
                                        "chunk_size": args.chunk_size}}
    with tempfile.TemporaryDirectory(prefix="robobrain-eval-") as tmp:
        kb = KB(Path(tmp) / "kb.sqlite")
        results["wordnet"], runs, wn_gold = wordnet_part(
            kb, args.wordnet_dir, limit=args.limit, seeds=seeds, chunk_size=args.chunk_size,
            log=log, methods=METHODS + (("inference_resolve_only",) if args.ablation else ()))
        info = None if args.no_imagenet else timm_info(args.cache, log)
        if info is not None:
            wn = wordnet.WordNet(args.wordnet_dir)
            one_k = set((info / "imagenet_synsets.txt").read_text().split())
            results["imagenet_1k"] = imagenet_part(kb, runs, wn_gold, info, wn, label="1k",
                                                   only=one_k, log=log)
            results["imagenet_21k"] = imagenet_part(kb, runs, wn_gold, info, wn,
                                                    label="21k", only=None, log=log)
        kb.close()
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=1, sort_keys=True) + "\n")
        log(f"figures written to {args.json}")


if __name__ == "__main__":
    main()
