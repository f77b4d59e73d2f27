"""Multimodal knowledge from pybullet_data's object and robot models (issue 14, sec. 6.3-6.5).

For every model of the reviewed mapping file (``ingest/data/pybullet_synsets.toml``: model ->
the WordNet synset it depicts) this renders a few views with pybullet's CPU renderer
(ER_TINY_RENDERER in DIRECT mode, so no GPU or display is needed), turns their depth buffers
into one point cloud, measures the meshes with trimesh and reads masses, inertia, friction and
joints from the URDF. Everything becomes ONE native feed of the source ``pybullet_data``:

    pybullet.mug  (Object: physical props)  -IsTypeOf->      mug.n.04
    mug.n.04 and pybullet.mug               -HasAppearance-> pybullet.mug.view0@<png hash> (Image)
    mug.n.04 and pybullet.mug               -Has3DShape->    pybullet.mug.cloud@<npz hash> (PointCloud)
    pybullet.mug                            -HasAttribute->  graspable | heavy | articulated | static

PNGs and npz clouds go to the media store by content key before the feed (ingest/publish.py's
path), and the synset node also lists its renders as media, so the node panel shows them.
Bytes depend only on the models, so a second ingest is a KB no-op.
"""

from __future__ import annotations

import hashlib
import io
import math
import tomllib
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ingest.publish import KBSink, Publication, Published, npz_bytes, publish

if TYPE_CHECKING:
    from engine.media import MediaStore
    from engine.runtime import Engine

__all__ = ["MAPPING_FILE", "SOURCE", "TRUST_PRIOR", "MappingError", "ModelEntry", "ModelFacts",
           "build_publication", "ingest_pybullet", "load_mapping", "measure_model",
           "urdf_physics"]

MAPPING_FILE = Path(__file__).with_name("data") / "pybullet_synsets.toml"
SOURCE = "pybullet_data"
# Models and meshes are curated by the pybullet authors, but masses/inertia are often
# placeholders (the mug's inertia is 1 kg m^2): trusted, not fully.
TRUST_PRIOR = 0.8
PNG_MIME = "image/png"
CLOUD_MIME = "application/x-npz"
HASH_CHARS = 12
MAX_CLOUD_POINTS = 2048
# Attribute rules (documented in docs/multimodal.md): "graspable" when the smallest side fits
# a 10 cm grasp (a hand, or a wide parallel gripper around a mug's body) and it lifts with a
# few kg; "heavy" is what one person would not carry with one hand; a URDF mass of 0 is
# pybullet's convention for a static (immovable) body.
GRASP_WIDTH_M = 0.10
GRASP_MASS_KG = 2.0
HEAVY_KG = 10.0


class MappingError(ValueError):
    """The mapping file (or a model it names) is unusable; the message says where."""


@dataclass(frozen=True)
class ModelEntry:
    """One reviewed line of the mapping: a pybullet_data model and the synset it depicts."""

    name: str
    urdf: str
    kind: str
    synset: str

    @property
    def handle(self) -> str:
        """The model's own node: ``pybullet.<name with underscores>``."""
        return "pybullet." + self.name.replace(" ", "_")


@dataclass(frozen=True)
class ModelFacts:
    """What was measured for one model: its props, its PNG views and its point cloud."""

    entry: ModelEntry
    props: dict[str, Any]
    attributes: tuple[str, ...]
    views: tuple[bytes, ...]
    cloud: np.ndarray
    features: tuple[np.ndarray, ...] = ()


def load_mapping(path: Path | str = MAPPING_FILE) -> list[ModelEntry]:
    """The mapping file's entries; MappingError names the entry and the field at fault."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise MappingError(f"{path}: {exc}") from None
    entries: list[ModelEntry] = []
    seen: set[str] = set()
    for i, raw in enumerate(doc.get("model", [])):
        where = f"{path} [[model]] #{i + 1}"
        missing = [k for k in ("name", "urdf", "kind", "synset") if not isinstance(raw.get(k), str)
                   or not raw[k].strip()]
        if missing:
            raise MappingError(f"{where}: missing or empty {', '.join(missing)} (each entry needs "
                               "name, urdf, kind and synset strings)")
        if raw["kind"] not in ("object", "robot"):
            raise MappingError(f"{where}: kind '{raw['kind']}' must be 'object' or 'robot'")
        parts = raw["synset"].rsplit(".", 2)
        if len(parts) != 3 or not parts[2].isdigit() or parts[1] not in "nvars":
            raise MappingError(f"{where}: synset '{raw['synset']}' is not a WordNet handle "
                               "such as 'mug.n.04'")
        if raw["name"] in seen:
            raise MappingError(f"{where}: model '{raw['name']}' is listed twice")
        seen.add(raw["name"])
        entries.append(ModelEntry(raw["name"], raw["urdf"], raw["kind"], raw["synset"]))
    if not entries:
        raise MappingError(f"{path}: no [[model]] entries")
    return entries


def data_path() -> Path:
    """pybullet_data's directory (the models ship inside the pybullet wheel's companion)."""
    import pybullet_data  # ships inside the pybullet wheel (no separate package)

    return Path(pybullet_data.getDataPath())


# -- URDF ----------------------------------------------------------------------------------
def _floats(text: str | None, n: int, default: float = 1.0) -> list[float]:
    vals = [float(v) for v in (text or "").split()]
    return vals if len(vals) == n else [default] * n


def _mesh_file(urdf: Path, filename: str) -> Path | None:
    """A mesh named in a URDF: relative to it, or a ``package://`` path under its folder."""
    name = filename.removeprefix("package://")
    for base in (urdf.parent, *urdf.parent.parents[:2]):
        for cand in (base / name, base / name.split("/", 1)[-1]):
            if cand.is_file():
                return cand
    return None


def urdf_physics(urdf: Path) -> dict[str, Any]:
    """Mass, base inertia, friction, links and joints as the URDF states them, plus the
    geometry of each link (collision preferred: it is what a planner would use)."""
    try:
        root = ET.parse(urdf).getroot()
    except (OSError, ET.ParseError) as exc:
        raise MappingError(f"cannot read the URDF {urdf}: {exc}") from None
    links = root.findall("link")
    mass = 0.0
    inertia: list[float] | None = None
    friction: float | None = None
    geoms: list[tuple[str, Any]] = []
    for link in links:
        inertial = link.find("inertial")
        if inertial is not None:
            m = inertial.find("mass")
            mass += float(m.get("value", 0.0)) if m is not None else 0.0
            it = inertial.find("inertia")
            if inertia is None and it is not None:
                inertia = [float(it.get(k, 0.0)) for k in ("ixx", "iyy", "izz")]
        lf = link.find("contact/lateral_friction")
        if friction is None and lf is not None:
            friction = float(lf.get("value", 0.0))
        shapes = link.findall("collision/geometry") or link.findall("visual/geometry")
        for geom in shapes:
            for child in geom:
                if child.tag == "mesh":
                    geoms.append(("mesh", (child.get("filename", ""),
                                           _floats(child.get("scale"), 3))))
                elif child.tag == "box":
                    geoms.append(("box", _floats(child.get("size"), 3, 0.0)))
                elif child.tag == "cylinder":
                    geoms.append(("cylinder", (float(child.get("radius", 0)),
                                               float(child.get("length", 0)))))
                elif child.tag == "sphere":
                    geoms.append(("sphere", float(child.get("radius", 0))))
    joints = root.findall("joint")
    types: dict[str, int] = {}
    for j in joints:
        types[j.get("type", "?")] = types.get(j.get("type", "?"), 0) + 1
    movable = sum(n for t, n in types.items() if t not in ("fixed", "?"))
    return {"mass_kg": round(mass, 6), "inertia_diag": inertia, "lateral_friction": friction,
            "links": len(links), "joints": len(joints), "joint_types": dict(sorted(types.items())),
            "movable_joints": movable, "_geoms": geoms}


def mesh_volume(urdf: Path, geoms: Sequence[tuple[str, Any]]) -> tuple[float, str]:
    """Summed volume of a model's link shapes (m^3) and how it was found: a watertight mesh's
    own volume, else its convex hull's (an upper bound), primitives exactly."""
    import trimesh

    total, methods = 0.0, set()
    for kind, spec in geoms:
        if kind == "box":
            total += spec[0] * spec[1] * spec[2]
            methods.add("primitive")
        elif kind == "cylinder":
            total += math.pi * spec[0] ** 2 * spec[1]
            methods.add("primitive")
        elif kind == "sphere":
            total += 4 / 3 * math.pi * spec ** 3
            methods.add("primitive")
        else:
            filename, scale = spec
            file = _mesh_file(urdf, filename)
            if file is None:
                methods.add("missing mesh")
                continue
            try:
                mesh = trimesh.load(file, force="mesh", process=True)
            except Exception as exc:  # trimesh raises many kinds on a bad file
                raise MappingError(f"cannot read the mesh {file} of {urdf.name}: {exc}") from None
            factor = abs(scale[0] * scale[1] * scale[2])
            if mesh.is_watertight and mesh.volume > 0:
                total += float(mesh.volume) * factor
                methods.add("mesh")
            else:
                total += float(mesh.convex_hull.volume) * factor
                methods.add("convex hull")
    return total, "+".join(sorted(methods)) or "none"


# -- rendering -----------------------------------------------------------------------------
def _matrix(m: Sequence[float]) -> np.ndarray:
    return np.asarray(m, dtype=np.float64).reshape(4, 4).T  # pybullet is column-major


def render_model(urdf: Path, *, size: int = 128, views: int = 4,
                 angles: Sequence[tuple[float, float]] | None = None
                 ) -> tuple[list[bytes], np.ndarray, list[float], list[np.ndarray]]:
    """PNG renders from ``views`` yaw angles (or the given (yaw, pitch) degrees), the point
    cloud their depth buffers give (world frame, object pixels only, at most
    MAX_CLOUD_POINTS), the model's AABB extents (m) and each view's appearance descriptor
    (ingest/image_features.py)."""
    import pybullet as p
    from PIL import Image

    from ingest.image_features import describe

    cid = p.connect(p.DIRECT)
    try:
        try:
            body = p.loadURDF(str(urdf), useFixedBase=True, physicsClientId=cid)
        except p.error as exc:
            raise MappingError(f"pybullet cannot load {urdf}: {exc}") from None
        lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        for link in range(-1, p.getNumJoints(body, physicsClientId=cid)):
            a, b = p.getAABB(body, link, physicsClientId=cid)
            lo, hi = np.minimum(lo, a), np.maximum(hi, b)
        extent = hi - lo
        center = (lo + hi) / 2
        dist = 1.0 * float(np.linalg.norm(extent)) + 0.05
        proj = p.computeProjectionMatrixFOV(50, 1.0, dist / 20, dist * 4)
        pngs: list[bytes] = []
        points: list[np.ndarray] = []
        features: list[np.ndarray] = []
        cameras = angles or [(45 + 360 * k / views, -25.0) for k in range(views)]
        for yaw, pitch in cameras:
            view = p.computeViewMatrixFromYawPitchRoll(center.tolist(), dist, yaw, pitch, 0, 2)
            _, _, rgb, depth, seg = p.getCameraImage(size, size, view, proj,
                                                     renderer=p.ER_TINY_RENDERER,
                                                     physicsClientId=cid)
            rgb = np.asarray(rgb, dtype=np.uint8).reshape(size, size, 4)[:, :, :3]
            mask = np.asarray(seg).reshape(size, size) >= 0
            features.append(describe(rgb, mask))
            buf = io.BytesIO()
            Image.fromarray(rgb, "RGB").save(buf, format="PNG", optimize=False)
            pngs.append(buf.getvalue())
            points.append(_unproject(np.asarray(depth, np.float64).reshape(size, size),
                                     mask, _matrix(proj) @ _matrix(view)))
    finally:
        p.disconnect(cid)
    cloud = np.concatenate(points) if points else np.zeros((0, 3))
    if len(cloud) > MAX_CLOUD_POINTS:  # even stride: the same cloud every run
        cloud = cloud[np.linspace(0, len(cloud) - 1, MAX_CLOUD_POINTS).astype(int)]
    return pngs, cloud.astype(np.float32), [round(float(e), 4) for e in extent], features


def _unproject(depth: np.ndarray, mask: np.ndarray, proj_view: np.ndarray) -> np.ndarray:
    """World points of the masked pixels of an OpenGL depth buffer."""
    h, w = depth.shape
    rows, cols = np.nonzero(mask)
    if not len(rows):
        return np.zeros((0, 3))
    ndc = np.stack([(2 * cols + 1) / w - 1, 1 - (2 * rows + 1) / h,
                    2 * depth[rows, cols] - 1, np.ones(len(rows))])
    world = np.linalg.inv(proj_view) @ ndc
    return (world[:3] / world[3]).T


# -- facts -> feed -------------------------------------------------------------------------
def measure_model(entry: ModelEntry, *, root: Path | None = None, size: int = 128,
                  views: int = 4) -> ModelFacts:
    """Render, measure and read one model; MappingError when its URDF is missing."""
    urdf = (root or data_path()) / entry.urdf
    if not urdf.is_file():
        raise MappingError(f"model '{entry.name}': {urdf} does not exist (fix 'urdf' in "
                           f"{MAPPING_FILE.name})")
    phys = urdf_physics(urdf)
    volume, method = mesh_volume(urdf, phys.pop("_geoms"))
    pngs, cloud, bbox, features = render_model(urdf, size=size, views=views)
    attributes = []
    if phys["movable_joints"] > 0:
        attributes.append("articulated")
    if phys["mass_kg"] >= HEAVY_KG:
        attributes.append("heavy")
    if phys["mass_kg"] == 0:
        attributes.append("static")
    elif (entry.kind == "object" and min(bbox) <= GRASP_WIDTH_M
            and phys["mass_kg"] <= GRASP_MASS_KG):
        attributes.append("graspable")
    props = {"model": entry.urdf, "kind": entry.kind, **phys, "bbox_m": bbox,
             "volume_m3": round(volume, 8), "volume_method": method,
             "views": len(pngs), "cloud_points": int(len(cloud))}
    return ModelFacts(entry, props, tuple(attributes), tuple(pngs), cloud, tuple(features))


def _key(blob: bytes) -> str:
    return hashlib.sha256(blob).hexdigest()


def build_publication(facts: Iterable[ModelFacts]) -> Publication:
    """The one native feed of all measured models, with its media (key -> bytes, MIME)."""
    nodes: dict[str, dict[str, Any]] = {}
    edges: list[dict[str, Any]] = []
    media: dict[str, bytes] = {}
    mime: dict[str, str] = {}
    handles: list[str] = []
    for f in facts:
        e = f.entry
        obj = {"ref": e.handle, "handle": e.handle, "type": "Object", "name": e.name,
               "props": dict(f.props), "media": []}
        synset = nodes.setdefault(e.synset, {"ref": e.synset, "handle": e.synset,
                                             "media": []})
        nodes[e.handle] = obj
        handles.append(e.handle)
        edges.append({"src": e.handle, "type": "IsTypeOf", "dst": e.synset})
        for i, png in enumerate(f.views):
            key = _key(png)
            media[key], mime[key] = png, PNG_MIME
            h = f"{e.handle}.view{i}@{key[:HASH_CHARS]}"
            nodes[h] = {"ref": h, "handle": h, "type": "Image", "name": f"{e.name} view {i}",
                        "props": {"view": i, "views": len(f.views), "model": e.urdf,
                                  "renderer": "pybullet ER_TINY_RENDERER", "media_key": key},
                        "media": [{"key": key, "mime": PNG_MIME}]}
            for ref in (obj, synset):
                ref["media"].append({"key": key, "mime": PNG_MIME})
            edges += [{"src": src, "type": "HasAppearance", "dst": h} for src in (e.synset, e.handle)]
            if i < len(f.features):
                _add_feature(nodes, edges, media, mime, e, h, i, f.features[i])
        blob = npz_bytes({"points": f.cloud})
        key = _key(blob)
        media[key], mime[key] = blob, CLOUD_MIME
        h = f"{e.handle}.cloud@{key[:HASH_CHARS]}"
        nodes[h] = {"ref": h, "handle": h, "type": "PointCloud", "name": f"{e.name} point cloud",
                    "props": {"points": int(len(f.cloud)), "frame": "world, model at origin",
                              "units": "m", "model": e.urdf, "media_key": key},
                    "media": [{"key": key, "mime": CLOUD_MIME, "show": False}]}
        edges += [{"src": src, "type": "Has3DShape", "dst": h} for src in (e.synset, e.handle)]
        for attr in f.attributes:
            nodes.setdefault(attr, {"ref": attr, "handle": attr, "type": "Attribute",
                                    "name": attr})
            edges.append({"src": e.handle, "type": "HasAttribute", "dst": attr})
    for n in nodes.values():
        if not n.get("media"):
            n.pop("media", None)
    feed = {"source": SOURCE, "source_url": "https://github.com/bulletphysics/bullet3/tree/"
            "master/examples/pybullet/gym/pybullet_data", "feed_type": "Object Models",
            "nodes": list(nodes.values()), "edges": edges,
            "props": {"models": len(handles), "mapping": MAPPING_FILE.name}}
    return Publication(SOURCE, TRUST_PRIOR, feed, media, tuple(handles), mime)


def _add_feature(nodes: dict[str, dict[str, Any]], edges: list[dict[str, Any]],
                 media: dict[str, bytes], mime: dict[str, str], e: ModelEntry, image: str,
                 view: int, vector: np.ndarray) -> None:
    """A view's descriptor as a DeepFeature node (npz media ``vector``): image UsesFeature it."""
    from ingest.image_features import DESCRIPTOR

    blob = npz_bytes({"vector": vector})
    key = _key(blob)
    media[key], mime[key] = blob, CLOUD_MIME
    h = f"{e.handle}.view{view}.feature@{key[:HASH_CHARS]}"
    nodes[h] = {"ref": h, "handle": h, "type": "DeepFeature",
                "name": f"{e.name} view {view} appearance",
                "props": {"descriptor": DESCRIPTOR, "dims": int(vector.size), "view": view,
                          "model": e.urdf, "media_key": key},
                "media": [{"key": key, "mime": CLOUD_MIME, "show": False}]}
    edges.append({"src": image, "type": "UsesFeature", "dst": h})


def ingest_pybullet(engine: Engine, media: MediaStore, *, names: Sequence[str] | None = None,
                    size: int = 128, views: int = 4, apply: bool = False,
                    progress: Callable[[ModelEntry], None] | None = None,
                    mapping: Path | str = MAPPING_FILE) -> Published:
    """Measure the mapped models (all, or those in ``names``) and submit their one feed
    through the KB, media first; ``apply`` drains the queue here (the CLI drains with its
    progress bar instead). Unknown names raise MappingError before anything is stored."""
    entries = load_mapping(mapping)
    if names:
        known = {e.name: e for e in entries}
        names = list(dict.fromkeys(names))  # a model named twice is measured once
        unknown = [n for n in names if n not in known]
        if unknown:
            raise MappingError(f"unknown model(s) {', '.join(unknown)}; the mapping lists: "
                               + ", ".join(known))
        entries = [known[n] for n in names]
    if size < 16 or size > 512 or views < 1 or views > 16:
        raise MappingError(f"size {size} / views {views} out of range (16..512 px, 1..16 views)")
    facts = []
    for entry in entries:
        facts.append(measure_model(entry, size=size, views=views))
        if progress is not None:
            progress(entry)
    return publish(build_publication(facts), KBSink(engine, media, apply=apply))
