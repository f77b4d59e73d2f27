"""PlanIt as a knowledge producer (``robobrain learn planit``): affordances per activity.

A run draws the rooms (planners.navigation.scene), lets the simulated crowd label
trajectories in them, learns the affordances by EM on the training rooms (the background
settings chosen on inner folds of those) and evaluates on held-out rooms of each kind.
``publish`` makes, per activity seen in training, ``watching -SpatiallyDistributedAs->
planit.watching@<hash>``: a Parameters node whose props carry the named parameters (as the
original PlanIt feeds' ``nodeProps`` did) and whose npz holds ``theta`` and the Fig. 3.5
``heatmap``, and ``watching -SpatiallyDistributedAs-> planit.watching.heatmap@<hash>``: a
Heatmap node showing the Fig. 3.5-style PNG (docs/planit.md).
"""

from __future__ import annotations

import copy
import hashlib
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from engine.kb import KB
from ingest.errors import FeedError
from ingest.parser import validate
from learners.planit.crowd import TRUE_MODEL, Crowd
from learners.planit.em import recovery_error
from learners.planit.experiments import (
    label_dataset,
    learn,
    misclassification,
    ndcg,
    resample,
    select_settings,
)
from learners.planit.labelling import ContributedLabels, kb_labels
from learners.planit.model import THETA_FIELDS, Affordance, canonical_heatmap
from learners.planit.render import PNG_MIME, heatmap_png
from learners.producer import Model, ParameterSet, ProducerError, Progress
from learners.publish import HASH_CHARS, NPZ_MIME, Publication, build_publication, now
from planners.navigation.scene import KINDS, make_dataset

__all__ = ["HEATMAP", "PlanItProducer", "affordance_parameters"]

#: How the published heatmap array is laid out (Fig. 3.5).
HEATMAP = {"cells": 64, "extent_m": 2.0,
           "frame": "human at the centre facing +x, the object 1 m ahead; rows along y"}


def affordance_parameters(aff: Affordance, eta_0: float, dist_max: float | None = None
                          ) -> ParameterSet:
    """The published form of one activity's affordance (docs/planit.md); ``dist_max``, the
    distance cap the nested selection chose, is recorded for provenance."""
    return ParameterSet(concept=aff.kind, edge="SpatiallyDistributedAs", concept_type="Activity",
                        arrays={"theta": aff.theta(),
                                "heatmap": canonical_heatmap(aff, HEATMAP["cells"],
                                                             HEATMAP["extent_m"])},
                        props={"affordance": aff.props(), "eta_0": eta_0,
                               **({} if dist_max is None else {"dist_max": dist_max}),
                               "theta_fields": list(THETA_FIELDS), "heatmap": HEATMAP})


class PlanItProducer:
    """Planning affordances of chapter 3 learned from simulated crowd labels."""

    name = "planit"
    version = "1"
    trust_prior = 0.7
    description = ("PlanIt (ch. 3): per-activity planning affordances (von Mises, Gaussian, "
                   "Beta; eqs. 3.1-3.5) learned by EM from crowd labels")

    def config(self, *, quick: bool = False, seed: int = 0) -> dict[str, Any]:
        """Quick: 8 rooms, 8 trajectories each (a second); else the chapter's 112 rooms.
        ``label_kb``: a KB file whose contributors' labels (``POST /labels``) join the
        training rooms (None: the simulated crowd only)."""
        return {"seed": seed, "environments": 8 if quick else 112,
                "trajectories_per_environment": 8 if quick else 22,
                "held_out_share": 0.25, "em_iterations": 8 if quick else 25,
                "labellers": 20, "careless": 0.2, "label_kb": None}

    def _check(self, config: Mapping[str, Any]) -> None:
        for key in ("environments", "trajectories_per_environment", "em_iterations",
                    "labellers"):
            if not isinstance(config.get(key), int) or config[key] < 1:
                raise ProducerError(f"planit: config.{key} must be a positive integer, got "
                                    f"{config.get(key)!r}")
        if config["environments"] < 4:
            raise ProducerError("planit: config.environments must be >= 4 (train and held-out "
                                "rooms of both kinds)")
        kb = config.get("label_kb")
        if kb is not None and not (isinstance(kb, str) and Path(kb).is_file()):
            raise ProducerError(f"planit: config.label_kb must be the path of an existing KB "
                                f"file (data_dir/kb.sqlite) or null, got {kb!r}")
        for key in ("held_out_share", "careless"):
            v = config.get(key)
            if not isinstance(v, int | float) or not 0.0 <= v < 1.0:
                raise ProducerError(f"planit: config.{key} must be in [0, 1), got {v!r}")

    def train(self, config: Mapping[str, Any], progress: Progress | None = None) -> Model:
        self._check(config)
        seed = int(config["seed"])
        scenes = make_dataset(int(config["environments"]), seed)
        crowd = Crowd(int(config["labellers"]), float(config["careless"]), seed=seed)
        labels = label_dataset(scenes, int(config["trajectories_per_environment"]), crowd, seed)
        if progress is not None:
            progress("crowd labels", len(scenes), len(scenes))
        train, held = [], []
        for kind in KINDS:
            mine = [s for s in scenes if s.kind == kind]
            n_held = max(1, round(len(mine) * float(config["held_out_share"])))
            train += mine[:-n_held]
            held += mine[-n_held:]
        contributed = self._contributed(config.get("label_kb"))
        if contributed is not None:  # contributors' rooms train; the held-out stay simulated
            labels = {**labels, **contributed.labels}
            train += list(contributed.scenes.values())
        iterations = int(config["em_iterations"])
        sel = select_settings(train, labels, iterations=iterations)
        if progress is not None:
            progress("settings chosen on inner folds of the training rooms", 1, 1)
        model = learn(train, labels, sel.eta_0, iterations, sel.dist_max)
        seen = sorted({a.kind for s in train for a in s.activities})
        params = tuple(affordance_parameters(model.affordances[k], sel.eta_0, sel.dist_max)
                       for k in seen)
        bad = sum(len(lab.bad_points()) for s in train for lab in labels[s.name])
        data = {"environments": len(scenes), "train_environments": len(train),
                "held_out_environments": len(held), "labelled_trajectories":
                sum(len(v) for v in labels.values()), "bad_waypoints": bad, "seed": seed,
                "crowd": "learners.planit.crowd (simulated)",
                "selection": {"eta_0": sel.eta_0, "dist_max": sel.dist_max,
                              "inner_misclassification": round(sel.inner_miscls, 6)},
                "contributed": None if contributed is None else {
                    "labels": len(contributed), "contributors": len(contributed.contributors),
                    "rooms": len(contributed.scenes),
                    "bad_waypoints": int(sum(len(p) for _, p in contributed.em_data()))}}
        return Model(self.name, params, dict(config), data, now(),
                     state={"model": model, "labels": labels, "held_out": held,
                            "seen": seen})

    @staticmethod
    def _contributed(path: str | None) -> ContributedLabels | None:
        """Contributors' labels from a KB, their rooms renamed ``contributed/<room>`` so they
        never collide with the simulated rooms of the same name."""
        if path is None:
            return None
        kb = KB(Path(path))
        try:
            got = kb_labels(kb)
        except ValueError as exc:
            raise ProducerError(f"planit: {exc}") from None
        finally:
            kb.close()
        scenes = {f"contributed/{n}": replace(s, name=f"contributed/{n}")
                  for n, s in got.scenes.items()}
        labels = {f"contributed/{n}": v for n, v in got.labels.items()}
        return ContributedLabels(scenes, labels, got.contributors)

    def evaluate(self, model: Model) -> dict[str, float]:
        state = model.state or {}
        if "model" not in state:
            raise ProducerError("planit: evaluate needs a model returned by train in this "
                                "process")
        learned, labels = state["model"], state["labels"]
        rates, gains = [], []
        for s in state["held_out"]:
            labs = labels[s.name]
            costs = [learned.log_cost(s, resample(lab.trajectory.points)) for lab in labs]
            scores = [lab.score for lab in labs]
            if (r := misclassification(costs, scores)) is not None:
                rates.append(r)
            if (g := ndcg(costs, scores, 3)) is not None:
                gains.append(g)
        err = recovery_error(learned, TRUE_MODEL, state["seen"])
        return {"misclassification": round(float(np.mean(rates or [0.5])), 6),
                "ndcg@3": round(float(np.mean(gains or [0.0])), 6),
                "recovery_error": round(err["mean"], 6)}

    def publish(self, model: Model) -> Publication:
        """The platform's layout plus, per activity, a Heatmap node with the Fig. 3.5-style
        PNG (shown by viewers) and the same npz (its ``heatmap`` array): ``watching
        -SpatiallyDistributedAs-> planit.watching.heatmap@<hash>``."""
        pub = build_publication(self, model)
        feed = copy.deepcopy(pub.feed)
        media, mime = dict(pub.media), dict(pub.mime)
        sets = {ps.concept: ps for ps in model.parameters}
        for node in [n for n in feed["nodes"] if n.get("type") == "Parameters"]:
            props = node["props"]
            kind, key = props["concept"], props["media_key"]
            png = heatmap_png(Affordance.from_props(props["affordance"], node["handle"]),
                              np.asarray(sets[kind].arrays["heatmap"]), HEATMAP["extent_m"])
            png_key = hashlib.sha256(png).hexdigest()
            media[png_key], mime[png_key] = png, PNG_MIME
            handle = f"{self.name}.{kind}.heatmap@{key[:HASH_CHARS]}"
            feed["nodes"].append({
                "ref": handle, "handle": handle, "type": "Heatmap",
                "name": f"{kind} affordance heatmap",
                "props": {"array": "heatmap", "parameters": node["handle"], "png": png_key,
                          **HEATMAP},
                "media": [{"key": png_key, "mime": PNG_MIME, "show": True},
                          {"key": key, "mime": NPZ_MIME, "show": False}]})
            feed["edges"].append({"src": kind, "type": "SpatiallyDistributedAs",
                                  "dst": handle})
        try:
            validate(feed)
        except FeedError as exc:
            raise ProducerError(f"planit: the published feed is invalid: {exc}") from None
        return Publication(pub.source, pub.trust_prior, feed, media, pub.handles, mime)
