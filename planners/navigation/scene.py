"""2D living rooms and bedrooms with furniture and humans doing activities (ch. 3, s. 3.6).

A scene is plain, frozen data: the room, its furniture (axis-free rectangles with a yaw),
the humans (position, facing) and the activities, each a human-object pair (the object is a
piece of furniture or another human). ``make_scene(kind, seed)`` draws one deterministically;
``make_dataset`` draws the chapter's 112 environments; ``save_scene`` / ``load_scene`` keep
each as a JSON scene file so experiments replay exactly. Scene files are generated, never
committed: ``robobrain plan scenes DIR`` writes them and checks them against
``dataset_seed0.sha256`` (the checksums of seed 0's 112 files, ``sha256sum -c`` format).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["ACTIVITIES", "ACTIVITY_OBJECT", "DISTANCE_ACTIVITIES", "FURNITURE", "KINDS",
           "MANIFEST", "PROXIMITY_ACTIVITIES", "Activity", "Furniture",
           "Human", "Scene", "SceneError", "check_manifest", "load_scene", "make_dataset",
           "make_scene", "save_dataset", "save_scene", "scene_bytes"]

#: Checksums of ``make_dataset(112, seed=0)``'s scene files (``sha256sum -c`` format).
MANIFEST = Path(__file__).with_name("dataset_seed0.sha256")

#: Furniture and its half extents (m) along its own x (width) and y (depth).
FURNITURE: dict[str, tuple[float, float]] = {
    "tv": (0.5, 0.1), "sofa": (0.9, 0.4), "chair": (0.25, 0.25), "bed": (0.8, 1.0),
    "bookshelf": (0.5, 0.15), "lamp": (0.15, 0.15), "table": (0.5, 0.35), "door": (0.45, 0.05),
}
#: Activities with the human and the object at a distance (eq. 3.2, first case).
DISTANCE_ACTIVITIES = ("walking", "watching", "interacting", "dancing")
#: Activities with the human and the object in close proximity (eq. 3.2, second case).
PROXIMITY_ACTIVITIES = ("reaching", "sitting", "working", "relaxing")
ACTIVITIES = DISTANCE_ACTIVITIES + PROXIMITY_ACTIVITIES
#: The object each activity pairs the human with ("human": another human).
ACTIVITY_OBJECT = {"walking": "door", "watching": "tv", "interacting": "human",
                   "dancing": "human", "reaching": "bookshelf", "sitting": "chair",
                   "working": "table", "relaxing": "sofa"}
KINDS = ("bedroom", "living_room")
_ROOM_FURNITURE = {
    "bedroom": ("bed", "door", "bookshelf", "table", "chair", "lamp", "tv"),
    "living_room": ("tv", "sofa", "door", "bookshelf", "table", "chair", "lamp"),
}
#: Activities a room of each kind draws from (bedrooms relax on the bed, not a sofa).
_ROOM_ACTIVITIES = {
    "bedroom": ("walking", "watching", "interacting", "reaching", "sitting", "working",
                "relaxing"),
    "living_room": ("walking", "watching", "interacting", "dancing", "reaching", "sitting",
                    "working", "relaxing"),
}
#: Mean activities per room, as in the chapter's data set (3 per bedroom, 2.06 per living room).
_ROOM_MEAN_ACTIVITIES = {"bedroom": 3.0, "living_room": 2.06}


class SceneError(ValueError):
    """A scene file or scene field cannot be used (what, where, how to fix)."""


@dataclass(frozen=True)
class Furniture:
    """A piece of furniture: its name, centre (x, y) and yaw (rad)."""

    name: str
    x: float
    y: float
    yaw: float = 0.0

    @property
    def half(self) -> tuple[float, float]:
        return FURNITURE[self.name]

    def contains(self, px: np.ndarray, py: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Which points lie inside the rectangle grown by ``margin``."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        dx, dy = px - self.x, py - self.y
        u, v = c * dx + s * dy, -s * dx + c * dy
        hw, hd = self.half
        return (np.abs(u) <= hw + margin) & (np.abs(v) <= hd + margin)


@dataclass(frozen=True)
class Human:
    """A human: position (x, y) and facing (rad)."""

    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class Activity:
    """One human-object interaction: activity ``kind`` by ``human`` (an index) with
    ``obj`` (a furniture index, or a human index when the object is ``"human"``)."""

    kind: str
    human: int
    obj: int


@dataclass(frozen=True)
class Scene:
    """A room of ``kind`` (``width`` x ``height`` m) with furniture, humans and activities."""

    name: str
    kind: str
    width: float
    height: float
    furniture: tuple[Furniture, ...]
    humans: tuple[Human, ...]
    activities: tuple[Activity, ...]
    seed: int = 0

    def __post_init__(self) -> None:
        """Refuse a scene the planner and the learner cannot use, naming the field."""
        if self.kind not in KINDS:
            raise SceneError(f"scene {self.name!r}: kind {self.kind!r} is not one of {KINDS}")
        if not (1.0 <= self.width <= 50.0 and 1.0 <= self.height <= 50.0):
            raise SceneError(f"scene {self.name!r}: width/height must be 1..50 m, got "
                             f"{self.width} x {self.height}")
        for i, f in enumerate(self.furniture):
            if f.name not in FURNITURE:
                raise SceneError(f"scene {self.name!r}: furniture[{i}] {f.name!r} is unknown; "
                                 f"known: {sorted(FURNITURE)}")
        for i, a in enumerate(self.activities):
            where = f"scene {self.name!r}: activities[{i}]"
            if a.kind not in ACTIVITIES:
                raise SceneError(f"{where}: kind {a.kind!r} is not one of {list(ACTIVITIES)}")
            if not 0 <= a.human < len(self.humans):
                raise SceneError(f"{where}: human {a.human} is not an index of humans "
                                 f"(0..{len(self.humans) - 1})")
            pool = len(self.humans) if ACTIVITY_OBJECT[a.kind] == "human" else \
                len(self.furniture)
            if not 0 <= a.obj < pool or (ACTIVITY_OBJECT[a.kind] == "human"
                                         and a.obj == a.human):
                raise SceneError(f"{where}: object index {a.obj} is not another "
                                 f"{'human' if ACTIVITY_OBJECT[a.kind] == 'human' else 'furniture'}"
                                 " of the scene")

    def human_xy(self, a: Activity) -> np.ndarray:
        h = self.humans[a.human]
        return np.array([h.x, h.y])

    def object_xy(self, a: Activity) -> np.ndarray:
        """Where the activity's object is (furniture centre or the other human)."""
        o = self.humans[a.obj] if ACTIVITY_OBJECT[a.kind] == "human" else self.furniture[a.obj]
        return np.array([o.x, o.y])

    def activity_kinds(self) -> list[str]:
        """The distinct activities present (what the planner asks RoboBrain about)."""
        return sorted({a.kind for a in self.activities})

    def to_dict(self) -> dict[str, Any]:
        """The JSON form of a scene file (``Scene.from_dict`` reads it back)."""
        return {"format": "robobrain.planit.scene/1", "name": self.name, "kind": self.kind,
                "seed": self.seed, "width": self.width, "height": self.height,
                "furniture": [[f.name, f.x, f.y, f.yaw] for f in self.furniture],
                "humans": [[h.x, h.y, h.yaw] for h in self.humans],
                "activities": [[a.kind, a.human, a.obj] for a in self.activities]}

    @classmethod
    def from_dict(cls, d: Any, where: str = "scene") -> Scene:
        """Read :meth:`to_dict`'s form back; a missing or malformed field is named."""
        if not isinstance(d, dict):
            raise SceneError(f"{where}: expected a JSON object, got {type(d).__name__}")
        missing = [k for k in ("name", "kind", "width", "height", "furniture", "humans",
                               "activities") if k not in d]
        if missing:
            raise SceneError(f"{where}: missing field(s) {missing} (see docs/planit.md)")
        try:
            return cls(name=str(d["name"]), kind=str(d["kind"]), width=float(d["width"]),
                       height=float(d["height"]), seed=int(d.get("seed", 0)),
                       furniture=tuple(Furniture(str(n), float(x), float(y), float(t))
                                       for n, x, y, t in d["furniture"]),
                       humans=tuple(Human(float(x), float(y), float(t))
                                    for x, y, t in d["humans"]),
                       activities=tuple(Activity(str(k), int(h), int(o))
                                        for k, h, o in d["activities"]))
        except SceneError:
            raise
        except (TypeError, ValueError) as exc:
            raise SceneError(f"{where}: malformed entry ({exc}); furniture rows are [name, x, "
                             "y, yaw], humans [x, y, yaw], activities [kind, human, object]"
                             ) from None


def _free(xy: tuple[float, float], taken: list[tuple[float, float, float]], r: float) -> bool:
    return all(math.dist(xy, (x, y)) > r + rr for x, y, rr in taken)


def make_scene(kind: str, seed: int, *, name: str | None = None) -> Scene:
    """Draw a room of ``kind`` deterministically from ``seed`` (same arguments, same scene)."""
    if kind not in KINDS:
        raise SceneError(f"unknown room kind {kind!r}; use one of {KINDS}")
    rng = np.random.default_rng([seed, KINDS.index(kind), 3])
    width, height = float(rng.uniform(5.0, 7.0)), float(rng.uniform(4.5, 6.0))
    furniture: list[Furniture] = []
    taken: list[tuple[float, float, float]] = []
    for fname in _ROOM_FURNITURE[kind]:
        hw, hd = FURNITURE[fname]
        r = math.hypot(hw, hd)
        for _ in range(200):
            wall = int(rng.integers(4))  # against a wall, facing into the room
            t = float(rng.uniform(0.15, 0.85))
            x, y, yaw = [(t * width, hd, 0.0), (width - hd, t * height, math.pi / 2),
                         (t * width, height - hd, math.pi), (hd, t * height, -math.pi / 2)][wall]
            if fname in ("chair", "table", "lamp") and rng.random() < 0.6:  # or free standing
                x, y = float(rng.uniform(1.0, width - 1.0)), float(rng.uniform(1.0, height - 1))
                yaw = float(rng.uniform(-math.pi, math.pi))
            if _free((x, y), taken, r + 0.1):
                furniture.append(Furniture(fname, round(x, 3), round(y, 3), round(yaw, 4)))
                taken.append((x, y, r))
                break
    index = {f.name: i for i, f in enumerate(furniture)}
    n_act = max(1, int(rng.poisson(_ROOM_MEAN_ACTIVITIES[kind] - 1.0)) + 1)
    humans: list[Human] = []
    activities: list[Activity] = []
    people: list[tuple[float, float, float]] = []
    kinds = [k for k in _ROOM_ACTIVITIES[kind]
             if ACTIVITY_OBJECT[k] == "human"
             or (ACTIVITY_OBJECT[k] if not (k == "relaxing" and kind == "bedroom") else "bed")
             in index]
    for _ in range(60):
        if len(activities) >= n_act:
            break
        act = str(kinds[int(rng.integers(len(kinds)))])
        placed = _place(act, kind, furniture, index, rng, width, height)
        if placed is None:
            continue
        pair, obj_furniture = placed
        if not all(0.3 < x < width - 0.3 and 0.3 < y < height - 0.3 for x, y, _ in pair):
            continue
        near = people if act in PROXIMITY_ACTIVITIES else taken  # on / at its furniture
        if not all(_free((x, y), near, 0.35) for x, y, _ in pair):
            continue
        h0 = len(humans)
        humans += [Human(round(x, 3), round(y, 3), round(t, 4)) for x, y, t in pair]
        taken += [(x, y, 0.3) for x, y, _ in pair]
        people += [(x, y, 0.3) for x, y, _ in pair]
        obj = h0 + 1 if obj_furniture is None else obj_furniture
        activities.append(Activity(act, h0, obj))
        if len(pair) == 2 and act in ("interacting", "dancing"):
            activities.append(Activity(act, h0 + 1, h0))  # the other human interacts too
    return Scene(name or f"{kind}-{seed:03d}", kind, round(width, 3), round(height, 3),
                 tuple(furniture), tuple(humans), tuple(activities), seed)


def _place(act: str, kind: str, furniture: list[Furniture], index: dict[str, int],
           rng: np.random.Generator, width: float, height: float
           ) -> tuple[list[tuple[float, float, float]], int | None] | None:
    """The human(s) of one activity and its furniture index (None: the object is a human)."""
    if ACTIVITY_OBJECT[act] == "human":
        x, y = float(rng.uniform(1.0, width - 1.0)), float(rng.uniform(1.0, height - 1.0))
        d = float(rng.uniform(1.0, 2.0) if act == "interacting" else rng.uniform(0.8, 1.4))
        t = float(rng.uniform(-math.pi, math.pi))
        x2, y2 = x + d * math.cos(t), y + d * math.sin(t)
        return [(x, y, t), (x2, y2, t + math.pi)], None
    target = "bed" if act == "relaxing" and kind == "bedroom" else ACTIVITY_OBJECT[act]
    f = furniture[index[target]]
    out = (math.cos(f.yaw - math.pi / 2) * -1, math.sin(f.yaw - math.pi / 2) * -1)  # room side
    if act == "watching":
        d = float(rng.uniform(1.8, 3.0))
    elif act == "walking":
        d = float(rng.uniform(1.5, 3.0))
    elif act in ("reaching", "working"):
        d = f.half[1] + 0.35
    else:  # sitting, relaxing: on it, facing out
        d = 0.0
    spread = float(rng.uniform(-0.5, 0.5)) if d > 1.0 else 0.0
    dx, dy = out[0] * math.cos(spread) - out[1] * math.sin(spread), \
        out[0] * math.sin(spread) + out[1] * math.cos(spread)
    x, y = f.x + d * dx, f.y + d * dy
    facing = math.atan2(f.y - y, f.x - x) if d > 0 else math.atan2(out[1], out[0])
    return [(x, y, facing)], index[target]


def make_dataset(n: int = 112, seed: int = 0) -> list[Scene]:
    """The chapter's data set size: ``n`` rooms, half bedrooms, half living rooms."""
    if n < 2:
        raise SceneError(f"a data set needs at least 2 environments, got {n}")
    half = n // 2
    return [make_scene("bedroom", 1000 * seed + i) for i in range(half)] + \
        [make_scene("living_room", 1000 * seed + i) for i in range(n - half)]


def scene_bytes(scene: Scene) -> bytes:
    """A scene file's bytes (sorted keys: the same scene writes the same bytes)."""
    return (json.dumps(scene.to_dict(), sort_keys=True, indent=1) + "\n").encode()


def save_scene(scene: Scene, path: Path) -> Path:
    """Write one scene file (:func:`scene_bytes`)."""
    Path(path).write_bytes(scene_bytes(scene))
    return path


def check_manifest(directory: Path, manifest: Path = MANIFEST) -> int:
    """Check the scene files under ``directory`` against ``manifest``'s checksums, so a
    regenerated data set is known to be the one the experiments used; returns the number
    checked. A missing or different file is a SceneError naming it."""
    rows = [line.split() for line in Path(manifest).read_text().splitlines() if line.strip()]
    for digest, name in rows:
        path = Path(directory) / name
        if not path.is_file():
            raise SceneError(f"{path}: listed in {manifest.name} but missing (write the data "
                             f"set with `robobrain plan scenes {directory}`)")
        if hashlib.sha256(path.read_bytes()).hexdigest() != digest:
            raise SceneError(f"{path}: checksum differs from {manifest.name} (the generator "
                             f"or the file changed; regenerate it)")
    return len(rows)


def save_dataset(scenes: list[Scene], directory: Path) -> list[Path]:
    """Write each scene as ``<name>.json`` under ``directory``."""
    directory.mkdir(parents=True, exist_ok=True)
    return [save_scene(s, directory / f"{s.name}.json") for s in scenes]


def load_scene(path: Path) -> Scene:
    """A scene file back; unreadable JSON or a bad field is a SceneError naming the file."""
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise SceneError(f"scene file {path} does not exist") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise SceneError(f"scene file {path}: not readable JSON ({exc})") from None
    return Scene.from_dict(data, where=f"scene file {path}")
