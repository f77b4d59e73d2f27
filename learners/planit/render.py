"""PlanIt's pictures: Fig. 3.5-style affordance heatmaps (published as PNG media) and the
trajectory images a contributor labels segment by segment (the PlanIt site's page).

PNG bytes only depend on the inputs (matplotlib writes no time stamp into a PNG), so the
same heatmap or trajectory gets the same media key on every run.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from typing import Any

import numpy as np

from learners.planit.model import Affordance
from planners.navigation.planner import draw_room
from planners.navigation.scene import ACTIVITY_OBJECT, Scene

__all__ = ["GIF_MIME", "PNG_MIME", "SEGMENT_COLOURS", "heatmap_png", "trajectory_gif",
           "trajectory_images", "trajectory_png"]

PNG_MIME = "image/png"
GIF_MIME = "image/gif"
#: Colours of the numbered segments in a labelling image (cycled past five).
SEGMENT_COLOURS = ("#e41a1c", "#377eb8", "#4daf4a", "#984ea3", "#ff7f00")


def _png(fig: Any) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def heatmap_png(aff: Affordance, heat: np.ndarray, extent_m: float = 2.0) -> bytes:
    """Fig. 3.5's view of one learned affordance: the density over ``extent_m`` square
    metres, the human at the centre facing +x, the object 1 m ahead (jet colours)."""
    if heat.ndim != 2 or heat.shape[0] != heat.shape[1]:
        raise ValueError(f"heatmap_png: need a square 2D array, got shape {heat.shape}")
    plt = _pyplot()
    c = extent_m / 2
    fig, ax = plt.subplots(figsize=(3.2, 3.2))
    ax.imshow(heat, origin="lower", extent=(-c, c, -c, c), cmap="jet")
    ax.plot([0], [0], "wo", markersize=8)
    ax.arrow(0, 0, 0.25, 0, color="white", head_width=0.06)
    ax.set_facecolor("#00007f")
    ax.set_xlim(-c, c + 0.25)
    ax.plot([1.0], [0.0], "ws", markersize=8)
    ax.text(1.0, -0.12, ACTIVITY_OBJECT[aff.kind], color="white", ha="center", va="top",
            fontsize=8)
    ax.set_title(f"{aff.kind} affordance", fontsize=9)
    ax.set_xticks([])
    ax.set_yticks([])
    fig.tight_layout()
    return _png(fig)


def _checked(points: np.ndarray, who: str) -> np.ndarray:
    pts = np.asarray(points, float)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
        raise ValueError(f"{who}: need waypoints of shape (n >= 2, 2), got {pts.shape}")
    return pts


def trajectory_png(scene: Scene, points: np.ndarray,
                   segments: Sequence[tuple[int, int]]) -> bytes:
    """The room and one trajectory, each segment in its own colour and numbered from 1, as
    a contributor sees it before marking segments bad / neutral / good."""
    fig, _ = _trajectory_figure(scene, _checked(points, "trajectory_png"), segments)
    return _png(fig)


def trajectory_gif(scene: Scene, points: np.ndarray, segments: Sequence[tuple[int, int]],
                   frames: int = 16, frame_ms: int = 150) -> bytes:
    """A short animation of the same picture: a robot (a white disc) moving along the
    trajectory, so a contributor sees which way and how close it passes each human."""
    return trajectory_images(scene, points, segments, frames=frames, frame_ms=frame_ms)[1]


def trajectory_images(scene: Scene, points: np.ndarray, segments: Sequence[tuple[int, int]],
                      *, frames: int = 16, frame_ms: int = 150) -> tuple[bytes, bytes]:
    """(:func:`trajectory_png`, :func:`trajectory_gif`) from one drawing of the room."""
    from PIL import Image, ImageDraw

    pts = _checked(points, "trajectory_gif")
    if frames < 2:
        raise ValueError(f"trajectory_gif: need frames >= 2, got {frames}")
    fig, ax = _trajectory_figure(scene, pts, segments)
    fig.canvas.draw()  # the room once; each frame only adds the robot on a copy
    room = Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[:, :, :3].copy())
    where = ax.transData.transform(pts)  # display pixels, origin at the bottom left
    png = _png(fig)
    images = []
    for i in np.linspace(0, len(pts) - 1, frames).round().astype(int):
        x, y = float(where[i, 0]), room.height - float(where[i, 1])
        frame = room.copy()
        ImageDraw.Draw(frame).ellipse((x - 6, y - 6, x + 6, y + 6), fill="white",
                                      outline="black", width=2)
        images.append(frame.quantize(colors=64, dither=Image.Dither.NONE))
    buf = io.BytesIO()
    images[0].save(buf, format="GIF", save_all=True, append_images=images[1:],
                   duration=frame_ms, loop=0)
    return png, buf.getvalue()


def _trajectory_figure(scene: Scene, pts: np.ndarray,
                       segments: Sequence[tuple[int, int]]) -> tuple[Any, Any]:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5, 5 * scene.height / scene.width))
    ax.set_facecolor("#333333")
    ax.set_xlim(0, scene.width)
    ax.set_ylim(0, scene.height)
    ax.set_aspect("equal")
    draw_room(ax, scene)
    for j, (a, b) in enumerate(segments):
        colour = SEGMENT_COLOURS[j % len(SEGMENT_COLOURS)]
        part = pts[a:min(b + 1, len(pts))]
        ax.plot(part[:, 0], part[:, 1], "-", color=colour, lw=3)
        mid = part[len(part) // 2]
        ax.text(mid[0], mid[1], str(j + 1), color="white", fontsize=9, ha="center",
                va="center", bbox={"boxstyle": "circle", "fc": colour, "ec": "none"})
    ax.annotate("", xy=pts[-1], xytext=pts[-2], arrowprops={"arrowstyle": "->",
                                                            "color": "white"})
    ax.set_title(f"{scene.name}: {len(segments)} segments", fontsize=9)
    ax.set_xticks([])
    ax.set_yticks([])
    fig.tight_layout()
    return fig, ax
