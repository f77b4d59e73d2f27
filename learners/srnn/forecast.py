"""The consumer side: a planner loads a published S-RNN from RoboBrain and forecasts.

Everything comes from the graph: the newest (or the most believed) Parameters node on
``stgraph.<name> -HasParameters->`` by RQL, the st-graph by RQL (``read_stgraph``), the
weights by the node's media key. No code of the training run is needed, only the builder.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from learners.srnn.stgraph import STGraph, STGraphError, graph_handle, read_stgraph

__all__ = ["Forecaster", "load_forecaster"]

NEWEST = ("take 1 (reverse (sort_by 'trained_at' "
          "(fetch ({handle: $g}) -> ['HasParameters'] -> (v:Parameters))))")
BEST = "take 1 (rank (fetch ({handle: $g}) -> ['HasParameters'] -> (v:Parameters)))"


@dataclass
class Forecaster:
    """A rebuilt S-RNN: ``forecast(seed, horizon)`` on frames in the st-graph's layout."""

    handle: str
    graph: STGraph
    net: Any
    props: dict[str, Any]

    def forecast(self, seed: np.ndarray, horizon: int = 100) -> np.ndarray:
        """(N, horizon, D) from (N, T, D) seed frames (a single (T, D) seed also works)."""
        from learners.srnn.train import forecast

        seed = np.asarray(seed, dtype=np.float64)
        single = seed.ndim == 2
        batch = seed[None] if single else seed
        if batch.ndim != 3 or batch.shape[-1] != self.net.dims:
            raise STGraphError(f"{self.handle}: seed frames must be (N, T, {self.net.dims}) "
                               f"in the layout of st-graph {self.graph.name!r}, got "
                               f"{seed.shape}")
        out = forecast(self.net, batch, horizon)
        return out[0] if single else out


def load_forecaster(store: Any, fetch_media: Callable[[str], bytes], name: str = "human_motion",
                    *, pick: str = "newest") -> Forecaster:
    """The S-RNN published for st-graph ``name``; ``pick``: ``newest`` or ``best`` (rank)."""
    import rql
    from learners.publish import load_npz
    from learners.srnn.model import SRNN, Normalized, load_arrays

    if pick not in ("newest", "best"):
        raise ValueError(f"pick must be 'newest' or 'best', got {pick!r}")
    found = rql.execute(store, NEWEST if pick == "newest" else BEST,
                        params={"g": graph_handle(name)})["result"]
    if not found:
        raise STGraphError(f"no S-RNN parameters for st-graph {name!r} in RoboBrain; publish "
                           "one with: robobrain learn srnn --publish")
    node = found[0]
    props = dict(node["props"])
    graph = read_stgraph(store, str(props.get("stgraph", name)))
    sizes = props["sizes"]
    net = SRNN(graph, edge_fc=int(sizes["edge_fc"]), edge_hidden=int(sizes["edge_hidden"]),
               node_hidden=int(sizes["node_hidden"]), node_fc=int(sizes["node_fc"]),
               residual=bool(props.get("residual", False)))
    if props.get("normalize"):  # the training clips' mean and std travel with the weights
        net = Normalized(net, np.zeros(net.dims), np.ones(net.dims))
    load_arrays(net, load_npz(fetch_media(str(props["media_key"]))))
    return Forecaster(str(node["handle"]), graph, net, props)
