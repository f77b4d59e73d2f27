"""F-RNN-EL as a knowledge producer: ``driver -HasParameters-> frnn_el.driver@<hash>``.

A run holds out one stratified fold of all Brain4Cars events, trains F-RNN-EL on the rest
(augmented, class-balanced) and picks the epoch and p_th on a validation part of the
training events (nested: the held-out fold is never used to choose). ``evaluate`` reports
Algorithm 3's precision / recall / time-to-maneuver on the held-out fold. The published
Parameters node carries the weights (npz in the media store), p_th, the class order, the
stream columns and the protocol in its props; ``predictor_from`` rebuilds the model from
them (what ``robobrain``'s consumers and the round-trip test do).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from learners.anticipation.data import (
    AUGMENT_SCHEMES,
    STEP_S,
    DataError,
    augment,
    load,
    stratified_folds,
)
from learners.anticipation.data import validation_split as _split
from learners.anticipation.evaluate import anticipate, best_threshold, scores
from learners.producer import Model, ParameterSet, ProducerError, Progress
from learners.publish import Publication, build_publication, now

__all__ = ["FRNNELProducer", "predictor_from"]

PROTOCOL = ("held-out stratified fold 0 of 5 (fold seed = run seed); epoch and p_th chosen by "
            "F1 on a stratified 20% validation part of the training folds (nested)")


class FRNNELProducer:
    """Maneuver anticipation (ch. 4, F-RNN-EL) as a producer (``robobrain learn frnn_el``)."""

    name = "frnn_el"
    version = "1"
    trust_prior = 0.7
    description = ("Fusion-RNN with exponential loss (ch. 4): anticipates lane changes and "
                   "turns from driver and road features (Brain4Cars)")

    def config(self, *, quick: bool = False, seed: int = 0) -> dict[str, Any]:
        """Quick: a small net for a few epochs (about a second); else section 4.9.2's sizes."""
        return {"model": "frnn_el", "seed": seed, "setting": "all", "dims": 13,
                "hidden": 8 if quick else 64, "fusion": 8 if quick else 64,
                "road_hidden": 0, "epochs": 4 if quick else 60, "eval_every": 2 if quick else 5,
                "copies": 1 if quick else 4, "batch": 128 if quick else 64, "lr": 1e-3,
                "augment": "window"}

    def _check(self, config: Mapping[str, Any]) -> None:
        for key in ("hidden", "fusion", "epochs", "eval_every", "copies", "batch"):
            if not isinstance(config.get(key), int) or config[key] < 1:
                raise ProducerError(f"frnn_el: config.{key} must be a positive integer, got "
                                    f"{config.get(key)!r}")
        road = config.get("road_hidden", 0)
        if not isinstance(road, int) or road < 0:
            raise ProducerError(f"frnn_el: config.road_hidden must be an integer >= 0 (0: road "
                                f"features straight into the fusion layer), got {road!r}")
        scheme = config.get("augment", "subset")
        if scheme not in AUGMENT_SCHEMES:
            raise ProducerError(f"frnn_el: config.augment must be one of "
                                f"{', '.join(AUGMENT_SCHEMES)} (window: the authors' contiguous "
                                f"runs), got {scheme!r}")
        if config.get("model") != "frnn_el":
            raise ProducerError(f"frnn_el: config.model must be 'frnn_el', got "
                                f"{config.get('model')!r}")

    def train(self, config: Mapping[str, Any], progress: Progress | None = None) -> Model:
        from learners.anticipation.models import RNNAnticipator

        self._check(config)
        seed = int(config["seed"])
        try:
            ds = load(str(config["setting"]), int(config["dims"]))
        except DataError as exc:
            raise ProducerError(f"frnn_el: {exc}") from None
        test = stratified_folds(ds.y, 5, seed)[0]
        train = np.setdiff1d(np.arange(ds.y.size), test)
        fit, val = _split(train, ds.y, 0.2, seed=seed)
        # configs from before the key trained on the first version's subsets
        Xa, ya = augment(ds.X[fit], ds.y[fit], copies=int(config["copies"]), seed=seed,
                         scheme=str(config.get("augment", "subset")))
        net = RNNAnticipator("frnn_el", ds.X.shape[2], len(ds.classes), ds.inside, ds.outside,
                             hidden=int(config["hidden"]), fusion=int(config["fusion"]),
                             road_hidden=int(config.get("road_hidden", 0)),
                             epochs=int(config["epochs"]), lr=float(config["lr"]),
                             batch=int(config["batch"]),
                             eval_every=int(config["eval_every"]), seed=seed)
        chosen: dict[int, tuple[float, float]] = {}

        def on_checkpoint(epoch: int, m: RNNAnticipator) -> None:
            chosen[epoch] = best_threshold(m.predict_steps(ds.X[val]), ds.y[val])
            if progress is not None:
                progress("frnn_el epochs", epoch, int(config["epochs"]))

        net.fit(Xa, ya, on_checkpoint=on_checkpoint)
        epoch = max(chosen, key=lambda e: (chosen[e][1], -e))
        net.select(epoch)
        p_th = chosen[epoch][0]
        data = {"file": ds.path.rsplit("/", 1)[-1], "events": int(ds.y.size),
                "fit_events": int(fit.size), "validation_events": int(val.size),
                "test_events": int(test.size), "augmented_sequences": int(ya.size),
                "counts": ds.counts(), "seed": seed}
        props = {"p_th": p_th, "epoch": epoch, "classes": list(ds.classes),
                 "inside_columns": list(ds.inside), "outside_columns": list(ds.outside),
                 "dims": int(ds.X.shape[2]), "hidden": int(config["hidden"]),
                 "fusion": int(config["fusion"]),
                 "road_hidden": int(config.get("road_hidden", 0)), "step_s": STEP_S,
                 "protocol": PROTOCOL}
        params = (ParameterSet(concept="driver", edge="HasParameters", arrays=net.arrays(),
                               concept_type="Concept", concept_name="driver", props=props),)
        return Model(self.name, params, dict(config), data, now(),
                     state={"net": net, "X": ds.X[test], "y": ds.y[test], "p_th": p_th})

    def evaluate(self, model: Model) -> dict[str, float]:
        state = model.state or {}
        if "net" not in state:
            raise ProducerError("frnn_el: evaluate needs a model returned by train in this "
                                "process")
        pred, first = anticipate(state["net"].predict_steps(state["X"]), state["p_th"])
        s = scores(state["y"], pred, first)
        return {k: round(float(s[k]), 6) for k in ("precision", "recall", "f1",
                                                   "time_to_maneuver_s")}

    def publish(self, model: Model) -> Publication:
        return build_publication(self, model)


def predictor_from(props: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> Any:
    """The published model rebuilt from a Parameters node's props and its npz arrays."""
    from learners.anticipation.models import RNNAnticipator

    missing = [k for k in ("classes", "dims", "hidden", "fusion", "inside_columns",
                           "outside_columns") if k not in props]
    if missing:
        raise ProducerError(f"Parameters node lacks {', '.join(missing)} in its props; it was "
                            "not published by the frnn_el producer")
    net = RNNAnticipator("frnn_el", int(props["dims"]), len(props["classes"]),
                         tuple(props["inside_columns"]), tuple(props["outside_columns"]),
                         hidden=int(props["hidden"]), fusion=int(props["fusion"]),
                         # models published before road_hidden existed had a 64-unit road LSTM
                         road_hidden=int(props.get("road_hidden", 64)))
    return net.load_arrays(arrays)
