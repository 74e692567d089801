"""Vendor the YCB objects from ``../shared/ycb`` into ``src/declutter/assets/ycb``.

Why: the 16k-triangle scans make TinyRenderer slow. Each visual mesh is decimated
(quadric collapse, fast-simplification) to about 2k triangles; texture coordinates are
carried over from the nearest original vertex, keeping one UV island per face. The
collision meshes, URDFs, textures and the attribution are copied unchanged.

Usage: python tools/vendor_ycb.py [--source ../shared/ycb] [--faces 2000]
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import fast_simplification
import numpy as np
import trimesh
from scipy.spatial import cKDTree

ROOT = Path(__file__).resolve().parents[1]
DEST = ROOT / "src" / "declutter" / "assets" / "ycb"

#: Planar rotational symmetry of each object's footprint and shape (texture ignored), used by
#: the rotation-error metric. Objects not listed have none.
SYMMETRY = {
    "003_cracker_box": "2-fold",
    "004_sugar_box": "2-fold",
    "005_tomato_soup_can": "continuous",
    "008_pudding_box": "2-fold",
    "009_gelatin_box": "2-fold",
    "012_strawberry": "continuous",
    "013_apple": "continuous",
    "015_peach": "continuous",
    "017_orange": "continuous",
    "018_plum": "continuous",
    "024_bowl": "continuous",
    "026_sponge": "2-fold",
    "055_baseball": "continuous",
    "056_tennis_ball": "continuous",
    "058_golf_ball": "continuous",
    "061_foam_brick": "2-fold",
    "062_dice": "4-fold",
    "065-a_cups": "continuous",
    "077_rubiks_cube": "4-fold",
}


def read_obj(path: Path):
    v, vt, faces = [], [], []
    for line in path.read_text().splitlines():
        if line.startswith("v "):
            v.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("vt "):
            vt.append([float(x) for x in line.split()[1:3]])
        elif line.startswith("f "):
            corners = [c.split("/") for c in line.split()[1:4]]
            faces.append([(int(c[0]) - 1, int(c[1]) - 1) for c in corners])
    return np.array(v), np.array(vt), np.array(faces)  # faces: (F, 3, 2) position/uv index


def decimate(v, vt, faces, target_faces: int):
    tri = faces[:, :, 0]
    mesh = trimesh.Trimesh(v, tri, process=True)  # merges duplicate positions
    ratio = max(0.0, 1.0 - target_faces / len(mesh.faces))
    pts, new_tri = fast_simplification.simplify(mesh.vertices, mesh.faces, target_reduction=ratio)
    # UV candidates of each original position vertex (several at texture seams).
    uv_of_vertex: dict[int, list[int]] = {}
    for f in faces:
        for pi, ti in f:
            uv_of_vertex.setdefault(int(pi), [])
            if ti not in uv_of_vertex[int(pi)]:
                uv_of_vertex[int(pi)].append(int(ti))
    tree = cKDTree(v)
    _, nearest = tree.query(pts)
    out_uv, out_faces = [], []
    for face in new_tri:
        cands = [uv_of_vertex[int(nearest[i])] for i in face]
        ref = vt[cands[0][0]]
        corner_uv = []
        for c in cands:
            best = min(c, key=lambda t: float(np.sum((vt[t] - ref) ** 2)))
            corner_uv.append(len(out_uv))
            out_uv.append(vt[best])
        out_faces.append(list(zip(face.tolist(), corner_uv)))
    normals = trimesh.Trimesh(pts, new_tri, process=False).vertex_normals
    return pts, np.array(out_uv), normals, out_faces


def write_obj(path: Path, pts, uv, normals, faces) -> None:
    lines = ["mtllib textured.mtl", "usemtl material_0"]
    lines += [f"v {p[0]:.5f} {p[1]:.5f} {p[2]:.5f}" for p in pts]
    lines += [f"vt {t[0]:.5f} {t[1]:.5f}" for t in uv]
    lines += [f"vn {n[0]:.4f} {n[1]:.4f} {n[2]:.4f}" for n in normals]
    for f in faces:
        lines.append("f " + " ".join(f"{p + 1}/{t + 1}/{p + 1}" for p, t in f))
    tmp = path.with_suffix(".tmp")
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--source", type=Path, default=ROOT.parent / "shared" / "ycb")
    parser.add_argument("--faces", type=int, default=2000)
    args = parser.parse_args()
    meta = json.loads((args.source / "objects.json").read_text())
    DEST.mkdir(parents=True, exist_ok=True)
    for name in ["ATTRIBUTION.md", "LICENSE-elpis-lab-ycb_dataset-MIT.txt", "README.md"]:
        shutil.copy(args.source / name, DEST / name)
    for obj in meta["objects"]:
        obj["symmetry"] = SYMMETRY.get(obj["name"], "none")
    (DEST / "objects.json").write_text(json.dumps(meta, indent=1) + "\n")
    for obj in meta["objects"]:
        src, dst = args.source / obj["name"], DEST / obj["name"]
        dst.mkdir(exist_ok=True)
        for name in ["model.urdf", "collision.obj", "texture_map.jpg", "textured.mtl"]:
            shutil.copy(src / name, dst / name)
        v, vt, faces = read_obj(src / "textured.obj")
        pts, uv, normals, new_faces = decimate(v, vt, faces, args.faces)
        write_obj(dst / "textured.obj", pts, uv, normals, new_faces)
        print(f"{obj['name']}: {len(faces)} -> {len(new_faces)} triangles")
    with open(DEST / "ATTRIBUTION.md", "a") as fh:
        fh.write(
            "\n\nFurther change in this project: visual meshes (`textured.obj`) decimated to about "
            f"{args.faces} triangles with fast-simplification by `tools/vendor_ycb.py`; "
            "texture coordinates transferred from the nearest original vertex.\n"
        )


if __name__ == "__main__":
    main()
