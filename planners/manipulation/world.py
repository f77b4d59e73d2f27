"""The pybullet (DIRECT) scene of a context: a Kuka iiwa 7-DoF arm on a table, the objects,
the human, and the held object rigidly attached to the end effector.

One :class:`World` owns one physics client; everything here is kinematic (joint states are
set, never simulated), so collision checks and features are exact and deterministic.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, replace

import numpy as np
import pybullet as pb
import pybullet_data  # ships inside the pybullet wheel (no separate package)

from planners.manipulation.catalog import CATALOG, HUMAN, ObjectSpec
from planners.manipulation.context import ROBOT_BASE, TABLE_TOP, Context

ARM_URDF = "kuka_iiwa/model.urdf"
DOF = 7
EE_LINK = 6
#: The flange (last link) reaches this far below the end-effector frame when pointing down.
FLANGE = 0.052
#: Links whose positions define the arm features of section 2.5.2.
SHOULDER_LINK, ELBOW_LINK, WRIST_LINK = 1, 3, 5
#: Distance under which two bodies count as colliding (m).
COLLISION_MARGIN = 0.004
#: Height of the held object's bottom above the table at start and goal (m).
CLEARANCE = 0.02
#: The end effector points down while grasping from above.
EE_DOWN = (0.0, math.pi, 0.0)
_REST = [0.0, 0.6, 0.0, -1.3, 0.0, 1.2, 0.0]
_JOINTS = list(range(DOF))
#: Arm link pairs checked for self-collision: every pair that no joint connects (base -1 and
#: links 0-6; a link touches its neighbours at the joint by construction).
SELF_PAIRS: tuple[tuple[int, int], ...] = tuple(
    (a, b) for a in range(-1, DOF) for b in range(a + 2, DOF))
#: Arm links the held object may touch: the wrist (5) and the flange (6) hold it.
HOLDING_LINKS = (5, 6)


@dataclass(frozen=True)
class Pose:
    """A position and an xyzw quaternion, as pybullet returns them."""

    pos: tuple[float, float, float]
    orn: tuple[float, float, float, float]


class World:
    """The scene of ``context`` in its own pybullet DIRECT client (close it, or use ``with``)."""

    def __init__(self, context: Context) -> None:
        self.context = context
        self.cid = pb.connect(pb.DIRECT)
        try:
            self._build()
        except Exception:
            pb.disconnect(self.cid)
            raise

    # -- construction ---------------------------------------------------------------------
    def _build(self) -> None:
        c, ctx = self.cid, self.context
        ox, oy, oz = ctx.offset
        self.offset = np.array(ctx.offset, dtype=float)
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=c)
        self.table = pb.loadURDF("table/table.urdf", [ox, oy, oz], useFixedBase=True,
                                 physicsClientId=c)
        bx, by, bz = ROBOT_BASE
        self.robot = pb.loadURDF(ARM_URDF, [bx + ox, by + oy, bz + oz], useFixedBase=True,
                                 physicsClientId=c)
        info = [pb.getJointInfo(self.robot, j, physicsClientId=c) for j in range(DOF)]
        self.lower = np.array([i[8] for i in info])
        self.upper = np.array([i[9] for i in info])
        self.bodies: dict[str, int] = {}
        for p in ctx.objects:
            spec = CATALOG[p.name]
            self.bodies[p.name] = self._place(spec, p.x, p.y, p.yaw)
        if ctx.human is not None:
            self.bodies[HUMAN.name] = self._place(HUMAN, ctx.human.x, ctx.human.y, 0.0)
        held = CATALOG[ctx.held]
        self.held = self._place(held, *ctx.start, 0.0, held=True)
        self.held_half_height = self._half_height(self.held)
        self.start_obj = self.held_pose()
        self.goal_obj = Pose((ctx.goal[0] + ox, ctx.goal[1] + oy, self.start_obj.pos[2]),
                             self.start_obj.orn)
        self.q_start = self._ik(self.start_obj.pos)
        self.q_goal = self._ik(self.goal_obj.pos)
        self.set_config(self.q_start, carry=False)
        ee = self.ee_pose()
        inv_pos, inv_orn = pb.invertTransform(ee.pos, ee.orn)
        self.grasp = pb.multiplyTransforms(inv_pos, inv_orn, self.start_obj.pos,
                                           self.start_obj.orn)
        self.obstacles = [self.table, *self.bodies.values()]
        self._temporary: list[int] = []

    def _place(self, spec: ObjectSpec, x: float, y: float, yaw: float, *,
               held: bool = False) -> int:
        """Load ``spec`` resting on the table top at (x, y) (plus the context's offset)."""
        c = self.cid
        ox, oy, oz = self.context.offset
        orn = pb.getQuaternionFromEuler([0.0, 0.0, yaw])
        if spec.shape == "urdf":
            body = pb.loadURDF(spec.urdf, [0, 0, 0], orn, useFixedBase=True,
                               globalScaling=spec.scale, physicsClientId=c)
        else:
            col, vis = self._shapes(spec)
            body = pb.createMultiBody(0.0, col, vis, [0, 0, 0], orn, physicsClientId=c)
        lo, _ = pb.getAABB(body, physicsClientId=c)
        # the human stands on the floor, objects rest on the table, the held one just above
        base_z = 0.0 if spec.name == HUMAN.name else TABLE_TOP
        if held:
            base_z += CLEARANCE
        pb.resetBasePositionAndOrientation(body, [x + ox, y + oy, base_z - lo[2] + oz], orn,
                                           physicsClientId=c)
        return body

    def _shapes(self, spec: ObjectSpec) -> tuple[int, int]:
        c = self.cid
        if spec.shape == "box":
            col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=spec.size, physicsClientId=c)
            vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=spec.size, rgbaColor=spec.rgba,
                                       physicsClientId=c)
        elif spec.shape == "cylinder":
            r, h = spec.size
            col = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=r, height=h,
                                          physicsClientId=c)
            vis = pb.createVisualShape(pb.GEOM_CYLINDER, radius=r, length=h,
                                       rgbaColor=spec.rgba, physicsClientId=c)
        elif spec.shape == "capsule":
            r, h = spec.size
            col = pb.createCollisionShape(pb.GEOM_CAPSULE, radius=r, height=h,
                                          physicsClientId=c)
            vis = pb.createVisualShape(pb.GEOM_CAPSULE, radius=r, length=h,
                                       rgbaColor=spec.rgba, physicsClientId=c)
        elif spec.shape == "ellipsoid":
            verts = _ellipsoid(*spec.size)
            col = pb.createCollisionShape(pb.GEOM_MESH, vertices=verts, physicsClientId=c)
            vis = pb.createVisualShape(pb.GEOM_MESH, vertices=verts,
                                       indices=_ellipsoid_faces(), rgbaColor=spec.rgba,
                                       physicsClientId=c)
        else:
            raise ValueError(f"object '{spec.name}': unknown shape '{spec.shape}'")
        return col, vis

    def _half_height(self, body: int) -> float:
        lo, hi = pb.getAABB(body, physicsClientId=self.cid)
        return (hi[2] - lo[2]) / 2.0

    def _ik(self, obj_pos: tuple[float, float, float]) -> np.ndarray:
        """Joint angles holding the object at ``obj_pos`` from above (deterministic IK)."""
        target = (obj_pos[0], obj_pos[1], obj_pos[2] + self.held_half_height + FLANGE)
        orn = pb.getQuaternionFromEuler(EE_DOWN)
        ranges = list(self.upper - self.lower)
        for j, v in enumerate(_REST):
            pb.resetJointState(self.robot, j, v, physicsClientId=self.cid)
        q = pb.calculateInverseKinematics(
            self.robot, EE_LINK, target, orn, lowerLimits=list(self.lower),
            upperLimits=list(self.upper), jointRanges=ranges, restPoses=_REST,
            maxNumIterations=300, residualThreshold=1e-5, physicsClientId=self.cid)
        return np.clip(np.array(q[:DOF]), self.lower, self.upper)

    # -- state --------------------------------------------------------------------------
    def set_config(self, q: np.ndarray | list[float], *, carry: bool = True) -> None:
        """Put the arm at joint angles ``q`` (and the held object in its hand)."""
        c, r = self.cid, self.robot
        pb.resetJointStatesMultiDof(r, _JOINTS, [[float(v)] for v in q[:DOF]],
                                    physicsClientId=c)
        if carry:
            ee = self.ee_pose()
            pos, orn = pb.multiplyTransforms(ee.pos, ee.orn, *self.grasp)
            pb.resetBasePositionAndOrientation(self.held, pos, orn, physicsClientId=c)

    def ee_pose(self) -> Pose:
        s = pb.getLinkState(self.robot, EE_LINK, computeForwardKinematics=True,
                            physicsClientId=self.cid)
        return Pose(tuple(s[4]), tuple(s[5]))

    def link_pos(self, link: int) -> np.ndarray:
        s = pb.getLinkState(self.robot, link, computeForwardKinematics=True,
                            physicsClientId=self.cid)
        return np.array(s[4])

    def link_positions(self, links: list[int]) -> np.ndarray:
        """World positions of several links in one call (rows in ``links`` order)."""
        states = pb.getLinkStates(self.robot, links, computeForwardKinematics=True,
                                  physicsClientId=self.cid)
        return np.array([st[4] for st in states])

    def held_pose(self) -> Pose:
        pos, orn = pb.getBasePositionAndOrientation(self.held, physicsClientId=self.cid)
        return Pose(tuple(pos), tuple(orn))

    def closest(self, a: int, b: int, max_distance: float) -> tuple[float, np.ndarray] | None:
        """Minimum distance between bodies ``a`` and ``b`` and the vector from a to b at it,
        or None when they are farther apart than ``max_distance``."""
        pts = pb.getClosestPoints(a, b, max_distance, physicsClientId=self.cid)
        if not pts:
            return None
        best = min(pts, key=lambda p: p[8])
        return best[8], np.array(best[6]) - np.array(best[5])

    def aabb(self, body: int) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = pb.getAABB(body, physicsClientId=self.cid)
        return np.array(lo), np.array(hi)

    def is_valid(self, q: np.ndarray | list[float]) -> bool:
        """No collision of the arm or the held object with the table, the objects, the human
        or a temporary obstacle (the arm's base and first link rest on the table), of the arm
        with itself, or of the held object with the arm below the wrist that holds it."""
        self.set_config(q)
        c = self.cid
        for body in (*self.obstacles, *self._temporary):
            for p in pb.getClosestPoints(self.robot, body, COLLISION_MARGIN,
                                         physicsClientId=c):
                if not (body == self.table and p[3] in (-1, 0)):
                    return False
            if pb.getClosestPoints(self.held, body, COLLISION_MARGIN, physicsClientId=c):
                return False
        return self.self_collision() is None

    def self_collision(self) -> tuple[int, int] | None:
        """The first (link, link) pair of the arm in collision at the current configuration
        (the held object counts as link ``DOF``), or None. Pairs whose bounding boxes are
        apart are skipped: the exact check costs ~0.05 ms a pair."""
        c, r = self.cid, self.robot
        boxes = {link: pb.getAABB(r, link, physicsClientId=c) for link in range(-1, DOF)}
        boxes[DOF] = pb.getAABB(self.held, physicsClientId=c)
        m = COLLISION_MARGIN

        def near(a: int, b: int) -> bool:
            (alo, ahi), (blo, bhi) = boxes[a], boxes[b]
            return all(alo[k] - m <= bhi[k] and blo[k] - m <= ahi[k] for k in range(3))

        for a, b in SELF_PAIRS:
            if near(a, b) and pb.getClosestPoints(r, r, m, linkIndexA=a, linkIndexB=b,
                                                  physicsClientId=c):
                return a, b
        for link in range(-1, DOF):
            if link not in HOLDING_LINKS and near(link, DOF) and pb.getClosestPoints(
                    self.held, r, m, linkIndexB=link, physicsClientId=c):
                return link, DOF
        return None

    # -- temporary obstacles (diversity, section 2.5.3) --------------------------------
    def add_temporary_sphere(self, center: np.ndarray, radius: float) -> int:
        """A collision-only sphere that blocks waypoints of an earlier candidate."""
        c = self.cid
        col = pb.createCollisionShape(pb.GEOM_SPHERE, radius=radius, physicsClientId=c)
        body = pb.createMultiBody(0.0, col, -1, list(map(float, center)), physicsClientId=c)
        self._temporary.append(body)
        return body

    def remove_temporary(self, body: int) -> None:
        pb.removeBody(body, physicsClientId=self.cid)
        self._temporary.remove(body)

    def clear_temporary(self) -> None:
        for body in self._temporary:
            pb.removeBody(body, physicsClientId=self.cid)
        self._temporary = []

    def close(self) -> None:
        if self.cid >= 0:
            pb.disconnect(self.cid)
            self.cid = -1

    def __enter__(self) -> World:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


_CACHE: OrderedDict[Context, World] = OrderedDict()
_CACHE_SIZE = 4


def world_for(context: Context) -> World:
    """A cached World of ``context`` (the last few are kept: building one loads meshes).

    The returned world is shared; callers set the configuration they need before reading.
    """
    key = replace(context, attributes=None)  # attributes do not change the geometry
    w = _CACHE.get(key)
    if w is not None:
        _CACHE.move_to_end(key)
        return w
    w = World(key)
    _CACHE[key] = w
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)[1].close()
    return w


def _ellipsoid(rx: float, ry: float, rz: float, n: int = 10) -> list[list[float]]:
    """Vertices of an egg-like ellipsoid (a convex hull in pybullet)."""
    pts = []
    for i in range(n + 1):
        th = math.pi * i / n
        for j in range(2 * n):
            ph = 2 * math.pi * j / (2 * n)
            pts.append([rx * math.sin(th) * math.cos(ph), ry * math.sin(th) * math.sin(ph),
                        rz * math.cos(th)])
    return pts


def _ellipsoid_faces(n: int = 10) -> list[int]:
    idx = []
    m = 2 * n
    for i in range(n):
        for j in range(m):
            a, b = i * m + j, i * m + (j + 1) % m
            c, d = (i + 1) * m + j, (i + 1) * m + (j + 1) % m
            idx += [a, c, b, b, c, d]
    return idx
