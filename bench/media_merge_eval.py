"""Merge precision / recall of the engine's resolver with and without the media signal.

bench/multimodal_merge.py scores pairwise decision rules on their own; this bench runs the
real thing: every held-out mention is a partner feed (a name-only spec with its context, an
Image it HasAppearance, the image's DeepFeature with the vector in the media store) applied
by the engine's InferenceBuilder, once as it is (context only) and once with
engine/inference/media_signal.py. The mentions are bench/multimodal_merge.py's (names shared
by several pybullet_data models, "toy" = duck / teddy / lego, contexts drawn from each model's
WordNet synset plus generic words, one fresh random-camera render each).

Score: for every pair of mentions of one name, "merged" means the engine put both on one node
at the end; truth is "same model". Pairwise precision / recall, pooled over 3 folds. The
media signal's (weight, pivot) is chosen on each fold's training mentions (best F1 of a run
over them), never on the fold it is scored on; the context-only engine has nothing to tune.

    nice -n 10 .venv/bin/python bench/media_merge_eval.py [--mentions 6] [--size 64] [--json]
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import tempfile
from collections.abc import Sequence
from itertools import combinations
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from multimodal_merge import Mention, make_mentions, prf  # noqa: E402

from api.runtime import open_engine  # noqa: E402
from engine.inference.media_signal import MediaSignal  # noqa: E402
from engine.media import LocalMediaStore  # noqa: E402
from engine.settings import Settings  # noqa: E402
from ingest.parser import submit_feeds  # noqa: E402
from learners.publish import npz_bytes  # noqa: E402

FOLDS = 3
GRID_WEIGHT = (0.5, 0.75, 1.0)
GRID_PIVOT = (0.6, 0.65, 0.7, 0.75, 0.8)


def mention_feed(i: int, m: Mention, key: str) -> dict[str, Any]:
    """One partner's feed: the ambiguous name, its context, its image and feature."""
    img, feat = f"bench.mention{i}.image", f"bench.mention{i}.feature"
    return {"source": f"partner{i % 5}", "nodes": [
        {"ref": "m", "name": m.name, "type": "Concept", "context": list(m.context)},
        {"handle": img, "name": f"mention {i} render", "type": "Image"},
        {"handle": feat, "name": f"mention {i} appearance", "type": "DeepFeature",
         "media": [{"key": key, "mime": "application/x-npz"}]}],
        "edges": [{"src": "m", "type": "HasAppearance", "dst": img},
                  {"src": img, "type": "UsesFeature", "dst": feat}]}


def run(mentions: Sequence[Mention], idx: Sequence[int], media: LocalMediaStore,
        keys: dict[int, str], signal: MediaSignal | None) -> list[tuple[bool, bool]]:
    """Apply the mentions ``idx`` (in that order) to a fresh engine; (merged, same model) for
    each same-name pair."""
    with tempfile.TemporaryDirectory() as d:
        engine = open_engine(Settings(data_dir=Path(d), starter_knowledge="none"))
        try:
            engine.builder.media_signal = signal
            subs = submit_feeds(engine.kb, [mention_feed(i, mentions[i], keys[i]) for i in idx])
            engine.drain()
            home: dict[str, str] = {}
            for node in engine.store.iter_nodes():
                for doc, _ref, _ctx in node.mentions:
                    home[doc] = node.handle
        finally:
            engine.close()
    node_of = {i: home.get(s.id, f"?{i}") for i, s in zip(idx, subs, strict=True)}
    return [(node_of[i] == node_of[j], mentions[i].model == mentions[j].model)
            for i, j in combinations(idx, 2) if mentions[i].name == mentions[j].name]


def f1_of(pairs: list[tuple[bool, bool]]) -> float:
    return prf([p for p, _ in pairs], [t for _, t in pairs])[2]


def evaluate(mentions: Sequence[Mention], media: LocalMediaStore, keys: dict[int, str],
             seed: int) -> dict[str, Any]:
    rng = random.Random(seed + 2)
    order = list(range(len(mentions)))
    rng.shuffle(order)
    folds = [order[k::FOLDS] for k in range(FOLDS)]
    pooled: dict[str, list[tuple[bool, bool]]] = {"context only": [], "context + media": []}
    chosen = []
    for k in range(FOLDS):
        train = [i for j in range(FOLDS) if j != k for i in folds[j]]
        best = max((f1_of(run(mentions, train, media, keys, MediaSignal(media, weight=w,
                                                                         pivot=p))), -w, -p)
                    for w in GRID_WEIGHT for p in GRID_PIVOT)
        w, p = -best[1], -best[2]
        chosen.append({"weight": w, "pivot": p, "train_f1": round(best[0], 3)})
        pooled["context only"] += run(mentions, folds[k], media, keys, None)
        pooled["context + media"] += run(mentions, folds[k], media, keys,
                                         MediaSignal(media, weight=w, pivot=p))
    out: dict[str, Any] = {"mentions": len(mentions), "chosen_per_fold": chosen, "methods": {}}
    for name, pairs in pooled.items():
        pr, rc, f1 = prf([p for p, _ in pairs], [t for _, t in pairs])
        out["methods"][name] = {"precision": round(pr, 3), "recall": round(rc, 3),
                                "f1": round(f1, 3), "pairs": len(pairs),
                                "merged_pairs": sum(p for p, _ in pairs)}
    out["same_model_pairs"] = sum(t for _, t in pooled["context only"])
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mentions", type=int, default=6, help="held-out mentions per model")
    ap.add_argument("--size", type=int, default=64, help="render size (px)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    a = ap.parse_args(argv)
    mentions = make_mentions(a.mentions, a.size, a.seed, log=lambda s: print(s, file=sys.stderr))
    with tempfile.TemporaryDirectory() as d:
        media = LocalMediaStore(Path(d), max_bytes=1 << 20)
        keys = {i: media.put(npz_bytes({"vector": m.feature}), mime="application/x-npz").key
                for i, m in enumerate(mentions)}
        res = evaluate(mentions, media, keys, a.seed)
    if a.json:
        print(json.dumps(res))
        return 0
    print(f"{res['mentions']} held-out mentions through the engine's resolver, "
          f"{res['methods']['context only']['pairs']} same-name pairs "
          f"({res['same_model_pairs']} of one model), {FOLDS} folds")
    print(f"{'engine':16s} {'precision':>9s} {'recall':>7s} {'F1':>6s} {'merged pairs':>13s}")
    for name, r in res["methods"].items():
        print(f"{name:16s} {r['precision']:9.3f} {r['recall']:7.3f} {r['f1']:6.3f} "
              f"{r['merged_pairs']:13d}")
    print("media signal chosen on the training folds: " + ", ".join(
        f"w={c['weight']} pivot={c['pivot']} (train F1 {c['train_f1']})"
        for c in res["chosen_per_fold"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
