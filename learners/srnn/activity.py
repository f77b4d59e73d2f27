"""Activity detection and anticipation (section 5.4.2, Table 5.2 analogue) on generated
CAD-120-like episodes.

An episode is a human and 1-5 objects over ``segments`` temporal segments. The human's
sub-activity follows a Markov chain (null -> reaching -> moving -> placing / drinking ...);
the object the human works on (chosen at each reach) takes the affordance that goes with
the sub-activity (reachable, movable, placeable, openable, drinkable), every other object
is stationary. Features are noisy: the human's posture says little alone (reaching and
placing look alike, so do moving and drinking); the hand position relative to each object
and the objects' own motion say the rest. So the human needs the objects, and an object
needs the human: what edgeRNNs carry. One S-RNN (Fig. 5.5b) serves every object count
through shared nodeRNNs and edgeRNNs (``learners.srnn.model.shared``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from learners.srnn.model import SRNN, shared
from learners.srnn.stgraph import activity_graph
from learners.srnn.train import one_torch_thread

__all__ = ["AFFORDANCES", "PAPER_TABLE_52", "SUB_ACTIVITIES", "Episode", "activity_config",
           "generate", "run_activity"]

SUB_ACTIVITIES = ("null", "reaching", "moving", "placing", "opening", "drinking")
AFFORDANCES = ("stationary", "reachable", "movable", "placeable", "openable", "drinkable")
_NEXT = np.array([  # sub-activity Markov chain (rows: from, columns: to)
    [0.2, 0.8, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.1, 0.6, 0.0, 0.3, 0.0],
    [0.0, 0.0, 0.1, 0.5, 0.0, 0.4],
    [0.8, 0.2, 0.0, 0.0, 0.0, 0.0],
    [0.3, 0.0, 0.7, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.5, 0.5, 0.0, 0.0]])
_POSTURE = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 0.2, 0], [0.5, 0, 1],
                     [0, 1, 0.3]], dtype=np.float64)
H_DIMS, O_DIMS = 6, 5
# Table 5.2 (CAD-120): detection sub-activity, affordance; anticipation sub-activity, affordance
PAPER_TABLE_52 = {"srnn_no_edges": (82.2, 82.1, 64.8, 72.4), "srnn": (83.2, 88.7, 62.3, 80.7),
                  "srnn_multitask": (82.4, 91.1, 65.6, 80.9)}


@dataclass(frozen=True)
class Episode:
    """Frames (T, 6 + 5 k) in the activity st-graph's layout, and the ground truth."""

    frames: np.ndarray
    activity: np.ndarray     # (T,) sub-activity index
    affordance: np.ndarray   # (T, k) affordance index per object


def generate(n: int, *, segments: int = 12, seed: int = 0, noise: float = 0.6,
             max_objects: int = 5) -> list[Episode]:
    """``n`` episodes with 1..``max_objects`` objects each (deterministic in ``seed``)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        k = int(rng.integers(1, max_objects + 1))
        pos = rng.uniform(-1, 1, (k, 2))
        a, prev, target = 0, 0, 0
        frames, acts, affs = [], [], []
        for _t in range(segments):
            if a == 1 and prev != 1:  # a new reach picks the object to work on
                target = int(rng.integers(0, k))
            hand = pos[target] + rng.normal(0, 0.15, 2) if a else rng.uniform(-1, 1, 2)
            moving = a in (2, 5)
            aff = np.zeros(k, dtype=np.int64)
            if a:
                aff[target] = a
            if moving:
                pos[target] = np.clip(pos[target] + rng.normal(0, 0.3, 2), -1.5, 1.5)
            h = np.concatenate([_POSTURE[a] + rng.normal(0, noise, 3), hand,
                                [rng.normal(0, 1)]])
            objs = [np.concatenate([pos[j] + rng.normal(0, 0.05, 2),
                                    [float(moving and j == target) + rng.normal(0, noise)],
                                    [float(j % 2), rng.normal(0, 1)]]) for j in range(k)]
            frames.append(np.concatenate([h, *objs]))
            acts.append(a)
            affs.append(aff)
            prev, a = a, int(rng.choice(6, p=_NEXT[a]))
        out.append(Episode(np.asarray(frames), np.asarray(acts), np.asarray(affs)))
    return out


def activity_config(*, quick: bool = False, seed: int = 0) -> dict[str, Any]:
    """Reduced sizes (the chapter: edgeRNN LSTM(128), nodeRNN LSTM(256)-softmax)."""
    return {"seed": seed, "train": 40 if quick else 400, "test": 20 if quick else 200,
            "segments": 12, "epochs": 2 if quick else 30, "lr": 3e-3, "batch": 32,
            "edge_hidden": 8 if quick else 32, "node_hidden": 8 if quick else 64}


def _net(config: dict[str, Any], edges: bool, heads: int) -> SRNN:
    return SRNN(activity_graph(5, H_DIMS, O_DIMS),
                outputs={"human": 6 * heads, "object": 6 * heads}, edge_fc=0,
                edge_hidden=int(config["edge_hidden"]),
                node_hidden=int(config["node_hidden"]), node_fc=0, edges=edges)


def _groups(episodes: list[Episode]) -> dict[int, tuple[torch.Tensor, np.ndarray, np.ndarray]]:
    by: dict[int, list[Episode]] = {}
    for e in episodes:
        by.setdefault(e.affordance.shape[1], []).append(e)
    return {k: (torch.tensor(np.stack([e.frames for e in es]), dtype=torch.float32),
                np.stack([e.activity for e in es]), np.stack([e.affordance for e in es]))
            for k, es in sorted(by.items())}


def _targets(act: np.ndarray, aff: np.ndarray, task: str) -> tuple[np.ndarray, np.ndarray]:
    """Per head, the labels (-1: none, e.g. no next segment after the last)."""
    def nxt(y: np.ndarray) -> np.ndarray:
        z = np.full_like(y, -1)
        z[:, :-1] = y[:, 1:]
        return z
    if task == "detect":
        return act[..., None], aff[..., None]
    if task == "anticipate":
        return nxt(act)[..., None], nxt(aff)[..., None]
    return np.stack([act, nxt(act)], -1), np.stack([aff, nxt(aff)], -1)


def _logits(net: SRNN, base: SRNN, x: torch.Tensor, k: int, heads: int
            ) -> tuple[torch.Tensor, torch.Tensor]:
    y, _ = net(x)
    human = y[..., :6 * heads].reshape(*y.shape[:2], heads, 6)
    objs = y[..., 6 * heads:].reshape(*y.shape[:2], k, heads, 6)
    return human, objs


def _train(config: dict[str, Any], train: list[Episode], edges: bool, task: str,
           progress: Callable[[str, int, int], None] | None) -> SRNN:
    heads = 2 if task == "multitask" else 1
    torch.manual_seed(int(config["seed"]))
    base = _net(config, edges, heads)
    nets = {k: shared(base, activity_graph(k, H_DIMS, O_DIMS)) for k in range(1, 6)}
    opt = torch.optim.Adam(base.parameters(), lr=float(config["lr"]))
    groups = _groups(train)
    loss_fn = nn.CrossEntropyLoss(ignore_index=-1)
    gen = np.random.default_rng(int(config["seed"]))
    batch = int(config.get("batch", 32))
    for epoch in range(int(config["epochs"])):
        chunks = [(k, idx) for k, (x, _, _) in groups.items()
                  for idx in np.array_split(gen.permutation(len(x)),
                                            max(1, len(x) // batch))]
        for i in gen.permutation(len(chunks)):
            k, idx = chunks[i]
            x, act, aff = groups[k]
            ya, yo = _targets(act[idx], aff[idx], task)
            human, objs = _logits(nets[k], base, x[idx], k, heads)
            loss = loss_fn(human.reshape(-1, 6), torch.from_numpy(ya).reshape(-1)) + \
                loss_fn(objs.reshape(-1, 6), torch.from_numpy(yo.reshape(-1)))
            opt.zero_grad()
            loss.backward()
            opt.step()
        if progress is not None:
            progress(f"srnn activity {task}{'' if edges else ' no edges'}", epoch + 1,
                     int(config["epochs"]))
    base.templates = nets  # type: ignore[attr-defined]
    return base


def _f1(base: SRNN, test: list[Episode], task: str, head: int) -> tuple[float, float]:
    from sklearn.metrics import f1_score

    heads = 2 if task == "multitask" else 1
    pa, ta, po, to = [], [], [], []
    with torch.no_grad():
        for k, (x, act, aff) in _groups(test).items():
            ya, yo = _targets(act, aff, task)
            human, objs = _logits(base.templates[k], base, x, k, heads)  # type: ignore
            pa.append(human[..., head, :].argmax(-1).numpy().ravel())
            ta.append(ya[..., head].ravel())
            po.append(objs[..., head, :].argmax(-1).numpy().ravel())
            to.append(yo[..., head].ravel())
    out = []
    for p, t in ((np.concatenate(pa), np.concatenate(ta)),
                 (np.concatenate(po), np.concatenate(to))):
        keep = t >= 0
        out.append(100 * float(f1_score(t[keep], p[keep], average="macro")))
    return out[0], out[1]


def run_activity(config: dict[str, Any],
                 progress: Callable[[str, int, int], None] | None = None) -> dict[str, Any]:
    """Table 5.2 analogue: macro F1 (%) of detection and anticipation, per variant."""
    with one_torch_thread():
        seed = int(config["seed"])
        train = generate(int(config["train"]), segments=int(config["segments"]), seed=seed)
        test = generate(int(config["test"]), segments=int(config["segments"]),
                        seed=seed + 10_000)
        rows: dict[str, list[float]] = {}
        for name, edges in (("srnn_no_edges", False), ("srnn", True)):
            det = _f1(_train(config, train, edges, "detect", progress), test, "detect", 0)
            ant = _f1(_train(config, train, edges, "anticipate", progress), test,
                      "anticipate", 0)
            rows[name] = [round(v, 1) for v in (*det, *ant)]
        multi = _train(config, train, True, "multitask", progress)
        rows["srnn_multitask"] = [round(v, 1) for v in (*_f1(multi, test, "multitask", 0),
                                                        *_f1(multi, test, "multitask", 1))]
        return {"rows": rows, "columns": ["detect sub-activity", "detect affordance",
                                          "anticipate sub-activity",
                                          "anticipate affordance"],
                "data": {"train_episodes": len(train), "test_episodes": len(test),
                         "segments": int(config["segments"])}}
