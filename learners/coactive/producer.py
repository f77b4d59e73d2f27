"""TPP as a knowledge producer: trains on simulated users' feedback, publishes per attribute.

A run plays coactive sessions (Algorithm 1) over contexts of the three task classes, for
each user of a simulated population in turn (the published weights are what the robot
learned from all of them), then evaluates nDCG@1 / @3 on held-out contexts against each
user's expert labels. ``publish`` makes one Parameters node per concept the training saw:
``fragile -HasTrajectory-> tpp.fragile@<hash>`` with ``w_O`` (6, 6, 4) and ``w_E`` (75,),
and ``any_object -HasTrajectory-> tpp.any_object@<hash>`` for the shared part
(docs/learners.md).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from learners.coactive.algorithms import TPP
from learners.coactive.experiments import Config, learner_scale, make_world, world_scale
from learners.coactive.session import evaluate_ranker, run_online
from learners.coactive.sim import ManipulationWorld
from learners.coactive.users import FEEDBACK_KINDS, population
from learners.coactive.world import BASE, CONCEPTS, FEATURE_LAYOUT, TASK_CLASSES
from learners.producer import Model, ParameterSet, ProducerError, Progress
from learners.publish import Publication, build_publication, now

__all__ = ["TPPProducer"]


class TPPProducer:
    """The Trajectory Preference Perceptron of chapter 2, as a producer (``robobrain learn
    tpp``)."""

    name = "tpp"
    version = "1"
    trust_prior = 0.7
    description = ("Trajectory Preference Perceptron (ch. 2, Alg. 1): per-attribute trajectory "
                   "preferences from coactive feedback")

    def config(self, *, quick: bool = False, seed: int = 0) -> dict[str, Any]:
        """Quick: the synthetic world (milliseconds a context); else the pybullet world the
        planner scores in (about half a second a context, so a few minutes)."""
        return {
            "algorithm": "tpp", "seed": seed, "feedback": "click-one-to-replace-top",
            "users": 2 if quick else 3, "iterations_per_class": 4 if quick else 12,
            "candidates": 10 if quick else 15, "eval_contexts_per_class": 2 if quick else 4,
            "world": "synthetic" if quick else ManipulationWorld.name,
        }

    def _check(self, config: Mapping[str, Any]) -> None:
        if config.get("feedback") not in FEEDBACK_KINDS:
            raise ProducerError(f"tpp: config.feedback must be one of {', '.join(FEEDBACK_KINDS)}"
                                f", got {config.get('feedback')!r}")
        for key in ("users", "iterations_per_class", "candidates", "eval_contexts_per_class"):
            if not isinstance(config.get(key), int) or config[key] < 1:
                raise ProducerError(f"tpp: config.{key} must be a positive integer, got "
                                    f"{config.get(key)!r}")
        if config.get("world") not in ("synthetic", ManipulationWorld.name):
            raise ProducerError(f"tpp: unknown world {config.get('world')!r}: 'synthetic' or "
                                f"'{ManipulationWorld.name}'")

    def train(self, config: Mapping[str, Any], progress: Progress | None = None) -> Model:
        self._check(config)
        seed = int(config["seed"])
        cfg = Config(candidates=int(config["candidates"]), world=str(config["world"]),
                     train_seeds=(seed + 100,))
        world = make_world(cfg, seed)
        users = population(int(config["users"]), seed=seed, scale=world_scale(world))
        per_class = int(config["iterations_per_class"])
        # features standardized by their spread in another world of the planner (unlabelled
        # samples); the published rows are in raw units again (LinearModel.rows)
        learner = TPP(scale=learner_scale(cfg))
        total = len(users) * per_class * len(TASK_CLASSES)
        done, feedbacks, seen = 0, 0, {BASE}
        for u, user in enumerate(users):
            for c, cls in enumerate(TASK_CLASSES):
                stream = world.contexts(cls, per_class, start=1000 * u + 100 * c)
                seen.update(a for ctx in stream for a in ctx.obj.attributes)
                session = run_online(learner, user, stream, str(config["feedback"]))
                feedbacks += session.feedbacks
                done += per_class
                if progress is not None:
                    progress("coactive feedback", done, total)
        held_out = {cls: world.contexts(cls, int(config["eval_contexts_per_class"]),
                                        start=90_000) for cls in TASK_CLASSES}
        data = {"world": world.name, "users": len(users), "seed": seed,
                "contexts": total, "feedbacks": feedbacks,
                "held_out_contexts": sum(len(v) for v in held_out.values())}
        rows = learner.rows()
        params = tuple(
            ParameterSet(concept=c, edge="HasTrajectory",
                         arrays={"w_O": rows[c][0], "w_E": rows[c][1]},
                         concept_type="Concept" if c == BASE else "Attribute",
                         concept_name=c.replace("_", " "),
                         props={"feature_layout": {**FEATURE_LAYOUT, "features": world.name},
                                "score": "sum_over_attributes"})
            for c in CONCEPTS if c in seen)
        return Model(self.name, params, dict(config), data, now(),
                     state={"learner": learner, "users": users, "held_out": held_out})

    def evaluate(self, model: Model) -> dict[str, float]:
        state = model.state or {}
        if "learner" not in state:
            raise ProducerError("tpp: evaluate needs a model returned by train in this process")
        out: dict[str, float] = {}
        all1, all3 = [], []
        for cls, contexts in state["held_out"].items():
            per_user = [evaluate_ranker(state["learner"], contexts, u) for u in state["users"]]
            n1 = float(np.mean([m["ndcg@1"] for m in per_user]))
            n3 = float(np.mean([m["ndcg@3"] for m in per_user]))
            out[f"ndcg@1.{cls}"], out[f"ndcg@3.{cls}"] = round(n1, 6), round(n3, 6)
            all1.append(n1)
            all3.append(n3)
        out["ndcg@1"], out["ndcg@3"] = round(float(np.mean(all1)), 6), round(
            float(np.mean(all3)), 6)
        return out

    def publish(self, model: Model) -> Publication:
        return build_publication(self, model)
