"""The manipulation planner of section 6.7 (Fig. 6.5): knowledge from RoboBrain, through RQL.

It asks a running server (``api.client.RoboBrainClient``) for the attributes of the objects
in the scene and for the trajectory parameters of the held object's attributes, with the
RQL of section 6.7.1; loads the arrays from the media store; samples diverse candidates;
ranks them by the learned score ``s = Σ_a w_O^a · phi_O + w_E^a · phi_E`` (docs/learners.md)
and returns the top three. Executing the best one gives an outcome, sent back as robot
feedback on every Parameters node used, which moves their belief. The planner imports no
learner: the published layout is the only contract.
"""

from __future__ import annotations

import io
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from api.client import RoboBrainClient
from planners.manipulation.catalog import ATTRIBUTES
from planners.manipulation.context import Context
from planners.manipulation.execute import Outcome, execute
from planners.manipulation.features import PHI_E_DIM, PHI_O_DIM, features
from planners.manipulation.sampler import Candidate, sample_candidates
from planners.manipulation.world import world_for

#: Section 6.7.1's queries, verbatim, with the object and the scene bound as parameters.
PROGRAM = """\
attributes n := fetch ({name: n}) -> ['HasAttribute'] -> (v)
trajectories a := fetch ({handle: a}) -> ['HasTrajectory'] -> (v)
trajectory_parameters := map(λa → trajectories a) attributes $object
[trajectory_parameters, trajectories 'any_object', map(λn → attributes n) $scene]
"""
#: The concept whose parameters every object uses (docs/learners.md).
BASE_CONCEPT = "any_object"
TOP = 3
#: What ``feature_layout.features`` says for weights learned on this module's features.
FEATURES_ID = "planners.manipulation"


class PlannerError(RuntimeError):
    """The knowledge the planner got cannot be used (another layout, a truncated answer)."""


class MissingKnowledge(PlannerError):
    """RoboBrain has no trajectory parameters for the object's attributes."""


@dataclass(frozen=True)
class Parameters:
    """One Parameters node the planner scores with: handle, concept, belief and arrays."""

    handle: str
    concept: str
    belief: float
    trained_at: float
    w_O: np.ndarray
    w_E: np.ndarray
    #: the feature generator the weights were learned on (``feature_layout.features``);
    #: weights learned on another one (e.g. ``synthetic``) rank, but mean less here
    features: str = FEATURES_ID


@dataclass(frozen=True)
class Knowledge:
    """What RQL returned for a context: scene attributes and the parameters chosen."""

    attributes: dict[str, list[str]]
    parameters: list[Parameters]

    def weights(self) -> np.ndarray:
        """The summed weight vector over the chosen nodes (features' layout)."""
        w = np.zeros(PHI_O_DIM + PHI_E_DIM)
        for p in self.parameters:
            w += np.concatenate([p.w_O.reshape(-1), p.w_E])
        return w


@dataclass(frozen=True)
class Ranked:
    rank: int
    score: float
    candidate: Candidate


@dataclass
class PlanResult:
    """Fig. 6.5's answer: the top three of ``n_candidates``, with timings (ms)."""

    context: Context
    knowledge: Knowledge
    top: list[Ranked]
    n_candidates: int
    timings: dict[str, float] = field(default_factory=dict)
    outcome: Outcome | None = None
    feedback: dict[str, float] = field(default_factory=dict)  # handle -> belief after

    def summary(self) -> dict[str, Any]:
        """JSON-able summary (what the CLI prints with --json)."""
        return {"object": self.context.held, "task_class": self.context.task_class,
                "task": self.context.task, "seed": self.context.seed,
                "attributes": self.knowledge.attributes,
                "parameters": [{"handle": p.handle, "concept": p.concept, "belief": p.belief,
                                "features": p.features} for p in self.knowledge.parameters],
                "candidates": self.n_candidates,
                "top": [{"rank": r.rank, "score": round(r.score, 4),
                         "method": r.candidate.method} for r in self.top],
                "timings_ms": {k: round(v, 1) for k, v in self.timings.items()},
                "outcome": None if self.outcome is None else
                {"success": self.outcome.success, "reason": self.outcome.reason,
                 "max_tilt_deg": self.outcome.max_tilt_deg,
                 "min_human_distance": self.outcome.min_human_distance},
                "feedback": self.feedback}


def _node_list(value: Any) -> list[dict[str, Any]]:
    items = value if isinstance(value, list) else []
    out: list[dict[str, Any]] = []
    for x in items:
        if isinstance(x, list):
            out += _node_list(x)
        elif isinstance(x, dict) and x.get("kind") == "node":
            out.append(x)
    return out


class ManipulationPlanner:
    """Plans with knowledge retrieved from a RoboBrain server; see the module docstring."""

    def __init__(self, client: RoboBrainClient, *, n_candidates: int = 8, seed: int = 0,
                 limit: int | None = None) -> None:
        self.client = client
        self.n_candidates = n_candidates
        self.seed = seed
        self.limit = limit  # RQL answer size (the server's default when None)
        self._arrays: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    # -- knowledge --------------------------------------------------------------------------
    def retrieve(self, context: Context) -> Knowledge:
        """Attributes of every scene object and the held object's parameters, by one RQL
        program; per concept the most believed node (then the newest) is used."""
        answer = self.client.query(PROGRAM, limit=self.limit,
                                   params={"object": context.held, "scene": context.names()})
        if answer.truncated:
            raise PlannerError(f"RoboBrain truncated the answer about '{context.held}' "
                               f"({answer.reason}); the planner would miss parameters: ask "
                               "for a larger limit")
        per_attr, base, scene = answer.value
        attributes = {name: sorted({n["handle"] for n in _node_list(attrs)} & set(ATTRIBUTES))
                      for name, attrs in zip(context.names(), scene, strict=True)}
        best: dict[str, dict[str, Any]] = {}
        for node in _node_list(per_attr) + _node_list(base):
            if node.get("type") != "Parameters":
                continue
            concept = (node.get("props") or {}).get("concept", node["handle"])
            key = (node["belief"], (node.get("props") or {}).get("trained_at", 0.0))
            cur = best.get(concept)
            if cur is None or key > (cur["belief"], cur["props"].get("trained_at", 0.0)):
                best[concept] = node
        if not best:
            raise MissingKnowledge(
                f"RoboBrain has no trajectory parameters for '{context.held}' (attributes "
                f"{attributes.get(context.held, [])}) nor for '{BASE_CONCEPT}'; publish some, "
                "e.g. `robobrain learn tpp --publish`")
        params = [self._load(node, concept) for concept, node in sorted(best.items())]
        return Knowledge(attributes, params)

    def _load(self, node: dict[str, Any], concept: str) -> Parameters:
        props = node.get("props") or {}
        layout = props.get("feature_layout") or {}
        want_o = [len(ATTRIBUTES), len(ATTRIBUTES), 4]
        if layout.get("attributes", list(ATTRIBUTES)) != list(ATTRIBUTES) or \
                (layout.get("phi_O") or {}).get("shape", want_o) != want_o or \
                (layout.get("phi_E") or {}).get("dim", PHI_E_DIM) != PHI_E_DIM:
            raise PlannerError(f"parameters {node['handle']}: feature layout {layout} is not "
                               f"this planner's (attributes {list(ATTRIBUTES)}, phi_O "
                               f"{want_o}, phi_E {PHI_E_DIM})")
        key = props.get("media_key") or (node.get("media") or [None])[0]
        if not key:
            raise PlannerError(f"parameters {node['handle']} have no media key")
        if key not in self._arrays:
            arrays = np.load(io.BytesIO(self.client.media(key)))
            w_o, w_e = np.asarray(arrays["w_O"], float), np.asarray(arrays["w_E"], float)
            if w_o.shape != tuple(want_o) or w_e.shape != (PHI_E_DIM,):
                raise PlannerError(f"parameters {node['handle']}: arrays w_O {w_o.shape}, "
                                   f"w_E {w_e.shape}; expected {tuple(want_o)} and (75,)")
            self._arrays[key] = (w_o, w_e)
        w_o, w_e = self._arrays[key]
        return Parameters(node["handle"], concept, float(node["belief"]),
                          float(props.get("trained_at", 0.0)), w_o, w_e,
                          str(layout.get("features", FEATURES_ID)))

    # -- planning ---------------------------------------------------------------------------
    def plan(self, context: Context, knowledge: Knowledge | None = None) -> PlanResult:
        """Sample, score with the retrieved parameters and keep the top three."""
        t0 = time.perf_counter()
        knowledge = knowledge or self.retrieve(context)
        t1 = time.perf_counter()
        world = world_for(context)  # built once per scene, then cached
        t_scene = time.perf_counter()
        cands = sample_candidates(world, self.n_candidates, seed=self.seed)
        t2 = time.perf_counter()
        scored_ctx = context.with_attributes(knowledge.attributes)
        w = knowledge.weights()
        scores = [float(w @ features(scored_ctx, c.joints)) for c in cands]
        order = sorted(range(len(cands)), key=lambda i: (-scores[i], i))
        top = [Ranked(r + 1, scores[i], cands[i]) for r, i in enumerate(order[:TOP])]
        t3 = time.perf_counter()
        return PlanResult(context, knowledge, top, len(cands),
                          {"retrieve": (t1 - t0) * 1e3, "scene": (t_scene - t1) * 1e3,
                           "sample": (t2 - t_scene) * 1e3, "rank": (t3 - t2) * 1e3})

    def act(self, result: PlanResult) -> PlanResult:
        """Execute the top trajectory and post its outcome on every Parameters node used."""
        outcome = execute(world_for(result.context), result.top[0].candidate.joints)
        result.outcome = outcome
        for p in result.knowledge.parameters:
            written = self.client.feedback(verdict=outcome.verdict, node=p.handle,
                                           user="planners.manipulation")
            result.feedback[p.handle] = written.node.belief if written.node else p.belief
        return result
