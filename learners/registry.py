"""The registry of knowledge producers, built explicitly (no registration by import).

``default_registry()`` lists the built-in producers; a new learner (PlanIt, anticipation,
S-RNN) adds one line to ``_BUILTIN`` and passes tests/test_producer_conformance.py as is.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Iterator

from learners.producer import Producer, ProducerError, check_producer

__all__ = ["Registry", "UnknownProducer", "default_registry"]


class UnknownProducer(ProducerError, LookupError):
    """No producer of that name; carries the closest registered name."""

    def __init__(self, name: str, known: list[str]) -> None:
        close = difflib.get_close_matches(name, known, n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        super().__init__(f"no producer named '{name}'{hint} (registered: "
                         f"{', '.join(known) or 'none'}; list them with: robobrain learners)")


class Registry:
    """Producer factories by name (a producer is built only when it is used)."""

    def __init__(self) -> None:
        self._factories: dict[str, Callable[[], Producer]] = {}

    def register(self, name: str, factory: Callable[[], Producer]) -> None:
        if name in self._factories:
            raise ProducerError(f"producer '{name}' is already registered")
        self._factories[name] = factory

    def names(self) -> list[str]:
        return sorted(self._factories)

    def get(self, name: str) -> Producer:
        """A new producer instance, checked against the protocol."""
        if name not in self._factories:
            raise UnknownProducer(name, self.names())
        producer = check_producer(self._factories[name]())
        if producer.name != name:
            raise ProducerError(f"producer registered as '{name}' calls itself "
                                f"'{producer.name}'")
        return producer

    def __iter__(self) -> Iterator[Producer]:
        return (self.get(n) for n in self.names())


def _tpp() -> Producer:
    from learners.coactive.producer import TPPProducer

    return TPPProducer()


def _planit() -> Producer:
    from learners.planit.producer import PlanItProducer

    return PlanItProducer()


def _frnn_el() -> Producer:
    from learners.anticipation.producer import FRNNELProducer

    return FRNNELProducer()


def _srnn() -> Producer:
    from learners.srnn.producer import SRNNProducer

    return SRNNProducer()


_BUILTIN: dict[str, Callable[[], Producer]] = {
    "tpp": _tpp,
    "planit": _planit,
    "frnn_el": _frnn_el,
    "srnn": _srnn,
}


def default_registry() -> Registry:
    """The built-in producers."""
    reg = Registry()
    for name, factory in _BUILTIN.items():
        reg.register(name, factory)
    return reg
