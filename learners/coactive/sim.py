"""Contexts from the pybullet manipulation world (``planners.manipulation``) for the learners.

The same interface as ``SyntheticWorld`` (task classes, objects, environments, contexts
with phi_O / phi_E / path length), but the candidates are OMPL trajectories of the Kuka arm
and the features are section 2.5's computed from pybullet geometry by
``planners.manipulation.features`` — the features the planner scores with, so weights
learned here are the ones its ranking needs. Learners may import the simulation; planners
never import learners.

Sampling costs about half a second per context, so contexts can be cached as npz files
(``cache_dir``); a cached context is the same arrays the sampler gave (deterministic seeds).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from learners.coactive.world import ATTRIBUTES, Context, ObjectSpec, pooled
from learners.publish import load_npz, npz_bytes

__all__ = ["ManipulationWorld"]

#: Waypoints a simulated user tries to move in one correction (the one perceived best is
#: given as feedback).
CORRECTION_TRIES = 3


class ManipulationWorld:
    """Contexts of Table 2.1's classes in the pybullet world; ``env`` picks the layout seed
    of the other objects (and the human), ``sample`` the sampler's seed."""

    name = "planners.manipulation"

    def __init__(self, seed: int = 0, *, n_candidates: int = 20, n_environments: int = 6,
                 cache_dir: Path | None = None) -> None:
        from planners.manipulation import TASKS

        self.seed = seed
        self.n_candidates = n_candidates
        self.cache_dir = Path(cache_dir) if cache_dir is not None else None
        self._tasks = TASKS
        self.environments = [(f"layout{seed}-{e}", [], None) for e in range(n_environments)]

    def objects(self, task_class: str) -> tuple[ObjectSpec, ...]:
        from planners.manipulation import CATALOG

        if task_class not in self._tasks:
            raise ValueError(f"unknown task class {task_class!r}: use one of "
                             f"{', '.join(self._tasks)}")
        return tuple(ObjectSpec(n, tuple(a for a in ATTRIBUTES if a in CATALOG[n].attributes))
                     for n in self._tasks[task_class].held)

    def context(self, task_class: str, obj: ObjectSpec | str, env: int, sample: int
                ) -> Context:
        name = obj if isinstance(obj, str) else obj.name
        by_name = {o.name: o for o in self.objects(task_class)}
        if name not in by_name:
            raise ValueError(f"no object {name!r} in task class {task_class!r}: "
                             f"{', '.join(by_name)}")
        env_name = self.environments[env % len(self.environments)][0]
        key = f"{task_class}/{name}/{env_name}/{sample}"
        arrays = self._load(key)
        if arrays is None:
            arrays = self._sample(task_class, name, env, sample)
            self._store(key, arrays)
        phi = arrays["phi"]
        return Context(key, task_class, by_name[name], env_name,
                       phi[:, :144].reshape(-1, 6, 6, 4).copy(), phi[:, 144:].copy(),
                       arrays["length"],
                       correct=self._corrector(task_class, name, env,
                                               [(key, sample, arrays)]))

    def pool(self, task_class: str, obj: ObjectSpec | str, env: int, samples: list[int]
             ) -> Context:
        """The task's labelled pool (``world.pooled``): the OMPL candidates of ``samples``
        (one scene: the layout depends on ``env`` only) as one context; a correction may
        move the top towards a candidate of another sample."""
        parts = [self.context(task_class, obj, env, s) for s in samples]
        name = parts[0].obj.name
        arrays = [(c.key, s, {"phi": c.phi, "length": c.length, **self._joints(c.key)})
                  for c, s in zip(parts, samples, strict=True)]
        return pooled(parts, correct=self._corrector(task_class, name, env, arrays))

    def contexts(self, task_class: str, count: int, *, start: int = 0,
                 objects: list[str] | None = None, envs: list[int] | None = None
                 ) -> list[Context]:
        objs = [o for o in self.objects(task_class) if objects is None or o.name in objects]
        env_ids = envs if envs is not None else list(range(len(self.environments)))
        if not objs or not env_ids:
            raise ValueError(f"no objects / environments left for class {task_class!r}")
        return [self.context(task_class, objs[i % len(objs)],
                             env_ids[(i // len(objs)) % len(env_ids)], i)
                for i in range(start, start + count)]

    # -- sampling and the cache ------------------------------------------------------------
    def _sample(self, task_class: str, held: str, env: int, sample: int
                ) -> dict[str, np.ndarray]:
        from planners.manipulation import (
            PlanningError,
            features,
            make_context,
            sample_candidates,
            world_for,
        )

        last: Exception | None = None
        for attempt in range(20):  # a layout whose start or goal collides: the next seed
            ctx = make_context(task_class, 1000 * self.seed + 37 * env + attempt, held=held)
            try:
                cands = sample_candidates(world_for(ctx), self.n_candidates, seed=sample)
            except PlanningError as exc:
                last = exc
                continue
            phi = np.array([features(ctx, c.joints) for c in cands])
            length = np.array([float(np.linalg.norm(np.diff(c.joints, axis=0), axis=1).sum())
                               for c in cands])
            return {"phi": phi, "length": length, "joints": np.array([c.joints for c in cands]),
                    "context_seed": np.array([ctx.seed])}
        raise ValueError(f"no plannable layout for {held} ({task_class}, env {env}): {last}")

    # -- waypoint corrections (zero-G) on the real trajectories --------------------------
    def _joints(self, key: str) -> dict[str, np.ndarray]:
        """The cached trajectories of a context (empty if it was cached without them)."""
        arrays = self._load(key) or {}
        return {k: arrays[k] for k in ("joints", "context_seed") if k in arrays}

    def _corrector(self, task_class: str, held: str, env: int,
                   parts: list[tuple[str, int, dict[str, np.ndarray]]]
                   ) -> Callable[[int, int, float], list[np.ndarray]]:
        """``correct(top, target, step)`` for one context or a pool of samples of one task
        (``parts``: key, sample, arrays; candidate indices run over the parts in order): up
        to ``CORRECTION_TRIES`` edits of candidate ``top``, each moving one of the waypoints
        where it differs most from ``target`` (joint space) ``step`` of the way there (half
        that if the arm would collide), checked in pybullet and featurized; the edits that
        are valid."""
        state: dict[str, np.ndarray] = {}

        def load() -> None:
            joints, seeds = [], set()
            for key, sample, arrays in parts:
                full = arrays if "joints" in arrays else self._resample(
                    key, task_class, held, env, sample)
                if not np.allclose(full["phi"], arrays["phi"]):
                    raise ValueError(f"cached context {key} no longer matches what the "
                                     f"sampler plans; delete the cache {self.cache_dir}")
                joints.append(full["joints"])
                seeds.add(int(full["context_seed"][0]))
            if len(seeds) != 1:
                raise ValueError(f"the samples {[p[0] for p in parts]} were planned in "
                                 f"different scenes (layout seeds {sorted(seeds)}): they "
                                 "cannot be pooled for corrections")
            state.update(joints=np.concatenate(joints), seed=np.array([seeds.pop()]))

        def correct(top: int, target: int, step: float) -> list[np.ndarray]:
            from planners.manipulation import features, make_context, world_for
            from planners.manipulation.correction import CorrectionError, correct_waypoint

            if "joints" not in state:
                load()
            pctx = make_context(task_class, int(state["seed"][0]), held=held)
            world = world_for(pctx)
            a, b = state["joints"][top], state["joints"][target]
            gap = np.linalg.norm(b - a, axis=1)
            gap[:2] = gap[-2:] = -1.0  # the grasp and the placing stay
            out: list[np.ndarray] = []
            for k in np.argsort(-gap)[:CORRECTION_TRIES]:
                if gap[k] <= 1e-6:
                    break
                for frac in (step, step / 2):
                    try:
                        edited = correct_waypoint(world, a, int(k), a[k] + frac * (b[k] - a[k]))
                    except CorrectionError:
                        continue
                    out.append(features(pctx, edited))
                    break
            return out

        return correct

    def _resample(self, key: str, task_class: str, held: str, env: int, sample: int
                  ) -> dict[str, np.ndarray]:
        """A context cached before trajectories were kept: sample it again (deterministic:
        the same features) and keep the joints too."""
        arrays = self._sample(task_class, held, env, sample)
        self._store(key, arrays)
        return arrays

    def _path(self, key: str) -> Path | None:
        if self.cache_dir is None:
            return None
        return self.cache_dir / (key.replace("/", "__") + f"__n{self.n_candidates}.npz")

    def _load(self, key: str) -> dict[str, np.ndarray] | None:
        path = self._path(key)
        if path is None or not path.exists():
            return None
        return load_npz(path.read_bytes())

    def _store(self, key: str, arrays: dict[str, np.ndarray]) -> None:
        path = self._path(key)
        if path is None:
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".part")
        tmp.write_bytes(npz_bytes(arrays))
        tmp.replace(path)
