"""S-RNN as a knowledge producer: ``stgraph.human_motion -HasParameters-> srnn.<...>@<hash>``.

A run reads nothing but the st-graph spec and the DeepMimic clips: it trains the S-RNN of the
human-motion st-graph (Fig. 5.5a) on the training clips and evaluates it on the held-out
clips (Table 5.1 protocol). The publication holds the st-graph itself (its nodes and edges,
``learners.srnn.stgraph``) and a Parameters node with the weights (npz in the media store)
whose props name the sizes, so ``learners.srnn.forecast.load_forecaster`` rebuilds the model
from RoboBrain alone: the graph by RQL, the weights by media key.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Any

from ingest.errors import FeedError
from ingest.parser import validate
from learners.producer import Model, ParameterSet, ProducerError, Progress
from learners.publish import Publication, build_publication, now
from learners.srnn.stgraph import STGraphError, graph_handle, motion_graph, stgraph_feed

__all__ = ["SRNNProducer"]

PROTOCOL = ("trained on 11 DeepMimic clips, tested on walk, run, dance_b, punch (held out by "
            "clip); seed 50 frames, forecast 100 at 25 fps; Euler-angle error, root excluded; "
            "sizes and schedule fixed before the run (no selection on the test clips)")


class SRNNProducer:
    """Human-motion S-RNN (ch. 5) as a producer (``robobrain learn srnn``)."""

    name = "srnn"
    version = "1"
    trust_prior = 0.6
    description = ("Structural-RNN (ch. 5): forecasts human motion from the spine / arms / "
                   "legs st-graph stored in RoboBrain (DeepMimic clips)")

    def config(self, *, quick: bool = False, seed: int = 0) -> dict[str, Any]:
        """Quick: 8-unit layers and 3 iterations (seconds); else the bench's reduced sizes."""
        from learners.srnn.experiment import motion_config

        return {"model": "srnn", "stgraph": "human_motion", **motion_config(quick=quick,
                                                                           seed=seed)}

    def _check(self, config: Mapping[str, Any]) -> None:
        if config.get("model") != "srnn":
            raise ProducerError(f"srnn: config.model must be 'srnn', got {config.get('model')!r}")
        for key in ("iterations", "batch", "bptt", "horizon", "seed_frames"):
            if not isinstance(config.get(key), int) or config[key] < 1:
                raise ProducerError(f"srnn: config.{key} must be a positive integer, got "
                                    f"{config.get(key)!r}")
        sizes = config.get("sizes")
        needed = ("edge_fc", "edge_hidden", "node_hidden", "node_fc")
        if not isinstance(sizes, Mapping) or any(
                not isinstance(sizes.get(k), int) or sizes[k] < 1 for k in needed):
            raise ProducerError(f"srnn: config.sizes needs positive integers {needed}, got "
                                f"{sizes!r}")

    def train(self, config: Mapping[str, Any], progress: Progress | None = None) -> Model:
        from learners.srnn.experiment import run_motion
        from learners.srnn.model import arrays_of

        self._check(config)
        graph = motion_graph()
        try:
            out = run_motion(config, graph=graph, models=("srnn",), progress=progress)
        except (STGraphError, ValueError) as exc:
            raise ProducerError(f"srnn: {exc}") from None
        net = out["nets"]["srnn"]
        props = {"stgraph": graph.name, "spec": graph.to_json(), "sizes": dict(config["sizes"]),
                 "residual": bool(config["residual"]),
                 "normalize": bool(config.get("normalize", True)), "fps": out["data"]["fps"],
                 "frame": [[n, j, d] for n, j, d in out["layout"]],
                 "protocol": PROTOCOL}
        params = (ParameterSet(concept=graph_handle(graph.name), edge="HasParameters",
                               arrays=arrays_of(net), concept_type="STGraph",
                               concept_name=graph.name, props=props),)
        return Model(self.name, params, dict(config), dict(out["data"]), now(),
                     state={"rows": out["rows"], "graph": graph})

    def evaluate(self, model: Model) -> dict[str, float]:
        rows = (model.state or {}).get("rows")
        if rows is None:
            raise ProducerError("srnn: evaluate needs a model returned by train in this "
                                "process")
        from learners.srnn.motion import HORIZONS_MS

        out = {}
        for name in ("srnn", "zero_velocity"):
            for ms, err in zip(HORIZONS_MS, rows[name]["error"], strict=True):
                out[f"{name}_error_{ms}ms"] = round(float(err), 6)
        return out

    def publish(self, model: Model) -> Publication:
        """The standard Parameters layout plus the st-graph's own nodes and edges."""
        pub = build_publication(self, model)
        graph = (model.state or {}).get("graph") or motion_graph()
        st = stgraph_feed(graph, source=pub.source)
        g = graph_handle(graph.name)
        nodes = [n for n in pub.feed["nodes"] if n.get("ref") != g] + st["nodes"]
        feed = {**pub.feed, "nodes": nodes, "edges": [*pub.feed["edges"], *st["edges"]]}
        try:
            validate(feed)
        except FeedError as exc:
            raise ProducerError(f"srnn: the published feed is invalid: {exc}") from None
        return replace(pub, feed=feed)
