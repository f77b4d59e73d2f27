"""The PlanIt labelling site as RoboBrain knowledge: trajectories to label are published as
Trajectory nodes with an image (the contributor's page shows it), contributors' labels come
back as ``label`` KB documents (``POST /labels``), and the EM learner reads them from the KB.

    planit.labelling -HasTrajectory-> planit.trajectory.<room>.<i>@<hash>   (Trajectory)

A Trajectory node's props hold the scene file, the waypoints and the segment ranges; its
media, the PNG of :func:`learners.planit.render.trajectory_png` and a short GIF of a robot
moving along it (``trajectory_gif``).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ingest.labels import KIND, LABELS, TrajectoryLabel
from learners.planit.crowd import Labelled, Trajectory, sample_trajectories
from learners.planit.render import GIF_MIME, PNG_MIME, trajectory_images
from learners.publish import Publication
from planners.navigation.scene import Scene, SceneError

if TYPE_CHECKING:  # the caller opens the KB (learners never open the graph layer)
    from engine.kb import KB

__all__ = ["SOURCE", "TASKS", "ContributedLabels", "kb_labels", "labelling_publication",
           "segments_of"]

#: The concept every labelling task hangs from, and the tasks' feed source.
TASKS = "planit.labelling"
SOURCE = "planit:labelling"


def segments_of(n: int, k: int = 5) -> list[tuple[int, int]]:
    """``k`` (at most ``n``) consecutive, near-equal [start, end) ranges over ``n`` points."""
    cuts = np.linspace(0, n, min(k, n) + 1).astype(int)
    return [(int(a), int(b)) for a, b in zip(cuts, cuts[1:], strict=False) if b > a]


def labelling_publication(scenes: Sequence[Scene], per_scene: int = 3, *, seed: int = 0,
                          segments: int = 5) -> Publication:
    """A feed of ``per_scene`` trajectories per scene to label, each a Trajectory node with
    its PNG; publish it with ``learners.publish`` like a producer's (media first)."""
    if per_scene < 1 or segments < 1:
        raise ValueError(f"labelling: need per_scene >= 1 and segments >= 1, got "
                         f"{per_scene}, {segments}")
    nodes: list[dict[str, Any]] = [{"ref": TASKS, "handle": TASKS, "type": "Concept",
                                    "name": "PlanIt labelling tasks"}]
    edges: list[dict[str, Any]] = []
    media: dict[str, bytes] = {}
    mime: dict[str, str] = {}
    handles: list[str] = []
    for scene in scenes:
        for traj in sample_trajectories(scene, per_scene, seed):
            pts = [[round(float(x), 3), round(float(y), 3)] for x, y in traj.points]
            segs = segments_of(len(pts), segments)
            props = {"scene": scene.to_dict(), "points": pts, "segments": [list(s) for s in segs],
                     "task": "planit-labelling", "labels": list(LABELS)}
            digest = hashlib.sha256(json.dumps(props, sort_keys=True).encode()).hexdigest()
            handle = f"planit.trajectory.{scene.name}.{traj.index}@{digest[:12]}"
            png, gif = trajectory_images(scene, np.asarray(pts), segs)
            key, anim = hashlib.sha256(png).hexdigest(), hashlib.sha256(gif).hexdigest()
            media[key], media[anim] = png, gif
            mime[key], mime[anim] = PNG_MIME, GIF_MIME
            nodes.append({"ref": handle, "handle": handle, "type": "Trajectory",
                          "name": f"{scene.name} trajectory {traj.index}",
                          "props": {**props, "image": key, "animation": anim},
                          "media": [{"key": key, "mime": PNG_MIME, "show": True},
                                    {"key": anim, "mime": GIF_MIME, "show": False}]})
            edges.append({"src": TASKS, "type": "HasTrajectory", "dst": handle})
            handles.append(handle)
    feed = {"source": SOURCE, "source_version": "1", "feed_type": "Labelling Tasks",
            "source_url": "robobrain://learners/planit/labelling", "nodes": nodes,
            "edges": edges}
    return Publication(SOURCE, 0.9, feed, media, tuple(handles), mime)


class ContributedLabels:
    """Labels read from the KB, grouped by scene, the newest per (contributor, trajectory)."""

    def __init__(self, scenes: dict[str, Scene], labels: dict[str, list[Labelled]],
                 contributors: tuple[str, ...]) -> None:
        self.scenes = scenes
        self.labels = labels
        self.contributors = contributors

    def __len__(self) -> int:
        return sum(len(v) for v in self.labels.values())

    def em_data(self) -> list[tuple[Scene, np.ndarray]]:
        """(scene, bad waypoints) per scene: what ``fit_em`` learns from (eq. 3.6)."""
        out = []
        for name, labs in self.labels.items():
            bad = [lab.bad_points() for lab in labs]
            out.append((self.scenes[name], np.vstack(bad) if bad else np.zeros((0, 2))))
        return out


def kb_labels(kb: KB, *, page: int = 500) -> ContributedLabels:
    """Every applied ``label`` document of ``kb``; a contributor's newer label of the same
    trajectory replaces the older. A stored body that no longer parses is a ValueError
    naming the document (the builder checked it when it was applied)."""
    newest: dict[tuple[str, str], Any] = {}
    for doc in _documents(kb, page):
        try:
            label = TrajectoryLabel.model_validate(doc.body)
            scene = Scene.from_dict(label.scene, where=f"label {doc.id} scene")
        except (ValueError, SceneError) as exc:
            raise ValueError(f"label document {doc.id}: {exc}") from None
        newest[(label.contributor, label.trajectory)] = (doc, label, scene)
    contributors = tuple(sorted({c for c, _ in newest}))
    scenes: dict[str, Scene] = {}
    labels: dict[str, list[Labelled]] = {}
    for (who, _), (_doc, label, scene) in newest.items():
        scenes[scene.name] = scene
        traj = Trajectory(scene.name, len(labels.get(scene.name, [])), np.asarray(label.points))
        labels.setdefault(scene.name, []).append(Labelled(
            traj, contributors.index(who), tuple(label.segments), tuple(label.labels)))
    return ContributedLabels(scenes, labels, contributors)


def _documents(kb: KB, page: int) -> Iterable[Any]:
    offset = 0
    while True:
        docs = kb.list_documents(kind=KIND, status="applied", limit=page, offset=offset)
        yield from docs
        if len(docs) < page:
            return
        offset += page
