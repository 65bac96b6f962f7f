"""Convert the MakeHuman CC0 base mesh into the package's default body.

Reads ``base.obj``, ``basemesh_vertex_groups.json``, ``rig.cmu_mb.json`` and
``weights.cmu_mb.json`` from a MakeHuman/MPFB2 data folder and writes
``body_models/data/default_body.npz`` with the arrays listed in
``docs/architecture.md``:

- body vertices 0..13379 only, decimetres -> millimetres, Y up -> Z up
  (rotated +90 degrees about X, so the body faces -Y with its left at +X),
  feet on Z = 0 and the pelvis joint centre above the origin;
- faces restricted to body vertices, quads split into triangles;
- the 31 CMU-MB rig bones (names, parents, heads, tails from the joint cubes
  or the vertex means of the rig's ``MEAN`` strategy);
- skin weights: the 4 largest rig-bone weights per vertex, renormalised;
- the joint cube centres.

Run once from the repository root::

    python tools/build_default_body.py --source ../shared/data/makehuman_mpfb2 \
        --out body_models/data/default_body.npz
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

N_BODY_VERTICES = 13380  # vertices 0..13379 are the body, the rest helper geometry
DM_TO_MM = 100.0
N_INFLUENCES = 4


def read_obj(path: Path) -> tuple[np.ndarray, list[list[int]]]:
    """Vertices (N, 3) float64 and faces (lists of 0-based vertex indices) of an OBJ."""
    vertices = []
    faces = []
    with open(path, encoding="utf-8") as stream:
        for line in stream:
            if line.startswith("v "):
                vertices.append([float(x) for x in line.split()[1:4]])
            elif line.startswith("f "):
                faces.append([int(tok.split("/")[0]) - 1 for tok in line.split()[1:]])
    return np.asarray(vertices, dtype=np.float64), faces


def triangulate(faces: list[list[int]], n_vertices: int) -> np.ndarray:
    """Fan-triangulate the faces whose vertices are all below ``n_vertices``."""
    triangles = []
    for face in faces:
        if max(face) >= n_vertices:
            continue
        for k in range(1, len(face) - 1):
            triangles.append((face[0], face[k], face[k + 1]))
    return np.asarray(triangles, dtype=np.int32)


def group_indices(groups: dict, name: str) -> np.ndarray:
    """Vertex indices of a group given as inclusive [start, end] ranges."""
    return np.concatenate([np.arange(a, b + 1) for a, b in groups[name]])


def to_world_mm(points_dm: np.ndarray) -> np.ndarray:
    """MakeHuman (dm, Y up, facing +Z) -> mm, Z up, facing -Y: +90 degrees about X."""
    p = np.asarray(points_dm, dtype=np.float64) * DM_TO_MM
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1)


def bone_end(spec: dict, cube_centres: dict[str, np.ndarray], vertices: np.ndarray) -> np.ndarray:
    """Position of a bone head or tail from its rig strategy (CUBE, MEAN or VERTEX)."""
    strategy = spec["strategy"]
    if strategy == "CUBE":
        return cube_centres[spec["cube_name"]]
    if strategy == "MEAN":
        if "vertex_indices" in spec:
            return vertices[np.asarray(spec["vertex_indices"])].mean(axis=0)
        return np.mean([cube_centres[name] for name in spec["cube_names"]], axis=0)
    if strategy == "VERTEX":
        return vertices[int(spec["vertex_index"])]
    raise ValueError(f"rig bone end: expected strategy CUBE, MEAN or VERTEX, got {strategy!r}")


def build(source: Path) -> dict[str, np.ndarray]:
    """All arrays of ``default_body.npz`` from a MakeHuman/MPFB2 folder."""
    all_vertices, obj_faces = read_obj(source / "base.obj")
    groups = json.loads((source / "basemesh_vertex_groups.json").read_text())
    rig = json.loads((source / "rig.cmu_mb.json").read_text())
    weights = json.loads((source / "weights.cmu_mb.json").read_text())["weights"]

    world = to_world_mm(all_vertices)
    joint_names = sorted(name for name in groups if name.startswith("joint-"))
    cube_centres = {name: world[group_indices(groups, name)].mean(axis=0) for name in joint_names}

    # Feet on the floor, pelvis joint above the origin.
    body = world[:N_BODY_VERTICES]
    offset = np.array([-cube_centres["joint-pelvis"][0], -cube_centres["joint-pelvis"][1], -body[:, 2].min()])
    world = world + offset
    body = world[:N_BODY_VERTICES]
    cube_centres = {name: centre + offset for name, centre in cube_centres.items()}

    faces = triangulate(obj_faces, N_BODY_VERTICES)

    bone_names = sorted(rig)  # deterministic order, parents looked up by name
    index = {name: i for i, name in enumerate(bone_names)}
    bone_parents = np.array([index[rig[b]["parent"]] if rig[b]["parent"] else -1 for b in bone_names], dtype=np.int32)
    bone_heads = np.array([bone_end(rig[b]["head"], cube_centres, world) for b in bone_names])
    bone_tails = np.array([bone_end(rig[b]["tail"], cube_centres, world) for b in bone_names])

    dense = np.zeros((N_BODY_VERTICES, len(bone_names)))
    for bone, pairs in weights.items():
        pairs = np.asarray(pairs, dtype=np.float64).reshape(-1, 2)
        keep = pairs[:, 0] < N_BODY_VERTICES
        dense[pairs[keep, 0].astype(int), index[bone]] += pairs[keep, 1]
    order = np.argsort(-dense, axis=1, kind="stable")[:, :N_INFLUENCES]
    top = np.take_along_axis(dense, order, axis=1)
    if np.any(top.sum(axis=1) <= 0):
        raise ValueError("weights.cmu_mb.json: expected every body vertex weighted, some have no weight")
    top /= top.sum(axis=1, keepdims=True)
    order[top == 0] = order[:, :1].repeat(N_INFLUENCES, axis=1)[top == 0]  # unused slots point at the dominant bone

    return {
        "vertices": body.astype(np.float32),
        "faces": faces,
        "bone_names": np.array(bone_names),
        "bone_parents": bone_parents,
        "bone_heads": bone_heads.astype(np.float32),
        "bone_tails": bone_tails.astype(np.float32),
        "skin_bone_index": order.astype(np.int16),
        "skin_bone_weight": top.astype(np.float32),
        "joint_names": np.array(joint_names),
        "joint_centres": np.array([cube_centres[n] for n in joint_names], dtype=np.float32),
    }


def check(arrays: dict[str, np.ndarray]) -> dict:
    """Facts about the built body (watertight, height, extents) for the log."""
    import trimesh

    mesh = trimesh.Trimesh(arrays["vertices"].astype(np.float64), arrays["faces"], process=False)
    extent = mesh.vertices.max(axis=0) - mesh.vertices.min(axis=0)
    return {
        "n_vertices": int(len(mesh.vertices)),
        "n_faces": int(len(mesh.faces)),
        "watertight": bool(mesh.is_watertight),
        "volume_l": float(mesh.volume / 1e6),
        "height_mm": float(extent[2]),
        "width_mm": float(extent[0]),
        "depth_mm": float(extent[1]),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--source", type=Path, default=Path("../shared/data/makehuman_mpfb2"))
    parser.add_argument("--out", type=Path, default=Path("body_models/data/default_body.npz"))
    args = parser.parse_args(argv)
    arrays = build(args.source)
    facts = check(arrays)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.out, **arrays)
    facts["npz_bytes"] = args.out.stat().st_size
    print(json.dumps(facts))
    if not facts["watertight"]:
        print("warning: the body mesh is not watertight", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
