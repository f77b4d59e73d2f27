"""Objects, attributes and tasks of the manipulation world (dissertation Table 2.1).

Plain data, no pybullet: the features, the planner and the attribute feed all read the same
catalog, so an object's ground-truth attributes live in one place.
"""

from __future__ import annotations

from dataclasses import dataclass

#: The M = 6 binary attributes of section 2.5.1, in the order of the published TPP arrays
#: (docs/learners.md): phi_O and w_O are indexed [env attribute, object attribute, phi_oo].
ATTRIBUTES: tuple[str, ...] = ("heavy", "fragile", "sharp", "hot", "liquid", "electronic")

#: Task classes of Table 2.1.
TASK_CLASSES: tuple[str, ...] = ("manipulation", "environment", "human")


@dataclass(frozen=True)
class ObjectSpec:
    """One household / grocery object: its shape in pybullet and its true attributes.

    ``shape`` is ``urdf`` (a pybullet_data model, ``urdf`` path, ``scale``) or a primitive:
    ``box`` (half extents), ``cylinder`` (radius, height), ``ellipsoid`` (semi-axes).
    """

    name: str
    attributes: frozenset[str]
    shape: str
    size: tuple[float, ...] = ()
    urdf: str = ""
    scale: float = 1.0
    rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)
    #: radius of a disk that covers the object's footprint on the table, any yaw (m)
    footprint: float = 0.0


def _obj(name: str, attrs: str, shape: str, size: tuple[float, ...] = (), urdf: str = "",
         scale: float = 1.0, rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0),
         footprint: float = 0.0) -> ObjectSpec:
    if not footprint:
        footprint = {"box": lambda: (size[0] ** 2 + size[1] ** 2) ** 0.5,
                     "ellipsoid": lambda: max(size[0], size[1])}.get(shape, lambda: size[0])()
    return ObjectSpec(name, frozenset(attrs.split()), shape, size, urdf, scale, rgba, footprint)


#: Every object the world can place, by name (the name is also its graph handle).
CATALOG: dict[str, ObjectSpec] = {o.name: o for o in (
    _obj("mug", "liquid hot", "urdf", urdf="objects/mug.urdf", footprint=0.1),
    _obj("tray", "", "urdf", urdf="tray/traybox.urdf", scale=0.35, footprint=0.15),
    _obj("duck", "", "urdf", urdf="duck_vhacd.urdf", footprint=0.08),
    _obj("teddy", "", "urdf", urdf="teddy_vhacd.urdf", footprint=0.12),
    _obj("lego", "", "urdf", urdf="lego/lego.urdf", scale=1.5, footprint=0.04),
    _obj("soccer_ball", "", "urdf", urdf="soccerball.urdf", scale=0.11, footprint=0.06),
    _obj("knife", "sharp", "box", (0.11, 0.012, 0.004), rgba=(0.8, 0.8, 0.85, 1)),
    _obj("scissors", "sharp", "box", (0.08, 0.03, 0.006), rgba=(0.9, 0.3, 0.2, 1)),
    _obj("egg", "fragile", "ellipsoid", (0.022, 0.022, 0.03), rgba=(0.95, 0.9, 0.75, 1)),
    _obj("vase", "fragile", "cylinder", (0.045, 0.18), rgba=(0.3, 0.5, 0.9, 1)),
    _obj("glass", "fragile liquid", "cylinder", (0.032, 0.11), rgba=(0.6, 0.8, 1.0, 0.8)),
    _obj("bottle", "liquid", "cylinder", (0.033, 0.2), rgba=(0.2, 0.7, 0.3, 1)),
    _obj("kettle", "heavy hot liquid", "cylinder", (0.07, 0.15), rgba=(0.3, 0.3, 0.3, 1)),
    _obj("laptop", "electronic fragile", "box", (0.15, 0.1, 0.012), rgba=(0.2, 0.2, 0.25, 1)),
    _obj("phone", "electronic", "box", (0.035, 0.07, 0.006), rgba=(0.1, 0.1, 0.1, 1)),
    _obj("brick", "heavy", "box", (0.1, 0.05, 0.035), rgba=(0.7, 0.3, 0.2, 1)),
    _obj("cereal", "", "box", (0.035, 0.09, 0.12), rgba=(0.9, 0.7, 0.2, 1)),
)}

#: The human of human-centric tasks: a capsule beside the table. For phi_O it is one more
#: environment object; it counts as ``fragile`` (a person must not be hit or cut).
HUMAN = _obj("human", "fragile", "capsule", (0.18, 1.1), rgba=(0.85, 0.65, 0.55, 1))


@dataclass(frozen=True)
class Task:
    """A task of one class: what may be held and what the environment is drawn from."""

    task_class: str
    description: str
    held: tuple[str, ...]
    environment: tuple[str, ...]
    human: bool


#: Table 2.1's three classes, with their examples from issue 10 / section 2.6.
TASKS: dict[str, Task] = {t.task_class: t for t in (
    Task("manipulation", "move a glass of water (or a fragile object) upright across the table",
         held=("glass", "mug", "bottle", "kettle", "egg", "vase"),
         environment=("tray", "duck", "teddy", "lego", "cereal", "brick", "soccer_ball"),
         human=False),
    Task("environment", "move a knife (or a heavy object) near electronics and fragile things",
         held=("knife", "scissors", "brick", "kettle", "mug"),
         environment=("laptop", "phone", "vase", "egg", "glass", "tray", "cereal"),
         human=False),
    Task("human", "move a sharp object past a human",
         held=("knife", "scissors", "mug", "kettle", "egg"),
         environment=("tray", "cereal", "duck", "lego", "phone", "teddy"),
         human=True),
)}


def attribute_vector(attrs: frozenset[str] | set[str] | tuple[str, ...]) -> tuple[int, ...]:
    """The binary vector l = [l^1 .. l^M] of section 2.5.1, in ATTRIBUTES order."""
    unknown = set(attrs) - set(ATTRIBUTES)
    if unknown:
        raise ValueError(f"unknown attribute(s) {sorted(unknown)}; known: {list(ATTRIBUTES)}")
    return tuple(int(a in attrs) for a in ATTRIBUTES)


def attribute_feed(source: str = "planners.manipulation") -> dict[str, object]:
    """A native feed of the world's ``object -HasAttribute-> attribute`` edges.

    The planner reads attributes only through RQL, so a deployment submits this feed (the
    CLI's ``--seed-attributes`` does) the way any partner would; handles follow
    docs/learners.md (attribute handle = its name, type Attribute).
    """
    objects = [*CATALOG.values(), HUMAN]
    nodes: list[dict[str, object]] = [
        {"handle": a, "name": a, "type": "Attribute"} for a in ATTRIBUTES]
    nodes += [{"handle": o.name, "name": o.name, "type": "Object"} for o in objects]
    edges = [{"src": o.name, "type": "HasAttribute", "dst": a}
             for o in objects for a in ATTRIBUTES if a in o.attributes]
    return {"source": source, "source_version": "1", "feed_type": "Object Attributes",
            "nodes": nodes, "edges": edges}
