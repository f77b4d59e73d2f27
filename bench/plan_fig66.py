"""Fig. 6.6 on the manipulation world: nDCG@3 against the number of feedbacks when the
object attributes come from (a) nothing, (b) one source, (c) the RoboBrain graph.

- (b) one source: attributes mined from WordNet 3.0 glosses (the object's first artifact /
  food sense and its hypernyms, keyword rules below): a real Internet-style source that
  misses many attributes (an egg's gloss never says fragile).
- (c) RoboBrain: the same WordNet feed plus a partner lab's labelled objects (the catalog's
  attributes for every other object, and the human), merged by the graph builder.

In (b) and (c) the attributes of every object are retrieved by one RQL query
(``map(λn → attributes n) $objects``) on a graph built from those feeds only. Simulated
users (``learners.coactive.users.population``: shared preferences over the true attributes,
personal perturbations, object-specific quirks, noisy feedback) judge with the true
attributes; TPP (Algorithm 1, ``learners.coactive.algorithms.TPP``) learns online from
click-one-to-replace-top feedback on a stream of contexts and is scored, after each
feedback, by mean nDCG@3 on held-out contexts. Candidates and features come from
``planners.manipulation`` (pybullet + OMPL), computed once per context and attribute source.

    .venv/bin/python bench/plan_fig66.py [--users 4] [--seeds 3] [--feedbacks 30]
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import rql  # noqa: E402
from engine.runtime import Engine  # noqa: E402
from engine.settings import Settings  # noqa: E402
from ingest.parser import submit_feeds  # noqa: E402
from ingest.wordnet import WordNet  # noqa: E402
from learners.coactive.algorithms import TPP, ranking  # noqa: E402
from learners.coactive.session import ndcg  # noqa: E402
from learners.coactive.users import population  # noqa: E402
from learners.coactive.world import Context as LearnerContext  # noqa: E402
from learners.coactive.world import ObjectSpec  # noqa: E402
from planners.manipulation import (  # noqa: E402
    ATTRIBUTES,
    CATALOG,
    TASK_CLASSES,
    features,
    make_context,
    sample_candidates,
    world_for,
)
from planners.manipulation.catalog import HUMAN  # noqa: E402

#: Keyword rules for mining attributes from WordNet glosses (whole words).
RULES: dict[str, tuple[str, ...]] = {
    "sharp": ("sharp", "blade", "blades", "cutting", "pointed", "edge tool"),
    "liquid": ("liquid", "liquids", "beverage", "beverages", "drink", "drinking", "water",
               "fluid", "fluids", "wine", "ink"),
    "hot": ("hot", "boil", "boiling", "heat", "heating", "cooking"),
    "electronic": ("electronic", "electrical", "electric", "computer", "telephone",
                   "telephony"),
    "fragile": ("fragile", "breakable", "brittle", "glass", "china", "porcelain", "shell"),
    "heavy": ("heavy", "weight", "weights"),
}
PROGRAM = ("attributes n := fetch ({name: n}) -> ['HasAttribute'] -> (v)\n"
           "map(λn → attributes n) $objects")
OBJECTS = [*CATALOG, HUMAN.name]


def wordnet_attributes(wn: WordNet) -> dict[str, set[str]]:
    """Attributes of each object from its WordNet gloss and its hypernyms' (3 levels)."""
    idx = wn.index("n")
    out: dict[str, set[str]] = {}
    for name in OBJECTS:
        offsets = idx.get(name, "").split()
        senses = [wn.synset("n" + o) for o in offsets]
        wanted = [s for s in senses if wn.lexname(s.lex_filenum) in
                  ("noun.artifact", "noun.food", "noun.object", "noun.animal")]
        if not wanted:
            continue
        text, frontier = [], [wanted[0]]
        for _ in range(4):
            nxt = []
            for s in frontier:
                text.append(s.gloss.lower())
                nxt += [wn.synset(t) for sym, t, _ in s.pointers if sym in ("@", "@i")]
            frontier = nxt
        blob = " ".join(text)
        found = {a for a, words in RULES.items()
                 if any(re.search(rf"\b{re.escape(w)}\b", blob) for w in words)}
        if found:
            out[name] = found
    return out


def feed(source: str, attrs: dict[str, set[str]]) -> dict[str, object]:
    nodes = [{"handle": a, "name": a, "type": "Attribute"} for a in ATTRIBUTES]
    nodes += [{"handle": n, "name": n, "type": "Object"} for n in attrs]
    edges = [{"src": n, "type": "HasAttribute", "dst": a}
             for n, s in sorted(attrs.items()) for a in sorted(s)]
    return {"source": source, "source_version": "1", "nodes": nodes, "edges": edges}


def retrieve(feeds: list[dict[str, object]]) -> dict[str, list[str]]:
    """Build a graph from ``feeds`` alone and ask it, with one RQL query, every object's
    attributes."""
    with tempfile.TemporaryDirectory() as tmp:
        eng = Engine(Settings(data_dir=Path(tmp) / "data", starter_knowledge="none"))
        try:
            submit_feeds(eng.kb, feeds)
            eng.drain()
            lists = rql.execute(eng.store, PROGRAM, params={"objects": OBJECTS})["result"]
        finally:
            eng.close()
    return {n: sorted({v["handle"] for v in vs} & set(ATTRIBUTES))
            for n, vs in zip(OBJECTS, lists, strict=True)}


def coverage(got: dict[str, list[str]]) -> str:
    truth = {n: (HUMAN if n == HUMAN.name else CATALOG[n]).attributes for n in OBJECTS}
    pairs = sum(len(t) for t in truth.values())
    hit = sum(len(set(got.get(n, ())) & t) for n, t in truth.items())
    wrong = sum(len(set(got.get(n, ())) - t) for n, t in truth.items())
    return f"{hit}/{pairs} true (object, attribute) pairs, {wrong} wrong"


def learner_context(ctx, phis: np.ndarray, attrs: dict[str, list[str]],
                    lengths: np.ndarray) -> LearnerContext:
    n = len(phis)
    return LearnerContext(key=f"{ctx.task_class}:{ctx.seed}", task_class=ctx.task_class,
                          obj=ObjectSpec(ctx.held, tuple(attrs.get(ctx.held, ()))),
                          environment=f"{ctx.task_class}:{ctx.seed}",
                          phi_O=phis[:, :144].reshape(n, 6, 6, 4), phi_E=phis[:, 144:],
                          length=lengths)


def rescale(data: list[dict[str, LearnerContext]]) -> None:
    """Divide each feature by its standard deviation over every candidate of the true view
    (one scaler for users and learner alike), so no block dominates the perceptron."""
    phi = np.concatenate([v["truth"].phi for v in data])
    sd = phi.std(0)
    sd[sd < 1e-9] = 1.0
    for views in data:
        for label, c in views.items():
            p = c.phi / sd
            views[label] = LearnerContext(c.key, c.task_class, c.obj, c.environment,
                                          p[:, :144].reshape(c.n, 6, 6, 4), p[:, 144:],
                                          c.length)


def views_of(ctx, truth: dict[str, list[str]], settings: dict[str, dict[str, list[str]]],
             n: int, *, seed: int) -> dict[str, LearnerContext]:
    """The candidates of ``ctx`` as the user sees them (true attributes) and as the learner
    does under each attribute source."""
    cands = sample_candidates(world_for(ctx), n, seed=seed)
    lengths = np.array([np.linalg.norm(np.diff(c.joints, axis=0), axis=1).sum()
                        for c in cands])
    views = {}
    for label, attrs in (("truth", truth), *settings.items()):
        seen = ctx.with_attributes(attrs)
        phis = np.stack([features(seen, c.joints) for c in cands])
        views[label] = learner_context(ctx, phis, attrs, lengths)
    return views


def learning_curve(user, label: str, train: list[dict[str, LearnerContext]],
                   heldout: list[dict[str, LearnerContext]]) -> list[float]:
    """Mean held-out nDCG@3 of TPP before each feedback and after the last one. The user
    judges the true view; the learner ranks and updates on the ``label`` view."""
    learner = TPP()
    curve = []
    for t in range(len(train) + 1):
        scores = []
        for views in heldout:
            lab = user.labels(views["truth"])
            order = ranking(learner, views[label])
            scores.append(ndcg(lab[order], lab, 3))
        curve.append(float(np.mean(scores)))
        if t < len(train):
            views = train[t]
            order = ranking(learner, views[label])
            fb = user.feedback(views["truth"], order, "click-one-to-replace-top")
            learner.update(views[label], int(order[0]), fb)
    return curve


def progress(items: range, what: str, t0: float):
    for i in items:
        yield i
        print(f"\r{what} {i + 1}/{len(items)} ({time.perf_counter() - t0:.0f}s)", end="",
              flush=True)
    print()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--users", type=int, default=4)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--feedbacks", type=int, default=30)
    ap.add_argument("--heldout", type=int, default=16)
    ap.add_argument("--candidates", type=int, default=10)
    ap.add_argument("--task-specific", type=float, default=3.0,
                    help="scale of the users' object / place quirks (population's default 3)")
    ap.add_argument("--scale", action="store_true",
                    help="divide every feature by its spread over all candidates first")
    ap.add_argument("--png", type=Path, default=ROOT / "bench" / "results" / "fig6_6_plan.png")
    ap.add_argument("--json", type=Path, default=ROOT / "bench" / "results" / "fig6_6_plan.json")
    args = ap.parse_args()
    t0 = time.perf_counter()
    mined = wordnet_attributes(WordNet())
    truth = {n: sorted((HUMAN if n == HUMAN.name else CATALOG[n]).attributes) for n in OBJECTS}
    partner = {n: set(truth[n]) for i, n in enumerate(OBJECTS)
               if (i % 2 == 1 or n == HUMAN.name) and truth[n]}
    settings = {"no attributes": {n: [] for n in OBJECTS},
                "one source (WordNet glosses)": retrieve([feed("wordnet-glosses", mined)]),
                "RoboBrain (WordNet + partner lab)": retrieve(
                    [feed("wordnet-glosses", mined), feed("kitchen-lab", partner)])}
    for label, got in settings.items():
        print(f"{label:36s} {coverage(got)}")
    n_ctx = args.feedbacks + args.heldout
    curves: dict[str, list[list[float]]] = {label: [] for label in settings}
    for seed in range(args.seeds):
        # each seed: its own stream and held-out contexts, and its own users
        data = [views_of(make_context(TASK_CLASSES[i % 3], 1000 * seed + i), truth, settings,
                         args.candidates, seed=i)
                for i in progress(range(n_ctx), f"seed {seed}: contexts", t0)]
        if args.scale:
            rescale(data)
        train, heldout = data[:args.feedbacks], data[args.feedbacks:]
        for user in population(args.users, seed=seed, task_specific=args.task_specific):
            for label in settings:
                curves[label].append(learning_curve(user, label, train, heldout))
    runs = args.seeds * args.users
    print(f"\nnDCG@3 on {args.heldout} held-out contexts vs feedbacks (mean ± s.e. over "
          f"{runs} users: {args.users} per seed x {args.seeds} seeds, each seed its own "
          f"contexts; the paper's Fig. 6.6: RoboBrain above OpenCyc above no attributes, "
          f"0-10 feedbacks, nDCG@3 axis 0.40-0.80)")
    shown = [t for t in (0, 1, 2, 3, 5, 10, 15, 20, 25, 30, 40, 50) if t <= args.feedbacks]
    header = "".join(f"{t:>7d}" for t in shown)
    print(f"{'feedbacks':36s}{header}")
    summary = {}
    for label, cs in curves.items():
        a = np.array(cs)
        mean, se = a.mean(0), a.std(0, ddof=1) / np.sqrt(len(a)) if len(a) > 1 else 0 * a[0]
        summary[label] = {"mean": mean.round(4).tolist(), "se": np.round(se, 4).tolist()}
        print(f"{label:36s}" + "".join(f"{mean[t]:7.3f}" for t in shown))
        print(f"{'  ± s.e.':36s}" + "".join(f"{se[t]:7.3f}" for t in shown))
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"args": {k: str(v) for k, v in vars(args).items()},
                                     "coverage": {k: coverage(v) for k, v in settings.items()},
                                     "ndcg@3": summary}, indent=1))
    plot(summary, args.png)
    print(f"figure: {args.png}  data: {args.json}  ({time.perf_counter() - t0:.0f}s)")


def plot(summary: dict[str, dict[str, list[float]]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for label, s in summary.items():
        xs = np.arange(len(s["mean"]))
        m, e = np.array(s["mean"]), np.array(s["se"])
        ax.plot(xs, m, marker="o", ms=3, label=label)
        ax.fill_between(xs, m - e, m + e, alpha=0.2)
    ax.set_xlabel("# feedbacks")
    ax.set_ylabel("nDCG@3")
    ax.set_title("Fig. 6.6 on the manipulation world: attributes from 0 / 1 / RoboBrain")
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
