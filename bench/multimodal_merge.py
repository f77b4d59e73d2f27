"""Does media help decide a merge? Merge precision / recall with and without appearance.

Held-out partner mentions name pybullet_data models ambiguously ("toy" is the duck, the teddy
or the lego brick; "robot" is the Panda, the KUKA or the R2D2). Each mention carries a context
(words drawn from its model's WordNet synset: synonyms, neighbours' names and gloss words, plus
generic words any partner writes) and one image: a fresh render from a random camera, never one
of the ingest's views. For every pair of mentions of one name the decision is "merge" (same
model) or not, scored against the truth:

- context: the engine's own overlap coefficient (engine.inference.context.overlap) against
  the engine's link threshold (Thresholds.link) -- what the inference does today;
- context, tuned: the same score with its threshold chosen on the training folds;
- media: the cosine of the two images' descriptors (ingest/image_features.py), threshold
  chosen on the training folds;
- context + media: (1 - w) * overlap + w * cosine, w and threshold chosen on the training folds.

Folds split the mentions (3 folds, pairs inside one fold): thresholds are never chosen on the
pairs they are scored on. Robots share one synset (automaton.n.02), so their contexts cannot
tell them apart: that is where appearance should help.

    .venv/bin/python bench/multimodal_merge.py [--mentions 6] [--size 64] [--seed 0] [--json]
"""

from __future__ import annotations

import argparse
import json
import random
import re
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from itertools import combinations
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from engine.inference.builder import Thresholds  # noqa: E402
from engine.inference.context import overlap  # noqa: E402
from ingest.image_features import cosine  # noqa: E402
from ingest.pybullet_objects import data_path, load_mapping, render_model  # noqa: E402

# the ambiguous name each partner uses -> the models it may mean
GROUPS: dict[str, tuple[str, ...]] = {
    "toy": ("duck", "teddy", "lego"),
    "block": ("cube", "jenga block"),
    "robot": ("panda", "kuka iiwa", "r2d2"),
    "container": ("mug", "tray"),
    "thing": ("soccer ball", "table", "racecar"),
}
GENERIC = ("object", "item", "thing", "lab", "home", "picture", "photo", "scene", "shelf",
           "room", "white", "small", "new", "robot")
STOP = {"that", "with", "which", "used", "usually", "from", "have", "having", "made", "into",
        "other", "such", "their", "them", "they", "this", "than", "when", "where", "something"}
FOLDS = 3


@dataclass(frozen=True)
class Mention:
    name: str
    model: str
    context: tuple[str, ...]
    feature: np.ndarray


def context_pool(synset: str) -> list[str]:
    """Words a crawler sees next to a synset: synonyms, neighbours' names, gloss words."""
    from ingest.wordnet import WordNet

    wn = WordNet()
    key = wn.lookup(synset)
    gloss = wn.synset(key).gloss.split(";")[0]
    words = [w for w in re.findall(r"[a-z]{4,}", gloss.lower()) if w not in STOP]
    return list(dict.fromkeys([*wn.context(key), *words]))


def make_mentions(per_model: int, size: int, seed: int,
                  log: Callable[[str], None] = lambda s: None) -> list[Mention]:
    """``per_model`` mentions of every model in GROUPS, each with a fresh random view."""
    rng = random.Random(seed)
    entries = {e.name: e for e in load_mapping()}
    out: list[Mention] = []
    for name, models in GROUPS.items():
        for model in models:
            entry = entries[model]
            pool = context_pool(entry.synset)
            angles = [(rng.uniform(0, 360), rng.uniform(-60, -10)) for _ in range(per_model)]
            _, _, _, feats = render_model(data_path() / entry.urdf, size=size, angles=angles)
            for f in feats:
                own = rng.sample(pool, min(len(pool), rng.randint(1, 4)))
                noise = rng.sample(GENERIC, rng.randint(1, 3))
                out.append(Mention(name, model, tuple(own + noise), f))
            log(f"  {name}: {model} ({len(pool)} context words)")
    return out


def pairs_of(mentions: Sequence[Mention], idx: Sequence[int]) -> list[tuple[float, float, bool]]:
    """(context overlap, image cosine, same model) for each pair of one name within idx."""
    out = []
    for i, j in combinations(idx, 2):
        a, b = mentions[i], mentions[j]
        if a.name == b.name:
            out.append((overlap(a.context, set(b.context)), cosine(a.feature, b.feature),
                        a.model == b.model))
    return out


def prf(pred: Sequence[bool], truth: Sequence[bool]) -> tuple[float, float, float]:
    tp = sum(p and t for p, t in zip(pred, truth, strict=True))
    fp = sum(p and not t for p, t in zip(pred, truth, strict=True))
    fn = sum(t and not p for p, t in zip(pred, truth, strict=True))
    p = tp / (tp + fp) if tp + fp else 1.0
    r = tp / (tp + fn) if tp + fn else 1.0
    return p, r, (2 * p * r / (p + r) if p + r else 0.0)


GRID_T = [round(x, 3) for x in np.linspace(0.0, 1.0, 41)]
GRID_W = [0.0, 0.25, 0.5, 0.75, 1.0]


def tune(train: Sequence[tuple[float, float, bool]], weights: Sequence[float]
         ) -> tuple[float, float]:
    """(w, threshold) with the best F1 on the training pairs (ties: the smaller w, then t)."""
    truth = [t for _, _, t in train]
    best = (-1.0, 0.0, 0.0)
    for w in weights:
        scores = [(1 - w) * c + w * m for c, m, _ in train]
        for t in GRID_T:
            f1 = prf([s >= t for s in scores], truth)[2]
            if f1 > best[0] + 1e-12:
                best = (f1, w, t)
    return best[1], best[2]


def evaluate(mentions: Sequence[Mention], seed: int) -> dict[str, Any]:
    """Per-method precision / recall / F1, pooled over the test folds."""
    rng = random.Random(seed + 1)
    order = list(range(len(mentions)))
    rng.shuffle(order)
    folds = [order[k::FOLDS] for k in range(FOLDS)]
    methods: dict[str, tuple[list[bool], list[bool]]] = {
        m: ([], []) for m in ("context", "context, tuned", "media", "context + media")}
    chosen: dict[str, list[tuple[float, float]]] = {m: [] for m in methods}
    link = Thresholds().link
    for k in range(FOLDS):
        test = pairs_of(mentions, folds[k])
        train = [p for j in range(FOLDS) if j != k for p in pairs_of(mentions, folds[j])]
        rules = {"context": (0.0, link), "context, tuned": tune(train, [0.0]),
                 "media": tune(train, [1.0]), "context + media": tune(train, GRID_W)}
        for m, (w, t) in rules.items():
            chosen[m].append((w, t))
            methods[m][0].extend((1 - w) * c + w * s >= t for c, s, _ in test)
            methods[m][1].extend(truth for _, _, truth in test)
    out: dict[str, Any] = {"pairs": len(methods["context"][1]),
                           "same_model_pairs": sum(methods["context"][1]), "methods": {}}
    for m, (pred, truth) in methods.items():
        p, r, f1 = prf(pred, truth)
        out["methods"][m] = {"precision": round(p, 3), "recall": round(r, 3), "f1": round(f1, 3),
                             "w_t_per_fold": chosen[m]}
    return out


def views_nn(size: int, views: int = 4) -> tuple[int, int]:
    """Leave-one-out 1-NN over the ingest's own views of every mapped model: how many views'
    nearest other view (descriptor cosine) is of their own model, out of how many."""
    from ingest.image_features import nearest
    from ingest.pybullet_objects import measure_model

    feats = {}
    for e in load_mapping():
        for i, f in enumerate(measure_model(e, size=size, views=views).features):
            feats[(e.name, i)] = f
    hits = 0
    for q, v in feats.items():
        [(best, _)] = nearest(v, {f"{n}|{i}": w for (n, i), w in feats.items() if (n, i) != q}, 1)
        hits += best.split("|")[0] == q[0]
    return hits, len(feats)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mentions", type=int, default=6, help="mentions per model")
    ap.add_argument("--size", type=int, default=64, help="render size, pixels")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    mentions = make_mentions(args.mentions, args.size, args.seed,
                             log=lambda s: print(s, file=sys.stderr))
    res = evaluate(mentions, args.seed)
    res.update(mentions=len(mentions), seed=args.seed, size=args.size)
    res["views_nn"] = views_nn(args.size)
    if args.json:
        print(json.dumps(res))
        return 0
    print(f"{len(mentions)} held-out mentions, {res['pairs']} same-name pairs "
          f"({res['same_model_pairs']} of one model); {FOLDS} folds, thresholds from training "
          "folds")
    hits, n = res["views_nn"]
    print(f"descriptors: {hits} of {n} ingest views have a view of their own model as nearest")
    print(f"{'method':18s} {'precision':>9s} {'recall':>7s} {'F1':>6s}   (w, threshold) per fold")
    for m, r in res["methods"].items():
        wt = ", ".join(f"({w:g}, {t:g})" for w, t in r["w_t_per_fold"])
        print(f"{m:18s} {r['precision']:9.3f} {r['recall']:7.3f} {r['f1']:6.3f}   {wt}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
