"""Trajectory features phi(x, y) of dissertation section 2.5, from pybullet geometry.

``features(context, trajectory)`` returns one float64 vector of ``DIM = 219`` numbers:

- ``[0:144]`` phi_O, eq. 2.3, shape (6, 6, 4) in C order: ``phi_O[p, q]`` sums, over the
  (waypoint y_j, environment object o_k) edges, ``l_k^p l^q phi_oo(y_j, o_k)``; ``p`` an
  attribute of o_k, ``q`` one of the held object o (ATTRIBUTES order), ``phi_oo = (dx, dy,
  dz, below)``: the minimum distance between o and o_k (pybullet closest points) projected
  on x, y, z (absolute values) and 1 if o_k lies vertically below o. An edge exists when
  that distance is under ``EDGE_DISTANCE`` or o_k is below o. The human counts as an object.
- ``[144:219]`` phi_E (75) = robot (27) + object (28) + object-environment (20), each over
  the three thirds of the trajectory (t1, t2, t3), as section 2.5.2 lists them.

``FEATURE_NAMES`` names every dimension (``split`` cuts a vector into phi_O and phi_E, the
shapes of the published TPP arrays ``w_O`` and ``w_E``, docs/learners.md). Everything is
relative (to the shoulder, between bodies, spectra without their mean), so moving the whole
scene rigidly changes nothing.
"""

from __future__ import annotations

import numpy as np
import pybullet as pb

from planners.manipulation.catalog import ATTRIBUTES, attribute_vector
from planners.manipulation.context import Context
from planners.manipulation.world import ELBOW_LINK, SHOULDER_LINK, WRIST_LINK, World, world_for

M = len(ATTRIBUTES)
PHI_OO = ("dx", "dy", "dz", "below")
#: An object is connected to a waypoint when closer than this (m), section 2.5.1.
EDGE_DISTANCE = 0.15
#: Distances are looked up (and capped) within this range (m).
RANGE = 1.0
PHI_O_DIM = M * M * len(PHI_OO)
PHI_E_DIM = 75
DIM = PHI_O_DIM + PHI_E_DIM
THIRDS = ("t1", "t2", "t3")


def _names() -> list[str]:
    names = [f"O[{p},{q}].{k}" for p in ATTRIBUTES for q in ATTRIBUTES for k in PHI_OO]
    for t in THIRDS:
        names += [f"E.robot.{t}.wrist_{c}_{m}" for m in ("max", "min") for c in "rθz"]
        names += [f"E.robot.{t}.elbow_z_at_wrist_{c}_max" for c in "rθz"]
    for t in THIRDS:
        names.append(f"E.object.{t}.cos_max_deviation")
        names += [f"E.object.{t}.psd_{s}_{b}" for s in ("x", "y", "z", "deviation")
                  for b in ("low", "high")]
    names.append("E.object.cos_max_deviation")
    for t in THIRDS:
        names += [f"E.env.{t}.min_{d}" for d in ("vertical_below", "horizontal", "table",
                                                  "goal")]
    names += ["E.env.mean_horizontal", "E.env.mean_vertical_below"]
    names += [f"E.env.vertical_spectrogram.{t}_{b}" for t in THIRDS for b in ("low", "high")]
    return names


#: Name of every dimension of :func:`features`, e.g. ``O[sharp,fragile].dz``,
#: ``E.robot.t2.wrist_r_max``, ``E.object.t1.psd_z_high``, ``E.env.t3.min_goal``.
FEATURE_NAMES: tuple[str, ...] = tuple(_names())
assert len(FEATURE_NAMES) == DIM


def split(phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(phi_O of shape (6, 6, 4), phi_E of shape (75,)) of a feature vector."""
    return phi[:PHI_O_DIM].reshape(M, M, len(PHI_OO)), phi[PHI_O_DIM:]


def z_axis(orn: tuple[float, ...]) -> np.ndarray:
    m = pb.getMatrixFromQuaternion(orn)
    return np.array([m[2], m[5], m[8]])


def _band_powers(signal: np.ndarray) -> tuple[float, float]:
    """Average power spectral density of a short signal in its low and high halves
    (Hann window, mean removed, DC left out): one column of a spectrogram."""
    x = (signal - signal.mean()) * np.hanning(len(signal))
    psd = np.abs(np.fft.rfft(x)) ** 2 / len(signal)
    bins = psd[1:]
    half = max(1, len(bins) // 2)
    return float(bins[:half].mean()), float(bins[half:].mean() if len(bins) > half else 0.0)


def _thirds(n: int) -> list[slice]:
    cuts = np.linspace(0, n, 4).round().astype(int)
    return [slice(int(cuts[i]), int(cuts[i + 1])) for i in range(3)]


def _cyl(v: np.ndarray) -> np.ndarray:
    """(r, θ, z) of vectors relative to the shoulder."""
    return np.stack([np.hypot(v[:, 0], v[:, 1]), np.arctan2(v[:, 1], v[:, 0]), v[:, 2]], 1)


def _trace(world: World, context: Context, joints: np.ndarray) -> dict[str, np.ndarray]:
    """Per-waypoint geometry: arm points, the held object's pose and its distances."""
    env = [(n, world.bodies[n]) for n in context.names()[1:]]
    n = len(joints)
    out = {k: np.zeros((n, 3)) for k in ("shoulder", "elbow", "wrist", "pos", "zaxis")}
    out["obj_vec"] = np.zeros((n, len(env), 3))
    out["obj_dist"] = np.full((n, len(env)), np.inf)
    out["below"] = np.zeros((n, len(env)))
    for key in ("surface_below", "horizontal", "table"):
        out[key] = np.zeros(n)
    tops = [(world.aabb(b)) for _, b in env]
    table_lo, table_hi = world.aabb(world.table)
    floor = world.offset[2]
    for j, q in enumerate(joints):
        world.set_config(q)
        out["shoulder"][j], out["elbow"][j], out["wrist"][j] = world.link_positions(
            [SHOULDER_LINK, ELBOW_LINK, WRIST_LINK])
        pose = world.held_pose()
        out["pos"][j] = pose.pos
        out["zaxis"][j] = z_axis(pose.orn)
        lo, _ = world.aabb(world.held)
        c = np.array(pose.pos)
        surface = floor
        horizontal = RANGE
        for k, (_, body) in enumerate(env):
            hit = world.closest(world.held, body, RANGE)
            if hit is not None:
                out["obj_dist"][j, k] = max(hit[0], 0.0)
                out["obj_vec"][j, k] = np.abs(hit[1])
                horizontal = min(horizontal, float(np.hypot(*hit[1][:2])))
            blo, bhi = tops[k]
            if blo[0] <= c[0] <= bhi[0] and blo[1] <= c[1] <= bhi[1] and bhi[2] <= lo[2] + 1e-3:
                out["below"][j, k] = 1.0
                surface = max(surface, bhi[2])
        if table_lo[0] <= c[0] <= table_hi[0] and table_lo[1] <= c[1] <= table_hi[1] \
                and table_hi[2] <= lo[2] + 1e-3:
            surface = max(surface, table_hi[2])
        out["surface_below"][j] = lo[2] - surface
        out["horizontal"][j] = horizontal
        hit = world.closest(world.held, world.table, 2 * RANGE)
        out["table"][j] = max(hit[0], 0.0) if hit is not None else 2 * RANGE
    return out


def _phi_o(context: Context, tr: dict[str, np.ndarray]) -> np.ndarray:
    l_o = np.array(attribute_vector(context.attrs(context.held)), dtype=float)
    phi = np.zeros((M, M, len(PHI_OO)))
    for k, name in enumerate(context.names()[1:]):
        l_k = np.array(attribute_vector(context.attrs(name)), dtype=float)
        if not l_k.any() or not l_o.any():
            continue
        edges = (tr["obj_dist"][:, k] < EDGE_DISTANCE) | (tr["below"][:, k] > 0)
        if not edges.any():
            continue
        phi_oo = np.concatenate([tr["obj_vec"][edges, k], tr["below"][edges, k, None]], 1)
        phi += np.einsum("p,q,f->pqf", l_k, l_o, phi_oo.sum(0))
    return phi


def _phi_e(world: World, tr: dict[str, np.ndarray]) -> np.ndarray:
    parts = _thirds(len(tr["pos"]))
    wrist = _cyl(tr["wrist"] - tr["shoulder"])
    elbow = _cyl(tr["elbow"] - tr["shoulder"])
    robot: list[float] = []
    for s in parts:
        w = wrist[s]
        robot += [*w.max(0), *w.min(0)]
        robot += [float(elbow[s][int(np.argmax(w[:, c])), 2]) for c in range(3)]
    cos_dev = np.clip(tr["zaxis"] @ tr["zaxis"][-1], -1.0, 1.0)
    deviation = np.arccos(cos_dev)
    obj: list[float] = []
    for s in parts:
        obj.append(float(cos_dev[s].min()))
        for sig in (*tr["pos"][s].T, deviation[s]):
            obj += _band_powers(sig)
    obj.append(float(cos_dev.min()))
    goal = np.linalg.norm(tr["pos"] - np.array(world.goal_obj.pos), axis=1)
    env: list[float] = []
    for s in parts:
        env += [float(tr["surface_below"][s].min()), float(tr["horizontal"][s].min()),
                float(tr["table"][s].min()), float(goal[s].min())]
    env += [float(tr["horizontal"].mean()), float(tr["surface_below"].mean())]
    for s in parts:
        env += _band_powers(tr["surface_below"][s])
    return np.array(robot + obj + env)


def features(context: Context, trajectory: np.ndarray) -> np.ndarray:
    """phi(x, y) of section 2.5 for a trajectory (waypoints x 7 joint angles) in ``context``.

    Layout: :data:`FEATURE_NAMES` (phi_O then phi_E, see the module docstring). Attributes come
    from ``context.attrs`` (the catalog, or what the planner retrieved). Cost: one pybullet
    pass over the waypoints (~1 ms per 30-waypoint trajectory on a few objects).

    >>> from planners.manipulation import make_context, sample_candidates, world_for
    >>> ctx = make_context("manipulation", 0)
    >>> y = sample_candidates(world_for(ctx), 1)[0].joints
    >>> features(ctx, y).shape
    (219,)
    """
    joints = np.asarray(trajectory, dtype=float)
    if joints.ndim != 2 or joints.shape[1] != 7 or len(joints) < 6:
        raise ValueError(f"trajectory must be an array of at least 6 waypoints x 7 joint "
                         f"angles, got shape {joints.shape}")
    world = world_for(context)
    tr = _trace(world, context, joints)
    return np.concatenate([_phi_o(context, tr).reshape(-1), _phi_e(world, tr)])
