"""Object sets: which meshes a task may draw, and what the metrics need to know about them.

A folder of objects is in the format of ``assets/ycb``: one sub-folder per object with a
``model.urdf`` whose link frame is the centre of mass, and an ``objects.json`` index. The
index may omit ``symmetry``; such objects count as having none.
"""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

ASSETS = Path(__file__).resolve().parents[1] / "assets"
YCB_DIR = ASSETS / "ycb"

#: Planar rotational symmetry order: 1 = none, 2 = 2-fold, 4 = 4-fold, 0 = continuous.
SYMMETRY_ORDERS = {"none": 1, "2-fold": 2, "4-fold": 4, "continuous": 0}

#: Fixed split of the vendored YCB objects. Test objects are never used for training.
TEST_OBJECTS = (
    "005_tomato_soup_can",
    "018_plum",
    "031_spoon",
    "038_padlock",
    "043_phillips_screwdriver",
    "056_tennis_ball",
    "061_foam_brick",
    "077_rubiks_cube",
)

#: Objects left out of every task set, with the measured reason: ``python tools/grasp_trial.py``
#: (4 oracle top-down grasps per object, alone on the table, random yaw).
_NO_JAW_FIT = "no top-down jaw span <= 7.2 cm anywhere on it: 0/4 plans"
EXCLUDED_OBJECTS: dict[str, str] = {
    "003_cracker_box": _NO_JAW_FIT + " (thinnest side 7.2 cm)",
    "008_pudding_box": _NO_JAW_FIT + " (lies flat, 9 x 14 cm)",
    "009_gelatin_box": _NO_JAW_FIT + " (lies flat, 8.9 x 10.1 cm)",
    "024_bowl": _NO_JAW_FIT + " (16 cm; would need a rim grasp)",
    "025_mug": _NO_JAW_FIT + " (9.2 cm body; would need a rim grasp)",
    "026_sponge": _NO_JAW_FIT + " (lies flat, 7.9 x 11.2 cm)",
    "042_adjustable_wrench": "1.5 cm thick: 1/4 grasps held (fingertips cannot get under its edge)",
    "062_dice": "1.7 cm cube: 0/4 grasps held (fingertips cannot reach low enough)",
    # Measured with the oracle on rot, seed 0 (``declutter eval --setting rot --agent oracle``):
    "006_mustard_bottle": (
        "19 cm tall on a 5.8 cm base, the wrist flange tips it over when working beside it, and lying"
        " down it has no top-down jaw span <= 7.2 cm (0 plans): the unfinished object in 13 of 15"
        " failed episodes examined"
    ),
}


class ObjectSetError(ValueError):
    """Raised for an object folder or set name that cannot be used."""


@dataclass(frozen=True)
class ObjectModel:
    """One rigid object: where its URDF is and the facts that sampling and metrics need."""

    name: str
    urdf: Path
    size: tuple[float, float, float]  # tight visual AABB in the link frame, metres
    origin_height: float  # height of the link origin above the support when resting
    symmetry: str = "none"
    mass: float = 0.1

    @property
    def symmetry_order(self) -> int:
        return SYMMETRY_ORDERS[self.symmetry]

    def collision_points(self) -> np.ndarray:
        """Vertices of the collision mesh in the link frame (privileged: oracle use only)."""
        return _collision_points(self.urdf)

    @property
    def footprint_radius(self) -> float:
        """Radius of the disc that covers the object's footprint at any yaw."""
        return 0.5 * (self.size[0] ** 2 + self.size[1] ** 2) ** 0.5


def load_object_folder(folder: str | Path) -> list[ObjectModel]:
    """Read ``objects.json`` of ``folder``, or find every ``*/model.urdf`` if it has none."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ObjectSetError(f"objects folder does not exist: {folder}")
    index = folder / "objects.json"
    models: list[ObjectModel] = []
    if index.is_file():
        try:
            entries = json.loads(index.read_text())["objects"]
        except (json.JSONDecodeError, KeyError, TypeError) as exc:
            raise ObjectSetError(f"{index} is not a valid objects index: {exc}") from None
        for e in entries:
            urdf = folder / e["urdf"]
            if not urdf.is_file():
                continue
            symmetry = e.get("symmetry", "none")
            if symmetry not in SYMMETRY_ORDERS:
                raise ObjectSetError(f"{e['name']}: unknown symmetry {symmetry!r}")
            models.append(
                ObjectModel(
                    name=e["name"],
                    urdf=urdf,
                    size=tuple(float(x) for x in e["aabb_m"]),
                    origin_height=float(e["origin_height_m"]),
                    symmetry=symmetry,
                    mass=float(e.get("mass_kg", 0.1)),
                )
            )
    else:
        for urdf in sorted(folder.glob("*/model.urdf")):
            models.append(_model_from_urdf(urdf))
    if not models:
        raise ObjectSetError(f"no valid object URDF found in {folder}")
    return models


def _model_from_urdf(urdf: Path) -> ObjectModel:
    """Measure size and resting height from the collision geometry when no index exists."""
    import pybullet as pb
    from pybullet_utils.bullet_client import BulletClient

    client = BulletClient(connection_mode=pb.DIRECT)
    try:
        body = client.loadURDF(str(urdf))
    except pb.error:
        client.disconnect()
        raise ObjectSetError(f"cannot load {urdf}") from None
    lo, hi = client.getAABB(body)
    client.disconnect()
    margin = 0.004
    size = tuple(float(h - lo_ - 2 * margin) for lo_, h in zip(lo, hi))
    return ObjectModel(name=urdf.parent.name, urdf=urdf, size=size, origin_height=-lo[2] - margin)


def resolve_objects(spec: str | Path) -> list[ObjectModel]:
    """``train``, ``test`` or ``all`` of the vendored YCB set, or any folder in that format."""
    if str(spec) in ("train", "test", "all"):
        models = [m for m in load_object_folder(YCB_DIR) if m.name not in EXCLUDED_OBJECTS]
        if spec == "train":
            return [m for m in models if m.name not in TEST_OBJECTS]
        if spec == "test":
            return [m for m in models if m.name in TEST_OBJECTS]
        return models
    return load_object_folder(spec)


@lru_cache(maxsize=256)
def _collision_points(urdf: Path) -> np.ndarray:
    root = ET.parse(urdf).getroot()
    coll = root.find(".//collision")
    if coll is None:
        raise ObjectSetError(f"{urdf} has no collision geometry")
    origin = coll.find("origin")
    offset = np.array([float(v) for v in origin.get("xyz", "0 0 0").split()]) if origin is not None else np.zeros(3)
    mesh = coll.find(".//mesh")
    if mesh is None:
        lo, hi = np.array([-0.02] * 3), np.array([0.02] * 3)
        return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    scale = np.array([float(v) for v in mesh.get("scale", "1 1 1").split()])
    text = (urdf.parent / mesh.get("filename")).read_text()
    verts = np.array([[float(v) for v in m.split()[:3]] for m in re.findall(r"^v\s+(.+)$", text, flags=re.M)])
    faces = [[int(c.split("/")[0]) - 1 for c in m.split()[:3]] for m in re.findall(r"^f\s+(.+)$", text, flags=re.M)]
    points = verts
    if faces:
        # Surface samples (about one per 3 mm^2 capped), so flat faces are covered, not only corners.
        tri = verts[np.array(faces)]
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        n = int(min(6000, max(500, area.sum() / 3e-6)))
        rng = np.random.default_rng(0)
        idx = rng.choice(len(tri), size=n, p=area / area.sum())
        r1, r2 = rng.random((2, n, 1))
        s1 = np.sqrt(r1)
        samples = (1 - s1) * tri[idx, 0] + s1 * (1 - r2) * tri[idx, 1] + s1 * r2 * tri[idx, 2]
        points = np.concatenate([verts, samples])
    return points * scale + offset
