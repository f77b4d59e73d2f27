"""Human motion for S-RNN (section 5.4.1) on the DeepMimic clips that pybullet_data ships.

Each clip (``data/motions/humanoid3d_*.txt``) is, per frame: its duration, the root position
and orientation, then the joints' local rotations (quaternions w, x, y, z; the knees and
elbows one angle). We resample every clip to 25 frames/s (the chapter's H3.6m rate: 40 ms a
frame, so 80 / 160 / 320 / 560 / 1000 ms are 2 / 4 / 8 / 14 / 25 frames), drop the root
(global translation and rotation are excluded, as in Table 5.1) and convert the rotations to
exponential maps. Looping clips are tiled, the others played forth and back, so every clip
gives the 150 frames a seed-50 / forecast-100 sequence needs. The st-graph's nodes name
their joints (``props.joints``), so the frame layout follows the graph read from RoboBrain.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from learners.srnn.stgraph import STGraph, STGraphError

__all__ = ["FPS", "HORIZONS_MS", "JOINTS", "Clip", "MotionError", "clip_names", "euler_error",
           "frame_layout", "load_clips", "seed_windows"]

FPS = 25
HORIZONS_MS = (80, 160, 320, 560, 1000)
# DeepMimic humanoid3d: the joints after dt (1), root position (3) and orientation (4)
JOINTS: tuple[tuple[str, int], ...] = (
    ("chest", 4), ("neck", 4), ("right_hip", 4), ("right_knee", 1), ("right_ankle", 4),
    ("right_shoulder", 4), ("right_elbow", 1), ("left_hip", 4), ("left_knee", 1),
    ("left_ankle", 4), ("left_shoulder", 4), ("left_elbow", 1))
_ROOT = 8
FRAME_WIDTH = _ROOT + sum(w for _, w in JOINTS)


class MotionError(ValueError):
    """A motion file or a frame layout that cannot be used (what, where, how to fix)."""


@dataclass(frozen=True)
class Clip:
    """One clip at 25 frames/s: ``frames`` (T, D) in the layout of ``frame_layout``."""

    name: str
    frames: np.ndarray
    seconds: float
    loops: bool


def motions_dir() -> Path:
    import pybullet_data

    return Path(pybullet_data.getDataPath()) / "data" / "motions"


def clip_names(directory: Path | None = None) -> list[str]:
    """The humanoid3d clips there (15 in pybullet_data), by name (``walk``, ``run``, ...)."""
    d = directory or motions_dir()
    return sorted(p.stem.removeprefix("humanoid3d_") for p in d.glob("humanoid3d_*.txt"))


def frame_layout(graph: STGraph) -> list[tuple[str, str, int]]:
    """(node, joint, dims) in frame order: the graph's nodes in order, each its joints."""
    width = dict(JOINTS)
    out = []
    for n in graph.nodes:
        joints = list(n.props.get("joints", []))
        unknown = [j for j in joints if j not in width]
        if not joints or unknown:
            raise STGraphError(f"st-graph {graph.name!r} node {n.name!r}: props.joints must "
                               f"list DeepMimic joints ({', '.join(width)}); got {joints}")
        dims = sum(3 if width[j] == 4 else 1 for j in joints)
        if dims != n.dims:
            raise STGraphError(f"st-graph {graph.name!r} node {n.name!r}: its joints give "
                               f"{dims} exponential-map features but dims is {n.dims}")
        out += [(n.name, j, 3 if width[j] == 4 else 1) for j in joints]
    return out


def _joint_values(raw: np.ndarray) -> dict[str, np.ndarray]:
    """Per joint, (T, 4) unit quaternions (w first, sign-continuous) or (T, 1) angles."""
    out, at = {}, _ROOT
    for name, w in JOINTS:
        v = raw[:, at:at + w]
        at += w
        if w == 4:
            v = v / np.linalg.norm(v, axis=1, keepdims=True)
            for t in range(1, len(v)):  # q and -q are one rotation: keep the path continuous
                if np.dot(v[t], v[t - 1]) < 0:
                    v[t] = -v[t]
        out[name] = v
    return out


def _resample(raw: np.ndarray, dts: np.ndarray, loops: bool) -> np.ndarray:
    times = np.concatenate([[0.0], np.cumsum(dts[:-1])])
    total = float(times[-1] + (dts[-1] if loops else 0.0))
    new = np.arange(0.0, total, 1.0 / FPS)
    src = np.vstack([raw, raw[:1]]) if loops else raw
    t_src = np.concatenate([times, [total]]) if loops else times
    return np.stack([np.interp(new, t_src, src[:, j]) for j in range(raw.shape[1])], axis=1)


def load_clip(path: Path, layout: Sequence[tuple[str, str, int]], length: int = 150) -> Clip:
    """One DeepMimic file as exponential maps at 25 frames/s, ``length`` frames long."""
    try:
        data = json.loads(path.read_text())
        raw = np.asarray(data["Frames"], dtype=np.float64)
    except (OSError, ValueError, KeyError) as exc:
        raise MotionError(f"{path}: not a DeepMimic motion file ({exc})") from None
    if raw.ndim != 2 or raw.shape[1] != FRAME_WIDTH or len(raw) < 2:
        raise MotionError(f"{path}: frames must be rows of {FRAME_WIDTH} numbers (humanoid3d), "
                          f"got shape {raw.shape}")
    loops = data.get("Loop") == "wrap"
    seconds = float(raw[:, 0].sum() if loops else raw[:-1, 0].sum())
    joints = _joint_values(raw)
    flat = np.hstack([joints[name] for name, _ in JOINTS])
    res = _resample(flat, raw[:, 0], loops)
    cols, at = {}, 0
    for name, w in JOINTS:
        cols[name] = res[:, at:at + w]
        at += w
    feats = []
    for _, joint, dims in layout:
        v = cols[joint]
        if dims == 3:
            q = v / np.linalg.norm(v, axis=1, keepdims=True)
            v = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_rotvec()
        feats.append(v)
    frames = np.hstack(feats)
    period = frames if loops else np.vstack([frames, frames[-2:0:-1]])
    reps = int(np.ceil(length / len(period))) + 1
    return Clip(path.stem.removeprefix("humanoid3d_"), np.tile(period, (reps, 1))[:length],
                seconds, loops)


def load_clips(graph: STGraph, names: Sequence[str] | None = None, length: int = 150,
               directory: Path | None = None) -> list[Clip]:
    """The clips ``names`` (default all) in the frame layout of ``graph``."""
    d = directory or motions_dir()
    known = clip_names(d)
    if not known:
        raise MotionError(f"no humanoid3d_*.txt motion files in {d} (is pybullet installed?)")
    names = list(names) if names is not None else known
    missing = [n for n in names if n not in known]
    if missing:
        raise MotionError(f"unknown clip(s) {', '.join(missing)}; known: {', '.join(known)}")
    layout = frame_layout(graph)
    return [load_clip(d / f"humanoid3d_{n}.txt", layout, length) for n in names]


def seed_windows(clip: Clip, count: int = 8, seed_len: int = 50, horizon: int = 100,
                 period_frames: int | None = None) -> np.ndarray:
    """``count`` (seed + horizon)-frame windows starting at evenly spaced phases of the clip
    (Table 5.1 averages over 8 seed sequences per activity)."""
    need = seed_len + horizon
    span = period_frames or max(1, len(clip.frames) - need)
    starts = np.linspace(0, min(span, len(clip.frames) - need), count, endpoint=False)
    return np.stack([clip.frames[int(s):int(s) + need] for s in starts])


def _euler(v: np.ndarray, layout: Sequence[tuple[str, str, int]]) -> np.ndarray:
    out, at = [], 0
    for _, _, dims in layout:
        x = v[..., at:at + dims]
        at += dims
        if dims == 3:
            shape = x.shape[:-1]
            x = Rotation.from_rotvec(x.reshape(-1, 3)).as_euler("zyx").reshape(*shape, 3)
        out.append(x)
    return np.concatenate(out, axis=-1)


def euler_error(pred: np.ndarray, truth: np.ndarray,
                layout: Sequence[tuple[str, str, int]]) -> np.ndarray:
    """Table 5.1's angle error per forecast frame: the Euclidean norm over all joints of the
    Euler-angle difference (wrapped to [-pi, pi]), averaged over sequences; (H,) radians."""
    d = _euler(pred, layout) - _euler(truth, layout)
    d = (d + np.pi) % (2 * np.pi) - np.pi
    return np.sqrt((d ** 2).sum(-1)).mean(0)
