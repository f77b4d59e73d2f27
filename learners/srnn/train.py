"""Training and forecasting for the motion experiment (section 5.4.1, Table 5.1 protocol).

Every learned model predicts frame t+1 from frame t (teacher forcing over ``bptt`` steps,
Euclidean loss), with the noise curriculum of section 5.4.1: Gaussian noise on the input
frames whose standard deviation steps up through {0.01, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7} at
the chapter's iterations {250, 500, 1000, 1300, 2000, 2500, 3300} scaled to the run's
length. Forecasting feeds the 50 seed frames, then its own outputs for 100 frames.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import Any

import numpy as np
import torch
from torch import nn

from learners.srnn.model import ERD, LSTM3LR, SRNN
from learners.srnn.stgraph import STGraph

__all__ = ["MODELS", "NOISE_AT", "NOISE_STD", "build", "fit", "forecast", "noise_at",
           "zero_velocity"]

MODELS = ("srnn", "srnn_no_edges", "lstm3lr", "erd")
NOISE_AT = (250, 500, 1000, 1300, 2000, 2500, 3300)
NOISE_STD = (0.01, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7)
PAPER_ITERATIONS = 3300


@contextmanager
def one_torch_thread() -> Iterator[None]:
    """Run with one torch thread (the nets are small: more threads only contend on a shared
    machine), then give the caller's setting back."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def noise_at(iteration: int, iterations: int, scale: float = 1.0) -> float:
    """The curriculum's noise std at ``iteration`` of ``iterations`` (the chapter's steps,
    their iterations scaled so the last step comes at the same fraction of the run)."""
    frac = iteration / max(1, iterations)
    std = 0.0
    for at, s in zip(NOISE_AT, NOISE_STD, strict=True):
        if frac >= at / (PAPER_ITERATIONS / 0.9):  # the chapter ran on past 3300
            std = s
    return std * scale


def build(kind: str, graph: STGraph, sizes: Mapping[str, int], residual: bool) -> nn.Module:
    """One of MODELS with the run's (reduced) sizes."""
    if kind in ("srnn", "srnn_no_edges"):
        return SRNN(graph, edge_fc=sizes["edge_fc"], edge_hidden=sizes["edge_hidden"],
                    node_hidden=sizes["node_hidden"], node_fc=sizes["node_fc"],
                    residual=residual, edges=kind == "srnn")
    dims = sum(n.dims for n in graph.nodes)
    if kind == "lstm3lr":
        return LSTM3LR(dims, sizes["lstm_hidden"], residual)
    if kind == "erd":
        return ERD(dims, sizes["erd_fc"], sizes["erd_hidden"], residual)
    raise ValueError(f"unknown model {kind!r}; one of {', '.join(MODELS)}")


def fit(net: nn.Module, sequences: Sequence[np.ndarray], *, iterations: int, batch: int,
        bptt: int, lr: float, seed: int, noise_scale: float = 1.0,
        schedule: int | None = None, checkpoints: Sequence[int] = (),
        on_checkpoint: Callable[[int], None] | None = None,
        progress: Callable[[int, int], None] | None = None) -> list[float]:
    """Train ``net`` on random ``bptt + 1``-frame windows of ``sequences``; the loss curve.

    ``schedule`` is the run length the noise curriculum is scaled to (default
    ``iterations``), so a run stopped early keeps the curriculum of the longer run it was
    selected from; ``on_checkpoint(i)`` is called after iteration ``i`` for each ``i`` in
    ``checkpoints`` (the nested selection of the stopping iteration scores the net there).
    """
    length = iterations if schedule is None else int(schedule)
    bad = [c for c in checkpoints if not 1 <= int(c) <= iterations]
    if length < 1 or bad:
        raise ValueError(f"fit: schedule must be >= 1 (got {length}) and checkpoints within "
                         f"1..{iterations} iterations (got {list(checkpoints)})")
    marks = {int(c) for c in checkpoints}
    gen = np.random.default_rng(seed)
    torch.manual_seed(seed)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    seqs = [np.asarray(s, dtype=np.float32) for s in sequences]
    usable = [s for s in seqs if len(s) > bptt + 1]
    if not usable:
        raise ValueError(f"no training sequence is longer than bptt + 1 = {bptt + 1} frames")
    losses = []
    net.train()
    for it in range(iterations):
        picks = gen.integers(0, len(usable), batch)
        wins = []
        for p in picks:
            s = usable[p]
            a = int(gen.integers(0, len(s) - bptt - 1))
            wins.append(s[a:a + bptt + 1])
        w = torch.from_numpy(np.stack(wins))
        x, y = w[:, :-1], w[:, 1:]
        std = noise_at(it, length, noise_scale)
        if std:
            unit = getattr(net, "noise_unit", 1.0)  # Normalized nets: in units of each spread
            x = x + std * unit * torch.randn(x.shape, generator=torch.Generator().manual_seed(
                seed * 100003 + it))
        out, _ = net(x)
        norm = getattr(net, "normalize", None)
        loss = nn.functional.mse_loss(norm(out), norm(y)) if norm else \
            nn.functional.mse_loss(out, y)
        opt.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(net.parameters(), 25.0)
        for p in net.parameters():
            if p.grad is not None:
                p.grad.clamp_(-5.0, 5.0)
        opt.step()
        losses.append(loss.item())
        if on_checkpoint is not None and it + 1 in marks:
            on_checkpoint(it + 1)
            net.train()
        if progress is not None and (it + 1) % max(1, iterations // 10) == 0:
            progress(it + 1, iterations)
    return losses


def forecast(net: nn.Module, seeds: np.ndarray, horizon: int) -> np.ndarray:
    """(N, horizon, D): feed the seed frames, then the model's own outputs."""
    net.eval()
    with torch.no_grad():
        x = torch.from_numpy(np.asarray(seeds, dtype=np.float32))
        out, state = net(x)
        frame = out[:, -1:]
        outs = [frame]
        for _ in range(horizon - 1):
            frame, state = net(frame, state)
            outs.append(frame)
    return torch.cat(outs, dim=1).numpy().astype(np.float64)


def zero_velocity(seeds: np.ndarray, horizon: int) -> np.ndarray:
    """The last seed frame held for the whole horizon (strong at short horizons)."""
    return np.repeat(np.asarray(seeds)[:, -1:], horizon, axis=1)


def timed(fn: Callable[[], Any]) -> tuple[Any, float]:
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t
