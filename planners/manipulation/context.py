"""A task context x: which object is moved from where to where, among which objects.

Contexts are plain, frozen, hashable data (no pybullet), drawn deterministically from a seed,
and serializable, so learners and simulated users can store and replay them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from planners.manipulation.catalog import ATTRIBUTES, CATALOG, HUMAN, TASK_CLASSES, TASKS

#: Table top height of pybullet_data's table/table.urdf placed at the origin.
TABLE_TOP = 0.626
#: Half extents of the table top (x, y).
TABLE_HALF = (0.75, 0.5)
#: Where the arm's base sits on the table (before the context's offset).
ROBOT_BASE = (0.0, -0.42, TABLE_TOP)


@dataclass(frozen=True)
class Placement:
    """An object on the table (or the human beside it): name, position x, y and yaw."""

    name: str
    x: float
    y: float
    yaw: float = 0.0


@dataclass(frozen=True)
class Context:
    """Context x of section 2.3: the task, the held object, its start and goal on the table,
    the other objects, the optional human, and a rigid ``offset`` of the whole scene.

    ``attributes`` overrides the catalog's attributes (name -> attribute names), e.g. with
    what the planner retrieved through RQL; features use :meth:`attrs`.
    """

    task_class: str
    held: str
    start: tuple[float, float]
    goal: tuple[float, float]
    objects: tuple[Placement, ...]
    human: Placement | None = None
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    seed: int = 0
    attributes: tuple[tuple[str, tuple[str, ...]], ...] | None = None

    def __post_init__(self) -> None:
        """Refuse a context the world cannot build, naming the field."""
        if self.task_class not in TASKS:
            raise ValueError(f"context.task_class: unknown '{self.task_class}'; use one of "
                             f"{list(TASK_CLASSES)}")
        for where, name in [("held", self.held)] + [
                (f"objects[{i}]", p.name) for i, p in enumerate(self.objects)]:
            if name not in CATALOG:
                raise ValueError(f"context.{where}: unknown object '{name}'; known: "
                                 f"{sorted(CATALOG)}")
        if self.human is not None and self.human.name != HUMAN.name:
            raise ValueError(f"context.human: must be named '{HUMAN.name}', got "
                             f"'{self.human.name}'")
        for where, xy in (("start", self.start), ("goal", self.goal)):
            if len(xy) != 2 or not all(abs(float(v)) <= 1.0 for v in xy):
                raise ValueError(f"context.{where}: expected (x, y) on the table within 1 m "
                                 f"of its centre, got {xy}")

    def attrs(self, name: str) -> frozenset[str]:
        """Attributes of object ``name`` in this context (override, else the catalog's)."""
        if self.attributes is not None:
            return frozenset(dict(self.attributes).get(name, ()))
        spec = HUMAN if name == HUMAN.name else CATALOG[name]
        return spec.attributes

    def names(self) -> list[str]:
        """Every object in the scene: the held one first, then the others, then the human."""
        out = [self.held, *(p.name for p in self.objects)]
        return out + ([self.human.name] if self.human else [])

    def with_attributes(self, attributes: Mapping[str, frozenset[str] | set[str] | list[str]]
                        ) -> Context:
        """The same scene with attributes from another source (objects missing: none)."""
        for name, attrs in attributes.items():
            bad = set(attrs) - set(ATTRIBUTES)
            if bad:
                raise ValueError(f"object '{name}': unknown attribute(s) {sorted(bad)}; "
                                 f"known: {list(ATTRIBUTES)}")
        pairs = tuple((n, tuple(sorted(attributes.get(n, ())))) for n in self.names())
        return replace(self, attributes=pairs)

    def translated(self, dx: float, dy: float, dz: float) -> Context:
        """The same context with the whole scene (arm, table, objects, human) moved rigidly."""
        ox, oy, oz = self.offset
        return replace(self, offset=(ox + dx, oy + dy, oz + dz))

    @property
    def task(self) -> str:
        return TASKS[self.task_class].description

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (``Context.from_dict`` reads it back)."""
        return {"task_class": self.task_class, "held": self.held, "start": list(self.start),
                "goal": list(self.goal), "seed": self.seed, "offset": list(self.offset),
                "objects": [[p.name, p.x, p.y, p.yaw] for p in self.objects],
                "human": [self.human.name, self.human.x, self.human.y, self.human.yaw]
                if self.human else None,
                "attributes": {n: list(a) for n, a in self.attributes}
                if self.attributes is not None else None}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Context:
        """Read :meth:`to_dict`'s form back; a missing field is named in the error."""
        missing = [k for k in ("task_class", "held", "start", "goal", "objects") if k not in d]
        if missing:
            raise ValueError(f"context: missing field(s) {missing}")
        ctx = cls(task_class=d["task_class"], held=d["held"], start=tuple(d["start"]),
                  goal=tuple(d["goal"]), seed=int(d.get("seed", 0)),
                  offset=tuple(d.get("offset", (0.0, 0.0, 0.0))),
                  objects=tuple(Placement(*p) for p in d["objects"]),
                  human=Placement(*d["human"]) if d.get("human") else None)
        if d.get("attributes") is not None:
            ctx = ctx.with_attributes(d["attributes"])
        return ctx


def make_context(task_class: str, seed: int, *, held: str | None = None,
                 n_objects: int = 4, human: bool | None = None) -> Context:
    """Draw a context of ``task_class`` (Table 2.1: manipulation, environment, human).

    Deterministic: the same arguments give the same context. ``held`` picks the moved object
    (default: drawn from the task's list); ``human`` forces the human in or out.

    >>> make_context("human", 3).human is not None
    True
    """
    if task_class not in TASKS:
        raise ValueError(f"unknown task class '{task_class}'; use one of {list(TASK_CLASSES)}")
    if held is not None and held not in CATALOG:
        raise ValueError(f"unknown object '{held}'; known: {sorted(CATALOG)}")
    if not 0 <= n_objects <= 6:
        raise ValueError(f"n_objects must be in 0..6, got {n_objects}")
    task = TASKS[task_class]
    rng = np.random.default_rng([seed, TASK_CLASSES.index(task_class)])
    if held is None:
        held = str(task.held[rng.integers(len(task.held))])
    start = (float(rng.uniform(-0.42, -0.32)), float(rng.uniform(-0.05, 0.12)))
    goal = (float(rng.uniform(0.32, 0.42)), float(rng.uniform(-0.05, 0.12)))
    pool = [n for n in task.environment if n != held]
    names = [str(n) for n in rng.permutation(pool)[:n_objects]]
    placed: list[Placement] = []
    reach = CATALOG[held].footprint + 0.06  # the arm above the held object needs room too
    taken = [(start, reach), (goal, reach)]
    for name in names:
        radius = CATALOG[name].footprint
        for _ in range(500):
            xy = (float(rng.uniform(-0.25, 0.25)), float(rng.uniform(-0.08, 0.33)))
            if all(math.dist(xy, c) > r + radius + 0.02 for c, r in taken):
                break
        else:
            continue  # no room left on the table for this one
        taken.append((xy, radius))
        placed.append(Placement(name, xy[0], xy[1], float(rng.uniform(-math.pi, math.pi))))
    with_human = task.human if human is None else human
    person = Placement(HUMAN.name, float(rng.uniform(-0.25, 0.25)), TABLE_HALF[1] + 0.3) \
        if with_human else None
    return Context(task_class=task_class, held=held, start=start, goal=goal,
                   objects=tuple(placed), human=person, seed=seed)
