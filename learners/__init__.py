"""Learners of chapters 2-5 as knowledge producers that publish their parameters as feeds.

The platform: ``learners.producer`` (the protocol), ``learners.registry`` (the producers),
``learners.publish`` (feed + npz media, through the KB or a server). The producers: coactive
TPP (``learners.coactive``), PlanIt (``learners.planit``), F-RNN-EL (``learners.anticipation``).
See docs/learners.md.
"""

from __future__ import annotations

from learners.producer import Model, ParameterSet, Producer, ProducerError
from learners.publish import (
    ClientSink,
    KBSink,
    Publication,
    Published,
    build_publication,
    load_npz,
    publish,
)
from learners.registry import Registry, UnknownProducer, default_registry

__all__ = [
    "ClientSink", "KBSink", "Model", "ParameterSet", "Producer", "ProducerError",
    "Publication", "Published", "Registry", "UnknownProducer", "build_publication",
    "default_registry", "load_npz", "publish",
]
