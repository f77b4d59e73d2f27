"""A PNG of a context with trajectories drawn as the held object's path (Fig. 6.5's picture),
from pybullet's CPU renderer (TinyRenderer: no GPU, no window)."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np
import pybullet as pb

from planners.manipulation.context import ROBOT_BASE, Context
from planners.manipulation.world import World

#: Colours of the top-ranked trajectories, best first (RGBA).
PATH_COLOURS = ((0.85, 0.1, 0.1, 1.0), (1.0, 0.55, 0.0, 1.0), (0.95, 0.85, 0.1, 1.0))


def write_png(path: Path, rgb: np.ndarray) -> Path:
    """Write an (h, w, 3) uint8 image as PNG with zlib only (no imaging library needed)."""
    h, w, _ = rgb.shape
    raw = b"".join(b"\x00" + rgb[y].tobytes() for y in range(h))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + tag + data
                + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF))

    png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
           + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(png)
    return path


def render(context: Context, trajectories: list[np.ndarray], path: Path, *,
           size: tuple[int, int] = (800, 600)) -> Path:
    """Render the scene, the arm at the best trajectory's middle waypoint, and the held
    object's path along each trajectory (best: red, then orange, yellow); write a PNG."""
    with World(context) as world:
        c = world.cid
        for rank, joints in reversed(list(enumerate(trajectories[:len(PATH_COLOURS)]))):
            vis = pb.createVisualShape(pb.GEOM_SPHERE, radius=0.012 if rank else 0.016,
                                       rgbaColor=PATH_COLOURS[rank], physicsClientId=c)
            for q in joints:
                world.set_config(q)
                pb.createMultiBody(0.0, -1, vis, world.held_pose().pos, physicsClientId=c)
        if trajectories:
            world.set_config(trajectories[0][len(trajectories[0]) // 2])
        ox, oy, oz = context.offset
        target = [ox, oy + 0.05, ROBOT_BASE[2] + oz + 0.15]
        view = pb.computeViewMatrixFromYawPitchRoll(target, 1.9, 0.0, -55.0, 0.0, 2,
                                                    physicsClientId=c)
        proj = pb.computeProjectionMatrixFOV(50.0, size[0] / size[1], 0.05, 10.0,
                                             physicsClientId=c)
        _, _, rgba, _, _ = pb.getCameraImage(size[0], size[1], view, proj,
                                             renderer=pb.ER_TINY_RENDERER, physicsClientId=c)
        img = np.reshape(np.asarray(rgba, dtype=np.uint8), (size[1], size[0], 4))[:, :, :3]
        return write_png(path, np.ascontiguousarray(img))
