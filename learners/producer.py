"""The knowledge-producer protocol: what every learner offers the platform (DESIGN.md s. 8).

A producer trains on its own data, evaluates with its chapter's metrics and turns the model
into a publication (a native feed plus arrays for the media store). The platform
(``learners.publish``) sends the publication through the KB like any partner's feed; the
producer conformance suite (tests/test_producer_conformance.py) checks every registered
producer the same way, as tests/test_store_conformance.py checks every graph store.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from engine.model import check_edge_type
from ingest.publish import PublishError

if TYPE_CHECKING:
    from learners.publish import Publication

__all__ = ["Model", "ParameterSet", "Producer", "ProducerError", "Progress", "check_producer"]

Progress = Callable[[str, int, int], None]
"""``progress(stage, done, total)``: a producer reports how far a long step has got."""

_NAME_RE = re.compile(r"^[a-z][a-z0-9_]*\Z")
_ARRAY_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*\Z")


class ProducerError(PublishError):
    """A producer or its model breaks the protocol (what, where, how to fix)."""


@dataclass(frozen=True)
class ParameterSet:
    """One learned model about one concept: becomes one Parameters node and one edge.

    ``concept`` is the handle of the concept node (``fragile``), ``edge`` the edge type from
    the concept to the Parameters node (``HasTrajectory``), ``arrays`` the named numpy arrays
    (weights, heatmaps) that go to the media store as one npz, ``props`` extra properties.
    """

    concept: str
    edge: str
    arrays: Mapping[str, np.ndarray]
    concept_type: str = "Concept"
    concept_name: str | None = None
    props: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Model:
    """What ``train`` returns: the parameter sets, the run's config and data provenance."""

    producer: str
    parameters: tuple[ParameterSet, ...]
    config: Mapping[str, Any]
    data: Mapping[str, Any]
    trained_at: float
    metrics: Mapping[str, float] = field(default_factory=dict)
    state: Any = None  # producer-private (e.g. held-out contexts for ``evaluate``)

    def with_metrics(self, metrics: Mapping[str, float]) -> Model:
        """The same model with its evaluation recorded (published with it)."""
        return Model(self.producer, self.parameters, self.config, self.data, self.trained_at,
                     dict(metrics), self.state)


@runtime_checkable
class Producer(Protocol):
    """A learner the platform can run, evaluate and publish (``robobrain learn NAME``)."""

    name: str
    version: str
    trust_prior: float
    description: str

    def config(self, *, quick: bool = False, seed: int = 0) -> dict[str, Any]:
        """The hyper-parameters of a run; ``quick`` is the tiny one tests and --quick use."""
        ...

    def train(self, config: Mapping[str, Any], progress: Progress | None = None) -> Model:
        """Learn on the producer's own data; the model records the data provenance."""
        ...

    def evaluate(self, model: Model) -> dict[str, float]:
        """The chapter's metrics (e.g. nDCG@1, nDCG@3) with their protocol."""
        ...

    def publish(self, model: Model) -> Publication:
        """The feed and arrays of ``model`` (``learners.publish.build_publication`` builds
        the standard layout); nothing is written until the platform sends it."""
        ...


def check_producer(producer: object) -> Producer:
    """``producer`` if it has the protocol's members with usable values, else ProducerError."""
    if not isinstance(producer, Producer):
        missing = [m for m in ("name", "version", "trust_prior", "description", "config",
                               "train", "evaluate", "publish") if not hasattr(producer, m)]
        raise ProducerError(f"{producer!r} is not a producer: missing {', '.join(missing)} "
                            "(see learners/producer.py)")
    if not _NAME_RE.match(producer.name):
        raise ProducerError(f"producer name {producer.name!r} must be lowercase letters, digits "
                            "and '_', starting with a letter (it becomes part of handles)")
    if not (isinstance(producer.trust_prior, int | float)
            and 0.0 <= float(producer.trust_prior) <= 1.0):
        raise ProducerError(f"producer {producer.name!r}: trust_prior must be in [0, 1], got "
                            f"{producer.trust_prior!r}")
    if not str(producer.version).strip():
        raise ProducerError(f"producer {producer.name!r}: version is empty")
    return producer


def check_model(model: Model) -> None:
    """Raise ProducerError naming the first parameter set that cannot be published."""
    if not model.parameters:
        raise ProducerError(f"model of {model.producer!r} has no parameter sets to publish")
    seen: set[str] = set()
    for i, ps in enumerate(model.parameters):
        where = f"{model.producer}: parameters[{i}] ({ps.concept!r})"
        if not ps.concept.strip():
            raise ProducerError(f"{where}: concept handle is empty")
        if ps.concept in seen:
            raise ProducerError(f"{where}: concept published twice in one model; one "
                                "parameter set per concept")
        seen.add(ps.concept)
        try:
            check_edge_type(ps.edge)
        except ValueError as exc:
            raise ProducerError(f"{where}: {exc}") from None
        if not ps.arrays:
            raise ProducerError(f"{where}: no arrays")
        for name, arr in ps.arrays.items():
            if not _ARRAY_RE.match(name):
                raise ProducerError(f"{where}: array name {name!r} is not an identifier")
            if not isinstance(arr, np.ndarray) or arr.dtype == object:
                raise ProducerError(f"{where}: array {name!r} must be a numeric numpy array, "
                                    f"got {type(arr).__name__}")
            if arr.dtype.kind == "f" and not np.isfinite(arr).all():
                raise ProducerError(f"{where}: array {name!r} has NaN or infinite values")
    for key, value in model.metrics.items():
        if not isinstance(value, int | float) or not math.isfinite(value):
            raise ProducerError(f"{model.producer}: metric {key!r} is not a finite number: "
                                f"{value!r}")
