"""The chapter's RNNs in torch (CPU): Simple-RNN, F-RNN-UL and F-RNN-EL (section 4.6).

Simple-RNN runs one LSTM on the concatenated streams; F-RNN runs one LSTM per stream and
fuses their states with a tanh layer (eq. 4.11) before the per-step softmax (eq. 4.12).
F-RNN-UL weighs the per-step log loss uniformly, F-RNN-EL by ``exp(-(T - t))`` (eq. 4.13).
Steps that are left zero-padding (augmented short contexts) carry no loss. torch is imported
here only, so the rest of RoboBrain does not pay for it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import nn

__all__ = ["RNN_KINDS", "RNNAnticipator", "StreamState", "build_rnn", "n_parameters"]

RNN_KINDS = ("simple_rnn", "frnn_ul", "frnn_el")


class _SimpleRNN(nn.Module):
    def __init__(self, dims: int, classes: int, hidden: int) -> None:
        super().__init__()
        self.lstm = nn.LSTM(dims, hidden, batch_first=True)
        self.out = nn.Linear(hidden, classes)

    def forward(self, x: torch.Tensor, state: Any = None) -> tuple[torch.Tensor, Any]:
        h, state = self.lstm(x, state)
        return self.out(h), state


class _FusionRNN(nn.Module):
    """One LSTM on the inside stream; the outside stream through its own LSTM, or (with
    ``road_hidden=0``, the authors' released network) straight into the fusion layer."""

    def __init__(self, inside: Sequence[int], outside: Sequence[int], classes: int,
                 hidden: int, fusion: int, road_hidden: int = 0) -> None:
        super().__init__()
        self.register_buffer("inside", torch.tensor(list(inside), dtype=torch.long))
        self.register_buffer("outside", torch.tensor(list(outside), dtype=torch.long))
        self.lstm_z = nn.LSTM(len(inside), hidden, batch_first=True)
        self.lstm_x = nn.LSTM(len(outside), road_hidden, batch_first=True) if road_hidden \
            else None
        self.fuse = nn.Linear(hidden + (road_hidden or len(outside)), fusion)
        self.out = nn.Linear(fusion, classes)

    def forward(self, x: torch.Tensor, state: Any = None) -> tuple[torch.Tensor, Any]:
        sz, sx = state if state is not None else (None, None)
        hz, sz = self.lstm_z(x.index_select(-1, self.inside), sz)
        hx = x.index_select(-1, self.outside)
        if self.lstm_x is not None:
            hx, sx = self.lstm_x(hx, sx)
        e = torch.tanh(self.fuse(torch.cat([hx, hz], dim=-1)))
        return self.out(e), (sz, sx)


def build_rnn(kind: str, dims: int, classes: int, inside: Sequence[int],
              outside: Sequence[int], hidden: int = 64, fusion: int = 64,
              road_hidden: int = 0) -> nn.Module:
    """The network of ``kind`` (one of RNN_KINDS) with the sizes of section 4.9.2.

    ``road_hidden`` is the outside stream's LSTM size; 0 (the default) feeds the road
    features straight to the fusion layer as the authors' released F-RNN does, which gives
    the chapter's "nearly 25,000" parameters (23,941 here; 45,701 with a 64-unit road LSTM).
    """
    if road_hidden < 0:
        raise ValueError(f"road_hidden must be >= 0 (0: no road LSTM), got {road_hidden}")
    if kind == "simple_rnn":
        return _SimpleRNN(dims, classes, hidden)
    if kind in ("frnn_ul", "frnn_el"):
        return _FusionRNN(inside, outside, classes, hidden, fusion, road_hidden)
    raise ValueError(f"unknown RNN kind {kind!r}; one of {', '.join(RNN_KINDS)}")


def n_parameters(net: nn.Module) -> int:
    """Learned parameters (the chapter quotes about 25,000 for F-RNN)."""
    return int(sum(p.numel() for p in net.parameters()))


@dataclass
class StreamState:
    """The LSTM state of one event being anticipated step by step."""

    state: Any = None
    steps: int = 0


@dataclass
class RNNAnticipator:
    """A trained RNN: per-step maneuver probabilities, batch or one step at a time.

    ``checkpoints`` holds the state dict after every ``eval_every`` epochs so nested
    selection can pick an epoch without retraining; ``select`` loads one of them.
    """

    kind: str
    dims: int
    classes: int
    inside: tuple[int, ...]
    outside: tuple[int, ...]
    hidden: int = 64
    fusion: int = 64
    road_hidden: int = 0
    epochs: int = 60
    lr: float = 1e-3
    batch: int = 64
    eval_every: int = 5
    seed: int = 0
    threads: int = 1
    net: nn.Module | None = None
    checkpoints: dict[int, dict[str, torch.Tensor]] = field(default_factory=dict)

    def _new_net(self) -> nn.Module:
        torch.manual_seed(self.seed)
        return build_rnn(self.kind, self.dims, self.classes, self.inside, self.outside,
                         self.hidden, self.fusion, self.road_hidden)

    def fit(self, X: np.ndarray, y: np.ndarray,
            on_checkpoint: Callable[[int, RNNAnticipator], None] | None = None
            ) -> RNNAnticipator:
        """RMSprop on the (augmented) sequences; ``on_checkpoint(epoch, self)`` after each
        ``eval_every`` epochs (the nested selection scores validation events there)."""
        threads = torch.get_num_threads()
        torch.set_num_threads(self.threads)  # small nets: more threads only contend
        try:
            return self._fit(X, y, on_checkpoint)
        finally:
            torch.set_num_threads(threads)

    def _fit(self, X: np.ndarray, y: np.ndarray,
             on_checkpoint: Callable[[int, RNNAnticipator], None] | None) -> RNNAnticipator:
        net = self._new_net()
        self.net = net
        opt = torch.optim.RMSprop(net.parameters(), lr=self.lr)
        xt = torch.from_numpy(np.ascontiguousarray(X, dtype=np.float32))
        yt = torch.from_numpy(np.asarray(y, dtype=np.int64))
        steps = xt.shape[1]
        mask = (xt.abs().sum(-1) > 0).float()  # zero-padded steps carry no loss
        if self.kind == "frnn_el":
            w = torch.exp(-(steps - 1 - torch.arange(steps, dtype=torch.float32)))
        else:
            w = torch.ones(steps)
        gen = torch.Generator().manual_seed(self.seed)
        for epoch in range(1, self.epochs + 1):
            net.train()
            for b in torch.randperm(xt.shape[0], generator=gen).split(self.batch):
                logits, _ = net(xt[b])
                nll = nn.functional.cross_entropy(
                    logits.reshape(-1, logits.shape[-1]),
                    yt[b].repeat_interleave(steps), reduction="none").view(len(b), steps)
                weight = mask[b] * w
                loss = (nll * weight).sum() / len(b)
                opt.zero_grad()
                loss.backward()
                opt.step()
            if epoch % self.eval_every == 0 or epoch == self.epochs:
                self.checkpoints[epoch] = {k: v.detach().clone()
                                           for k, v in net.state_dict().items()}
                if on_checkpoint is not None:
                    on_checkpoint(epoch, self)
        return self

    def select(self, epoch: int) -> RNNAnticipator:
        """Use the weights saved after ``epoch`` (chosen on validation events)."""
        if epoch not in self.checkpoints:
            raise ValueError(f"no checkpoint at epoch {epoch} (have {sorted(self.checkpoints)})")
        self._require().load_state_dict(self.checkpoints[epoch])
        return self

    def _require(self) -> nn.Module:
        if self.net is None:
            self.net = self._new_net()
        return self.net

    def predict_steps(self, X: np.ndarray) -> np.ndarray:
        """(N, T, C) probabilities after each observed step (eq. 4.12)."""
        net = self._require()
        net.eval()
        with torch.no_grad():
            logits, _ = net(torch.from_numpy(np.ascontiguousarray(X, dtype=np.float32)))
            return torch.softmax(logits, dim=-1).numpy()

    def step(self, x_t: np.ndarray, stream: StreamState) -> np.ndarray:
        """Consume one 0.8 s step (D,) of one event; its probabilities (C,), state kept."""
        net = self._require()
        net.eval()
        with torch.no_grad():
            x = torch.from_numpy(np.asarray(x_t, dtype=np.float32).reshape(1, 1, -1))
            logits, stream.state = net(x, stream.state)
        stream.steps += 1
        return torch.softmax(logits[0, 0], dim=-1).numpy()

    def arrays(self) -> dict[str, np.ndarray]:
        """The current weights as named numpy arrays (what the producer publishes)."""
        return {k.replace(".", "__"): v.detach().cpu().numpy().copy()
                for k, v in self._require().state_dict().items()}

    def load_arrays(self, arrays: Mapping[str, np.ndarray]) -> RNNAnticipator:
        """Weights from ``arrays()`` (e.g. fetched back from the media store)."""
        state = {k.replace("__", "."): torch.from_numpy(np.array(v)) for k, v in arrays.items()}
        self._require().load_state_dict(state)
        return self
