"""Skeleton drawings of exponential-map frames: pybullet's humanoid posed, matplotlib lines.

The humanoid of pybullet_data (``humanoid/humanoid.urdf``, the DeepMimic character) has the
clips' joints in their order; each frame sets its joint rotations (root fixed upright), the
link positions come from pybullet's forward kinematics, and a strip draws one row per
sequence (ground truth, forecasts, hybrid), one column per chosen instant.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["poses", "strip"]

_URDF_JOINTS = ("chest", "neck", "right_hip", "right_knee", "right_ankle", "right_shoulder",
                "right_elbow", "right_wrist", "left_hip", "left_knee", "left_ankle",
                "left_shoulder", "left_elbow", "left_wrist")


def poses(frames: np.ndarray, layout: Sequence[tuple[str, str, int]]
          ) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """(T, L, 3) link positions of ``frames`` (T, D) and the (parent, child) bones."""
    import pybullet as p
    import pybullet_data

    cid = p.connect(p.DIRECT)
    try:
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
        body = p.loadURDF("humanoid/humanoid.urdf", globalScaling=0.25,
                          flags=p.URDF_MAINTAIN_LINK_ORDER, physicsClientId=cid)
        index = {p.getJointInfo(body, j, physicsClientId=cid)[1].decode(): j
                 for j in range(p.getNumJoints(body, physicsClientId=cid))}
        bones = [(p.getJointInfo(body, j, physicsClientId=cid)[16], j)
                 for j in range(1, p.getNumJoints(body, physicsClientId=cid))]
        out = []
        for frame in np.asarray(frames):
            at = 0
            for _, joint, dims in layout:
                v = frame[at:at + dims]
                at += dims
                if dims == 3:
                    q = Rotation.from_rotvec(v).as_quat().tolist()  # x, y, z, w
                    p.resetJointStateMultiDof(body, index[joint], q, physicsClientId=cid)
                else:
                    p.resetJointState(body, index[joint], float(v[0]), physicsClientId=cid)
            links = [p.getBasePositionAndOrientation(body, physicsClientId=cid)[0]]
            links += [p.getLinkState(body, j, physicsClientId=cid)[4]
                      for j in range(1, p.getNumJoints(body, physicsClientId=cid))]
            out.append(links)
        bones = [(max(a, 0), b) for a, b in bones]
        return np.asarray(out), bones
    finally:
        p.disconnect(physicsClientId=cid)


def strip(rows: Mapping[str, np.ndarray], layout: Sequence[tuple[str, str, int]],
          columns: Sequence[int], path: Path, *, fps: int = 25) -> Path:
    """A PNG: one row per named sequence, one skeleton per frame index in ``columns``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(rows), len(columns), figsize=(1.6 * len(columns),
                                                              2.2 * len(rows)), squeeze=False)
    for r, (name, frames) in enumerate(rows.items()):
        pts, bones = poses(np.asarray(frames)[list(columns)], layout)
        for c, t in enumerate(columns):
            ax = axes[r][c]
            for a, b in bones:
                ax.plot([pts[c, a, 0], pts[c, b, 0]], [pts[c, a, 1], pts[c, b, 1]],
                        color="k", lw=1.5)
            ax.set_xlim(-0.6, 0.6)
            ax.set_ylim(-0.9, 0.7)
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(f"{1000 * t / fps:.0f} ms", fontsize=8)
            if c == 0:
                ax.set_ylabel(name, fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
