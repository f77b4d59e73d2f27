"""Contexts and candidate trajectories with the features of section 2.5.

A ``Context`` is one task: the manipulated object (its binary attributes), the environment,
and ``n`` candidate trajectories with ``phi_O`` (eq. 2.3, shape ``(n, M, M, 4)``) and
``phi_E`` (shape ``(n, 75)``: arm 27, object 28, object-environment 20), plus what the
baselines need (path length; a few named features for the Manual planner).

``SyntheticWorld`` generates contexts with exactly these dimensions from latent properties
of each trajectory (lift height, tilt, oscillation, arm contortion, clearance to each
environment object, passing over an object), so experiments run before (and independently
of) the pybullet world of ``planners.manipulation``. The generator is deterministic under a
seed; the candidates of one context are diverse by construction (latents drawn apart).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "ATTRIBUTES", "BLOCKS", "CONCEPTS", "FEATURE_LAYOUT", "N_E", "N_O", "Context",
    "ObjectSpec", "SyntheticWorld", "TASK_CLASSES", "attribute_mask", "pooled",
]

ATTRIBUTES: tuple[str, ...] = ("heavy", "fragile", "sharp", "hot", "liquid", "electronic")
"""The M binary attributes of section 2.5.1, in the order of phi_O's axes."""

BASE = "any_object"
CONCEPTS: tuple[str, ...] = (BASE, *ATTRIBUTES)
"""The rows of a per-attribute model: the shared part, then one row per attribute."""

M = len(ATTRIBUTES)
N_O = M * M * 4
N_E = 75
BLOCKS: tuple[tuple[str, int], ...] = (("robot", 27), ("object", 28), ("object_env", 20))
TASK_CLASSES: tuple[str, ...] = ("manipulation", "environment", "human")

FEATURE_LAYOUT: dict[str, Any] = {
    "attributes": list(ATTRIBUTES),
    "phi_O": {"shape": [M, M, 4], "axes": ["env_attribute", "object_attribute", "phi_oo"],
              "phi_oo": ["dx", "dy", "dz", "below"]},
    "phi_E": {"dim": N_E, "blocks": [list(b) for b in BLOCKS]},
}
"""The layout published with the weights (docs/learners.md): planners check it."""

# Indices inside phi_E used by the Manual baseline and the simulated users' structure.
OBJ0, ENV0 = 27, 55
UPRIGHT = [OBJ0 + 9 * part for part in range(3)]           # cos of max deviation, per third
OSC_HIGH = [OBJ0 + 9 * part + 1 + 2 * k + 1 for part in range(3) for k in range(4)]
LIFT = [ENV0 + 4 * part for part in range(3)]              # min vertical distance below
CLEAR = [ENV0 + 4 * part + 1 for part in range(3)]         # min horizontal clearance


@dataclass(frozen=True)
class ObjectSpec:
    """A catalog object: a name (as in the manipulation world) and its attributes."""

    name: str
    attributes: tuple[str, ...]


def attribute_mask(attributes: tuple[str, ...] | list[str]) -> np.ndarray:
    """Indicator over CONCEPTS: the shared row plus one row per attribute the object has."""
    unknown = [a for a in attributes if a not in ATTRIBUTES]
    if unknown:
        raise ValueError(f"unknown attribute(s) {unknown}: known are {', '.join(ATTRIBUTES)}")
    return np.array([1.0] + [1.0 if a in attributes else 0.0 for a in ATTRIBUTES])


@dataclass(frozen=True)
class Context:
    """One task x with its candidates y_1..y_n (features only: what a learner sees)."""

    key: str
    task_class: str
    obj: ObjectSpec
    environment: str
    phi_O: np.ndarray      # (n, M, M, 4)
    phi_E: np.ndarray      # (n, 75)
    length: np.ndarray     # (n,) path length, for the Geometric baseline
    #: ``correct(top, target, step)``: the features of real corrections of candidate
    #: ``top`` (one waypoint moved ``step`` of the way towards candidate ``target``'s, in
    #: joint space, re-checked and re-featurized in pybullet); None where the world has no
    #: trajectories to edit (the synthetic one: the correction is made in feature space).
    correct: Callable[[int, int, float], list[np.ndarray]] | None = field(
        default=None, compare=False, repr=False)

    @property
    def n(self) -> int:
        return int(self.phi_E.shape[0])

    @property
    def phi(self) -> np.ndarray:
        """(n, 219): phi_O flattened (p, q, k order) then phi_E."""
        return np.concatenate([self.phi_O.reshape(self.n, -1), self.phi_E], axis=1)

    @property
    def mask(self) -> np.ndarray:
        return attribute_mask(self.obj.attributes)

    def expanded(self) -> np.ndarray:
        """(n, 7 * 219): the per-attribute feature map, ``outer(mask, phi)`` per candidate;
        a linear model on it scores ``sum over a of w_a . phi``."""
        return (self.mask[None, :, None] * self.phi[:, None, :]).reshape(self.n, -1)


def pooled(contexts: list[Context],
           correct: Callable[[int, int, float], list[np.ndarray]] | None = None) -> Context:
    """One task's labelled pool: the candidates of several samples of the same task (class,
    object, environment) as one context, ranked again at every iteration.

    Why: Table 2.1 was measured on datasets of expert-labelled trajectories (1300 for 16
    grocery tasks, 2100 for 35 household ones: 60-80 per task), so its 20 feedbacks on a
    task re-rank that task's labelled set; they are not fresh samples (section 2.6.1).
    ``correct`` edits the samples' candidates (indices into the concatenated samples), if
    the world can. A pool holds each trajectory once: of candidates with identical features
    (the sampler returns the free straight path several times) the first is kept, as a
    labelled dataset of "diverse" trajectories (section 2.5.3) would; ``correct`` is called
    with the kept candidates' original indices.
    """
    if not contexts:
        raise ValueError("a pool needs at least one context of the task")
    first = contexts[0]
    for c in contexts[1:]:
        if (c.task_class, c.obj, c.environment) != (first.task_class, first.obj,
                                                    first.environment):
            raise ValueError(f"cannot pool {c.key} with {first.key}: a pool holds samples of "
                             "one task (the same class, object and environment)")
    phi_o = np.concatenate([c.phi_O for c in contexts])
    phi_e = np.concatenate([c.phi_E for c in contexts])
    length = np.concatenate([c.length for c in contexts])
    flat = np.ascontiguousarray(np.concatenate([phi_o.reshape(len(phi_o), -1), phi_e], axis=1))
    seen: set[bytes] = set()
    keep = []
    for i, row in enumerate(flat):
        if row.tobytes() not in seen:
            seen.add(row.tobytes())
            keep.append(i)
    kept = np.asarray(keep)
    edit = None
    if correct is not None:
        def edit(top: int, target: int, step: float) -> list[np.ndarray]:
            return correct(int(kept[top]), int(kept[target]), step)
    return Context(f"{first.key}+pool{len(contexts)}", first.task_class, first.obj,
                   first.environment, phi_o[kept], phi_e[kept], length[kept], correct=edit)


OBJECTS: dict[str, tuple[ObjectSpec, ...]] = {
    "manipulation": (ObjectSpec("mug", ("liquid",)), ObjectSpec("bottle", ("liquid",)),
                     ObjectSpec("vase", ("fragile", "liquid")),
                     ObjectSpec("tomato", ("fragile",)), ObjectSpec("cereal_box", ())),
    "environment": (ObjectSpec("egg", ("fragile",)), ObjectSpec("box", ("heavy",)),
                    ObjectSpec("water_glass", ("liquid", "fragile")),
                    ObjectSpec("pan", ("heavy", "hot")), ObjectSpec("tray", ("heavy",))),
    "human": (ObjectSpec("knife", ("sharp",)), ObjectSpec("coffee", ("hot", "liquid")),
              ObjectSpec("scissors", ("sharp",)), ObjectSpec("soup_bowl", ("hot", "liquid")),
              ObjectSpec("lego", ())),
}
ENV_OBJECTS: tuple[ObjectSpec, ...] = (
    ObjectSpec("laptop", ("electronic",)), ObjectSpec("glass_table", ("fragile",)),
    ObjectSpec("flower_vase", ("fragile", "liquid")), ObjectSpec("stove", ("hot", "heavy")),
    ObjectSpec("phone", ("electronic", "fragile")), ObjectSpec("book", ()),
    ObjectSpec("teddy", ()), ObjectSpec("soccer_ball", ()),
)
HUMAN = ObjectSpec("human", ("fragile", "hot"))  # soft and warm: what sharp / hot objects avoid


class SyntheticWorld:
    """Contexts for the three task classes of Table 2.1, deterministic under ``seed``.

    ``environments`` fixed layouts (which environment objects, where) are drawn once; a
    context combines a task class, an object of that class and an environment.
    """

    name = "synthetic"

    def __init__(self, seed: int = 0, *, n_candidates: int = 30, n_environments: int = 6
                 ) -> None:
        self.seed = seed
        self.n_candidates = n_candidates
        rng = np.random.default_rng(seed)
        self.environments: list[tuple[str, list[ObjectSpec], np.ndarray]] = []
        for e in range(n_environments):
            k = int(rng.integers(3, 6))
            picks = rng.choice(len(ENV_OBJECTS), size=k, replace=False)
            objs = [ENV_OBJECTS[i] for i in picks]
            self.environments.append((f"env{e}", objs, rng.uniform(0.2, 1.0, size=k)))
        self._arm = rng.normal(0.0, 1.0, size=(4, 27))  # arm-configuration directions

    def objects(self, task_class: str) -> tuple[ObjectSpec, ...]:
        if task_class not in OBJECTS:
            raise ValueError(f"unknown task class {task_class!r}: use one of "
                             f"{', '.join(TASK_CLASSES)}")
        return OBJECTS[task_class]

    def context(self, task_class: str, obj: ObjectSpec | str, env: int, sample: int
                ) -> Context:
        """The context (task class, object, environment ``env``) with candidates drawn by
        ``sample`` (another sample: another set of planner outputs for the same task)."""
        if isinstance(obj, str):
            by_name = {o.name: o for o in self.objects(task_class)}
            if obj not in by_name:
                raise ValueError(f"no object {obj!r} in task class {task_class!r}: "
                                 f"{', '.join(by_name)}")
            obj = by_name[obj]
        env_name, env_objs, env_scale = self.environments[env % len(self.environments)]
        env_objs = list(env_objs)
        env_scale = np.asarray(env_scale)
        if task_class == "human":
            env_objs = [*env_objs, HUMAN]
            env_scale = np.append(env_scale, 1.0)
        key = f"{task_class}/{obj.name}/{env_name}/{sample}"
        seed = [self.seed, TASK_CLASSES.index(task_class), env, sample,
                sum(map(ord, obj.name))]
        rng = np.random.default_rng(seed)
        phi_O, phi_E, length = self._candidates(rng, obj, env_objs, env_scale)
        return Context(key, task_class, obj, env_name, phi_O, phi_E, length)

    def pool(self, task_class: str, obj: ObjectSpec | str, env: int, samples: list[int]
             ) -> Context:
        """The task's labelled pool: the candidates of ``samples`` as one context
        (``pooled``; the synthetic world has no trajectories: corrections stay in feature
        space)."""
        return pooled([self.context(task_class, obj, env, s) for s in samples])

    def contexts(self, task_class: str, count: int, *, start: int = 0,
                 objects: list[str] | None = None, envs: list[int] | None = None
                 ) -> list[Context]:
        """``count`` contexts of a class, cycling through the allowed objects and
        environments (``start`` offsets the samples: disjoint streams)."""
        objs = [o for o in self.objects(task_class) if objects is None or o.name in objects]
        env_ids = envs if envs is not None else list(range(len(self.environments)))
        if not objs or not env_ids:
            raise ValueError(f"no objects / environments left for class {task_class!r}")
        out = []
        for i in range(start, start + count):
            out.append(self.context(task_class, objs[i % len(objs)],
                                    env_ids[(i // len(objs)) % len(env_ids)], i))
        return out

    # -- the generator ---------------------------------------------------------------------
    def _candidates(self, rng: np.random.Generator, obj: ObjectSpec, env_objs: list,
                    env_scale: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n, k = self.n_candidates, len(env_objs)
        lift = rng.uniform(0.05, 1.0, n)          # how high the object is carried
        tilt = rng.beta(1.2, 2.5, n)              # max deviation from upright (0..1)
        osc = rng.beta(1.5, 3.0, n)               # ups and downs / shaking
        contort = rng.uniform(0.0, 1.0, n)        # unusual arm configurations
        detour = rng.uniform(0.0, 1.0, n)         # how far the path swings out
        clearance = rng.uniform(0.0, 1.0, (n, k)) * (0.4 + detour[:, None])
        over = rng.uniform(0, 1, (n, k)) < (0.25 * env_scale)[None, :]  # passes over o_k
        length = 1.0 + 0.8 * detour + 0.5 * lift + 0.3 * osc + rng.normal(0, 0.05, n)

        # phi_O: edges (y_j, o_k) for the 3 thirds of the path with clearance < 0.45 or below.
        l_obj = attribute_mask(obj.attributes)[1:]
        phi_O = np.zeros((n, M, M, 4))
        for kk, env in enumerate(env_objs):
            l_env = attribute_mask(env.attributes)[1:]
            pair = np.outer(l_env, l_obj)                           # (M, M)
            if not pair.any():
                continue
            for _part in range(3):
                d = np.clip(clearance[:, kk] + rng.normal(0, 0.08, n), 0.0, None)
                below = over[:, kk] & (rng.uniform(0, 1, n) < 0.7)
                edge = (d < 0.45) | below
                direction = np.abs(rng.normal(0, 1, (n, 3)))
                direction /= np.linalg.norm(direction, axis=1, keepdims=True)
                dist = d[:, None] * direction
                oo = np.concatenate([dist, below[:, None].astype(float)], axis=1) * edge[:, None]
                phi_O += pair[None, :, :, None] * oo[:, None, None, :]

        # phi_E, block by block (thirds of the trajectory: start, middle, placing).
        prof = np.array([0.6, 1.0, 0.4])
        noise = lambda *s: rng.normal(0, 0.05, s)  # noqa: E731
        robot = np.concatenate(
            [0.5 + 0.3 * np.outer(contort * (1 + 0.3 * p), self._arm[p % 4][:9] / 3)
             + 0.2 * np.outer(lift * prof[p], self._arm[3][:9] / 3) + noise(n, 9)
             for p in range(3)], axis=1)
        obj_parts = []
        for p in range(3):
            dev = tilt * prof[p] * (0.7 + 0.3 * rng.uniform(0, 1, n))
            low = 0.3 * osc[:, None] * rng.uniform(0.5, 1.0, (n, 4))
            high = 0.6 * osc[:, None] ** 2 * rng.uniform(0.5, 1.0, (n, 4))
            spec = np.stack([low, high], axis=2).reshape(n, 8)
            obj_parts.append(np.concatenate([np.cos(dev * np.pi / 2)[:, None], spec], axis=1))
        obj_block = np.concatenate([*obj_parts, (tilt + noise(n))[:, None]], axis=1)
        env_parts = []
        for p in range(3):
            vert = lift * prof[p] + noise(n)
            horiz = clearance.min(axis=1) + noise(n) if k else 0.5 + noise(n)
            table = 0.8 * lift * prof[p] + 0.1 + noise(n)
            goal = (1.0 - p / 2.5) * (0.5 + 0.5 * detour) + noise(n)
            env_parts.append(np.stack([vert, horiz, table, goal], axis=1))
        avg = np.stack([lift * prof.mean() + noise(n), clearance.mean(axis=1) + noise(n)], axis=1)
        grid = np.outer(osc * lift, np.linspace(0.2, 1.0, 6)) + noise(n, 6)
        env_block = np.concatenate([*env_parts, avg, grid], axis=1)
        phi_E = np.concatenate([robot, obj_block, env_block], axis=1)
        assert phi_E.shape == (n, N_E)
        return phi_O, phi_E, length
