"""The Structural-RNN builder (Algorithm 4) and the unstructured baselines, in torch (CPU).

``SRNN(graph)`` turns any st-graph spec into an RNN mixture: one edgeRNN per edge type
(FC-LSTM) and one nodeRNN per node type (LSTM-FC-FC), shared by every node and edge of
that type (factor sharing, section 5.3.2), so a graph may hold any number of nodes of a type
with the same parameters. A node's input to an edgeRNN is the sum of the features of its
edges of that type (section 5.3.3); a spatio-temporal edge's feature is its ends' features
concatenated (in the edge type's end-type order), a temporal edge's the node's features at
t and t-1. A nodeRNN reads its node's features (the skip input) and the outputs of the
edgeRNNs of its edge types, in the graph's order. LSTM-3LR and ERD (Fragkiadaki et al.,
the chapter's baselines) read the whole frame. torch is imported here only.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch
from torch import nn

from learners.srnn.stgraph import STGraph, STGraphError

__all__ = ["ERD", "LSTM3LR", "SRNN", "Normalized", "arrays_of", "hybrid", "load_arrays", "n_parameters",
           "shared"]

State = dict[str, Any]


class _EdgeRNN(nn.Module):
    def __init__(self, dims: int, fc: int, hidden: int) -> None:
        super().__init__()
        self.fc = nn.Linear(dims, fc) if fc else None
        self.lstm = nn.LSTM(fc or dims, hidden, batch_first=True)

    def forward(self, x: torch.Tensor, state: Any) -> tuple[torch.Tensor, Any]:
        if self.fc is not None:
            x = torch.relu(self.fc(x))
        return self.lstm(x, state)


class _NodeRNN(nn.Module):
    def __init__(self, dims: int, hidden: int, fc: int, out: int) -> None:
        super().__init__()
        self.lstm = nn.LSTM(dims, hidden, batch_first=True) if hidden else None
        self.fc = nn.Linear(hidden or dims, fc) if fc else None
        self.out = nn.Linear(fc or hidden or dims, out)

    def forward(self, x: torch.Tensor, state: Any) -> tuple[torch.Tensor, Any]:
        if self.lstm is not None:
            x, state = self.lstm(x, state)
        if self.fc is not None:
            x = torch.tanh(self.fc(x))
        return self.out(x), state


class SRNN(nn.Module):
    """The S-RNN of ``graph``: ``forward(x)`` maps a (B, T, D) frame sequence (node features
    in node order, D = sum of dims) to the (B, T, D_out) outputs of the nodes that have one.

    ``outputs`` gives each node type's output size (default: its dims, i.e. forecasting the
    node's next features); a type given 0 has no nodeRNN (an observation node). ``residual``
    adds each node's current features to its output (a forecast of the next frame as a
    change from this one).
    """

    def __init__(self, graph: STGraph, *, outputs: Mapping[str, int] | None = None,
                 edge_fc: int = 32, edge_hidden: int = 32, node_hidden: int = 64,
                 node_fc: int = 32, residual: bool = False, edges: bool = True,
                 incident: Mapping[str, list[str]] | None = None) -> None:
        super().__init__()
        self.graph = graph.check()
        types = graph.node_types()
        self.outputs = {t: (d if outputs is None else int(outputs.get(t, 0)))
                        for t, d in types.items()}
        unknown = sorted(set(outputs or {}) - set(types))
        if unknown:
            raise STGraphError(f"outputs name node types {unknown} that st-graph "
                               f"{graph.name!r} lacks; it has {sorted(types)}")
        if residual and any(o and o != types[t] for t, o in self.outputs.items()):
            raise STGraphError("residual outputs need each output size to equal the node's "
                               "dims")
        self.residual = residual
        self.use_edges = edges
        self.sizes = {"edge_fc": edge_fc, "edge_hidden": edge_hidden,
                      "node_hidden": node_hidden, "node_fc": node_fc}
        start = 0
        self.columns: dict[str, tuple[int, int]] = {}
        for n in graph.nodes:
            self.columns[n.name] = (start, start + n.dims)
            start += n.dims
        self.dims = start
        # receivers: edge type -> node -> list of edges (as (own end, other end or None))
        self.receivers: dict[str, dict[str, list[tuple[str, str | None]]]] = {}
        self.end_types: dict[str, tuple[str, ...]] = {}
        for e in graph.edges:
            self.end_types.setdefault(e.type, tuple(graph.node(x).type for x in e.ends))
            rec = self.receivers.setdefault(e.type, {})
            if e.kind == "temporal":
                rec.setdefault(e.ends[0], []).append((e.ends[0], None))
            else:
                a, b = e.ends
                rec.setdefault(a, []).append((a, b))
                rec.setdefault(b, []).append((b, a))
        self.incident: dict[str, list[str]] = {t: [] for t in types}
        for et, rec in self.receivers.items():
            for node in rec:
                t = graph.node(node).type
                if et not in self.incident[t]:
                    self.incident[t].append(et)
        if incident is not None:  # a template's order (``shared``): a node type's inputs
            for t, ets in self.incident.items():  # stay the same when this graph lacks some
                extra = sorted(set(ets) - set(incident.get(t, [])))
                if extra:
                    raise STGraphError(f"node type {t!r} has edge types {extra} that the "
                                       "template S-RNN lacks")
            self.incident = {t: list(incident.get(t, [])) for t in types}
        self.edge_rnns = nn.ModuleDict()
        if edges:
            for et, ends in self.end_types.items():
                dims = (2 * types[ends[0]] if len(ends) == 1
                        else types[ends[0]] + types[ends[1]])
                if any(self.outputs[graph.node(n).type] for n in self.receivers[et]):
                    self.edge_rnns[et] = _EdgeRNN(dims, edge_fc, edge_hidden)
        self.node_rnns = nn.ModuleDict()
        for t, out in self.outputs.items():
            if not out:
                continue
            n_in = types[t] + (edge_hidden * len(self.incident[t]) if edges else 0)
            if n_in == 0:
                raise STGraphError(f"node type {t!r} has no features and no edges: its "
                                   "nodeRNN would read nothing")
            self.node_rnns[t] = _NodeRNN(n_in, node_hidden, node_fc, out)
        self.out_nodes = [n.name for n in graph.nodes if self.outputs[n.type]]

    def _feature(self, et: str, x: dict[str, torch.Tensor], prev: dict[str, torch.Tensor],
                 own: str, other: str | None) -> torch.Tensor:
        if other is None:
            return torch.cat([x[own], prev[own]], dim=-1)
        ends = self.end_types[et]
        if ends[0] != ends[1] and self.graph.node(own).type != ends[0]:
            own, other = other, own
        return torch.cat([x[own], x[other]], dim=-1)

    def forward(self, frames: torch.Tensor, state: State | None = None
                ) -> tuple[torch.Tensor, State]:
        if frames.shape[-1] != self.dims:
            raise STGraphError(f"S-RNN of {self.graph.name!r} reads frames of {self.dims} "
                               f"features, got {frames.shape[-1]}")
        state = dict(state or {})
        x = {n: frames[..., a:b] for n, (a, b) in self.columns.items()}
        last = state.get("last")
        first = frames[:, :1] if last is None else last
        prev = {n: torch.cat([first[..., a:b], frames[:, :-1, a:b]], dim=1)
                for n, (a, b) in self.columns.items()}
        edge_out: dict[tuple[str, str], torch.Tensor] = {}
        for et, rnn in self.edge_rnns.items():
            nodes = [n for n in self.receivers[et] if self.outputs[self.graph.node(n).type]]
            feats = [sum(self._feature(et, x, prev, own, other)
                         for own, other in self.receivers[et][n]) for n in nodes]
            batch = torch.cat(feats, dim=0)  # (len(nodes) * B, T, d): one instance per node
            h, state[f"e:{et}"] = rnn(batch, state.get(f"e:{et}"))
            for n, hn in zip(nodes, h.split(frames.shape[0]), strict=True):
                edge_out[(n, et)] = hn
        outs: dict[str, torch.Tensor] = {}
        for t, rnn in self.node_rnns.items():
            nodes = [n.name for n in self.graph.nodes if n.type == t]
            ins = []
            for n in nodes:
                parts = [x[n]] + [edge_out.get((n, et), self._zeros(frames))
                                  for et in (self.incident[t] if self.use_edges else [])]
                ins.append(torch.cat(parts, dim=-1))
            y, state[f"n:{t}"] = rnn(torch.cat(ins, dim=0), state.get(f"n:{t}"))
            for n, yn in zip(nodes, y.split(frames.shape[0]), strict=True):
                outs[n] = yn + x[n] if self.residual else yn
        state["last"] = frames[:, -1:]
        return torch.cat([outs[n] for n in self.out_nodes], dim=-1), state

    def _zeros(self, frames: torch.Tensor) -> torch.Tensor:
        return frames.new_zeros(frames.shape[0], frames.shape[1], self.sizes["edge_hidden"])


class LSTM3LR(nn.Module):
    """Three stacked LSTM layers on the whole frame, then a linear read-out ([67]'s baseline)."""

    def __init__(self, dims: int, hidden: int = 64, residual: bool = False) -> None:
        super().__init__()
        self.lstm = nn.LSTM(dims, hidden, num_layers=3, batch_first=True)
        self.out = nn.Linear(hidden, dims)
        self.residual = residual

    def forward(self, frames: torch.Tensor, state: Any = None) -> tuple[torch.Tensor, Any]:
        h, state = self.lstm(frames, state)
        y = self.out(h)
        return (y + frames if self.residual else y), state


class ERD(nn.Module):
    """Encoder-recurrent-decoder [67]: FC-FC encoder, two LSTM layers, FC-FC decoder."""

    def __init__(self, dims: int, fc: int = 64, hidden: int = 64,
                 residual: bool = False) -> None:
        super().__init__()
        self.enc = nn.Sequential(nn.Linear(dims, fc), nn.ReLU(), nn.Linear(fc, fc))
        self.lstm = nn.LSTM(fc, hidden, num_layers=2, batch_first=True)
        self.dec = nn.Sequential(nn.Linear(hidden, fc), nn.ReLU(), nn.Linear(fc, dims))
        self.residual = residual

    def forward(self, frames: torch.Tensor, state: Any = None) -> tuple[torch.Tensor, Any]:
        h, state = self.lstm(self.enc(frames), state)
        y = self.dec(h)
        return (y + frames if self.residual else y), state


def n_parameters(net: nn.Module) -> int:
    """Learned parameters (reported next to the reduced sizes)."""
    return int(sum(p.numel() for p in net.parameters()))


def arrays_of(net: nn.Module) -> dict[str, np.ndarray]:
    """The weights as named numpy arrays (``.`` -> ``__``: array names are identifiers)."""
    return {k.replace(".", "__"): v.detach().cpu().numpy().copy()
            for k, v in net.state_dict().items()}


def load_arrays(net: nn.Module, arrays: Mapping[str, np.ndarray]) -> nn.Module:
    """``net`` with the weights of ``arrays_of`` (e.g. fetched back from the media store)."""
    state = {k.replace("__", "."): torch.from_numpy(np.array(v)) for k, v in arrays.items()}
    net.load_state_dict(state)
    return net


def hybrid(base: SRNN, donor: SRNN, node_type: str) -> SRNN:
    """A copy of ``base`` whose ``node_type`` nodeRNN is ``donor``'s (Fig. 5.9: a leg nodeRNN
    from another motion); both must be S-RNNs of the same st-graph and sizes."""
    import copy

    if base.graph != donor.graph or base.sizes != donor.sizes:
        raise STGraphError("hybrid: both S-RNNs need the same st-graph and sizes")
    if node_type not in base.node_rnns:
        raise STGraphError(f"hybrid: no nodeRNN of type {node_type!r}; have "
                           f"{', '.join(base.node_rnns)}")
    out = copy.deepcopy(base)
    out.node_rnns[node_type].load_state_dict(donor.node_rnns[node_type].state_dict())
    return out


class Normalized(nn.Module):
    """``net`` on standardized frames (the training clips' per-feature mean and std, as the
    chapter's pipeline [67] does): frames in, frames out, in the data's own units. The noise
    curriculum and the loss work in standardized units (``noise_unit``, ``normalize``), so
    a 0.7 noise step means 0.7 of each feature's spread, not 0.7 rad on every joint."""

    def __init__(self, net: nn.Module, mean: np.ndarray, std: np.ndarray) -> None:
        super().__init__()
        self.net = net
        self.register_buffer("mean", torch.as_tensor(np.asarray(mean), dtype=torch.float32))
        self.register_buffer("std", torch.as_tensor(np.maximum(np.asarray(std), 1e-3),
                                                    dtype=torch.float32))
        self.dims = int(self.mean.numel())

    @property
    def noise_unit(self) -> torch.Tensor:
        return self.std

    def normalize(self, frames: torch.Tensor) -> torch.Tensor:
        return (frames - self.mean) / self.std

    def forward(self, frames: torch.Tensor, state: Any = None) -> tuple[torch.Tensor, Any]:
        y, state = self.net(self.normalize(frames), state)
        return y * self.std + self.mean, state


def shared(base: SRNN, graph: STGraph) -> SRNN:
    """The S-RNN of ``graph`` (e.g. another number of objects) built on ``base``'s very
    nodeRNNs and edgeRNNs: one set of parameters for st-graphs of any size (section 5.3.2)."""
    sizes = base.sizes
    net = SRNN(graph, outputs={t: o for t, o in base.outputs.items() if t in
                               graph.node_types()},
               edge_fc=sizes["edge_fc"], edge_hidden=sizes["edge_hidden"],
               node_hidden=sizes["node_hidden"], node_fc=sizes["node_fc"],
               residual=base.residual, edges=base.use_edges, incident=base.incident)
    for et in list(net.edge_rnns):
        if et not in base.edge_rnns:
            raise STGraphError(f"shared: the template S-RNN has no edgeRNN {et!r}")
        net.edge_rnns[et] = base.edge_rnns[et]
    for t in list(net.node_rnns):
        net.node_rnns[t] = base.node_rnns[t]
    return net
