"""Body mesh files: meshes (OBJ, PLY, STL, GLB), joint-centre YAML, MPFB2 rigs and weights.

Readers convert at the boundary: lengths to millimetres following a units
argument or field, a Y-up file to Z up. Errors are
:class:`body_models.errors.BodyModelError` naming the file, the item, what was
expected and what arrived. :func:`body_models.mesh.load_body_mesh` puts these
together into a :class:`body_models.mesh.Body`.
"""
from __future__ import annotations

import functools
import json
import warnings
from importlib import resources
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from body_models import segments as _segments
from body_models.errors import BodyModelError
from body_models.files import write_text_atomic
from body_models.skeleton import REQUIRED_JOINTS
from body_models.yamlfiles import dump_yaml, load_yaml_file

UNITS_TO_MM = {"mm": 1.0, "cm": 10.0, "dm": 100.0, "m": 1000.0}
"""Length of one unit in millimetres, for mesh and joint files."""

PLAUSIBLE_HEIGHT_MM = (500.0, 2500.0)
"""A body read in millimetres must be this tall (mm) to be accepted."""


@functools.lru_cache(maxsize=1)
def _default_arrays() -> dict:
    with resources.files("body_models").joinpath("data/default_body.npz").open("rb") as stream:
        with np.load(stream) as data:
            arrays = {key: data[key] for key in data.files}
    for value in arrays.values():
        value.setflags(write=False)
    return arrays


def default_body_arrays() -> dict:
    """The arrays of ``body_models/data/default_body.npz`` (read once, read-only).

    Returns
    -------
    dict of str to numpy.ndarray
        ``vertices (V,3) float32 mm``, ``faces (F,3) int32``, ``bone_names (B,)``,
        ``bone_parents (B,)``, ``bone_heads``/``bone_tails (B,3) float32 mm``,
        ``skin_bone_index``/``skin_bone_weight (V,4)``, ``joint_names (J,)``,
        ``joint_centres (J,3) float32 mm``; see docs/architecture.md.
    """
    return dict(_default_arrays())


def _units_factor(units, what) -> float:
    if units is None:
        return 1.0
    if units not in UNITS_TO_MM:
        raise BodyModelError(f"{what}: expected units one of {sorted(UNITS_TO_MM)}, got {units!r}")
    return UNITS_TO_MM[units]


def _up_to_z(points, up, what):
    if up in (None, "z"):
        return points
    if up == "y":  # +90 degrees about X: (x, y, z) -> (x, -z, y)
        return np.stack([points[..., 0], -points[..., 2], points[..., 1]], axis=-1)
    raise BodyModelError(f"{what}: expected up 'z' or 'y', got {up!r}")


def check_height(height: float, units: str | None, what: str) -> None:
    """Raise a :class:`BodyModelError` if a body of ``height`` mm is not a plausible human.

    Parameters
    ----------
    height : float, mm
        Vertical extent after the unit conversion.
    units : str or None
        The units the file was read in (None: assumed mm).
    what : str
        The file, for the message.

    Examples
    --------
    >>> check_height(1700.0, None, "body.obj")
    >>> check_height(1.7, None, "body.obj")
    Traceback (most recent call last):
    ...
    body_models.errors.BodyModelError: body.obj: expected a body 500 to 2500 mm tall, got 1.7 mm (read as mm); it looks like metres: pass --units m (units='m')
    """
    low, high = PLAUSIBLE_HEIGHT_MM
    if low <= height <= high:
        return
    read = units or "mm"
    raw = height / UNITS_TO_MM[read]
    hint = ""
    for name in ("m", "dm", "cm", "mm"):
        if low <= raw * UNITS_TO_MM[name] <= high and name != read:
            label = {"m": "metres", "dm": "decimetres", "cm": "centimetres", "mm": "millimetres"}[name]
            hint = f"; it looks like {label}: pass --units {name} (units={name!r})"
            break
    raise BodyModelError(f"{what}: expected a body {low:.0f} to {high:.0f} mm tall, got {height:.4g} mm (read as {read}){hint}")


def read_mesh_file(path, *, units=None, up=None):
    """Read a triangle mesh (OBJ, PLY, STL, GLB, ...) with trimesh, keeping vertex order.

    Vertex order is kept as stored (so MakeHuman-topology meshes keep their
    indices); STL triangles, which share no vertices, have their corners merged.

    Parameters
    ----------
    path : str or Path
    units : {'mm', 'cm', 'dm', 'm'}, optional
        Units of the file (default mm).
    up : {'z', 'y'}, optional
        Up axis of the file (default z); Y-up meshes are turned +90 degrees about X.

    Returns
    -------
    vertices : (V, 3) float64, mm, Z up
    faces : (F, 3) int64

    Raises
    ------
    BodyModelError
        The file cannot be read, or has no faces.
    """
    path = Path(path)
    if not path.is_file():
        raise BodyModelError(f"{path}: expected a mesh file, got no such file")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # trimesh warns about textures it cannot use
            mesh = trimesh.load(str(path), force="mesh", process=False, maintain_order=True, skip_materials=True)
    except Exception as exc:  # trimesh raises many kinds for unreadable files
        raise BodyModelError(f"{path}: expected a mesh file trimesh can read (OBJ, PLY, STL, GLB), got {type(exc).__name__}: {exc}") from None
    if path.suffix.lower() == ".stl" and len(getattr(mesh, "faces", [])):
        mesh.merge_vertices()  # STL stores unconnected triangles: join their corners
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))), dtype=np.int64).reshape(-1, 3)
    vertices = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=np.float64).reshape(-1, 3)
    if len(faces) == 0:
        raise BodyModelError(f"{path}: expected a surface mesh with triangles, got {len(vertices)} vertices and no faces")
    vertices = _up_to_z(vertices * _units_factor(units, str(path)), up, str(path))
    return vertices, faces


def outward_faces(vertices, faces, path) -> np.ndarray:
    """The faces wound so that their normals point out of the body.

    A mesh exported with its winding reversed has inward normals, and every
    marker placed along them would sit inside the skin. The sign of the
    enclosed volume (the divergence theorem, nearly closed meshes included)
    tells; a negative one flips every face, with a warning naming the file.

    Parameters
    ----------
    vertices : (V, 3) float64, mm
    faces : (F, 3) int
    path : str
        The file, for the warning.

    Returns
    -------
    faces : (F, 3) int64
        ``faces`` or ``faces[:, ::-1]``.

    Examples
    --------
    >>> import numpy as np
    >>> v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    >>> f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    >>> outward_faces(v, f, "tet.obj").tolist() == f.tolist()
    True
    """
    f = np.asarray(faces, dtype=np.int64)
    v = np.asarray(vertices, dtype=np.float64)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    volume = float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum()) / 6.0
    if volume < 0:
        warnings.warn(f"{path}: the faces were wound inward (enclosed volume {volume / 1e6:.3g} L); "
                      "flipped so that their normals point out of the body", stacklevel=3)
        return f[:, ::-1].copy()
    return f


def check_single_body(vertices, faces, path) -> None:
    """Raise a :class:`BodyModelError` if the triangles form more than one connected piece.

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int
    path : str
        The file, for the message.
    """
    used = np.unique(faces)
    components = trimesh.graph.connected_components(trimesh.geometry.faces_to_edges(faces), nodes=used, min_len=1)
    if len(components) > 1:
        sizes = sorted((len(c) for c in components), reverse=True)
        raise BodyModelError(f"{path}: expected one connected body, got {len(components)} disconnected pieces (vertices per piece: {sizes[:8]}{' ...' if len(sizes) > 8 else ''})")


def read_joint_file(path, *, default_units=None, default_up=None) -> dict:
    """Read a joint-centre YAML file (see the module docstring for its layout).

    Parameters
    ----------
    path : str or Path
    default_units : str, optional
        Units when the file has no ``units`` key (default mm).
    default_up : str, optional
        Up axis when the file has no ``up`` key (default z).

    Returns
    -------
    dict of str to (3,) float64, mm, Z up

    Raises
    ------
    BodyModelError
        Unreadable or invalid YAML (with the line), a joint not three numbers,
        or a required joint missing (all listed).
    """
    path = Path(path)
    data, _ = load_yaml_file(path, error=BodyModelError, what="joint-centre YAML file",
                             syntax_message="{source}: line {line}: expected valid YAML, got a parse error: {problem}")
    if not isinstance(data, dict) or not isinstance(data.get("joints"), dict):
        got = type(data).__name__ if not isinstance(data, dict) else f"keys {sorted(map(str, data))}"
        raise BodyModelError(f"{path}: expected a mapping with 'joints: {{name: [x, y, z]}}' (and optional 'units'), got {got}")
    units = data.get("units", default_units)
    factor = _units_factor(units, f"{path}: units")
    up = data.get("up", default_up)
    joints = {}
    for name, value in data["joints"].items():
        try:
            xyz = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            xyz = np.zeros(0)
        if xyz.shape != (3,) or not np.all(np.isfinite(xyz)):
            raise BodyModelError(f"{path}: joints.{name}: expected three numbers [x, y, z], got {value!r}")
        joints[str(name)] = _up_to_z(xyz * factor, up, f"{path}: up")
    missing = [j for j in REQUIRED_JOINTS if j not in joints]
    if missing:
        raise BodyModelError(f"{path}: expected the joints {list(REQUIRED_JOINTS)}; missing {missing}")
    return joints


@functools.lru_cache(maxsize=1)
def _cube_transfer():
    """Affine weights placing each MakeHuman joint cube centre from nearby body vertices."""
    data = _default_arrays()
    vertices = data["vertices"].astype(np.float64)
    tree = cKDTree(vertices)
    out = {}
    for name, centre in zip(data["joint_names"], data["joint_centres"].astype(np.float64)):
        _, index = tree.query(centre, k=24)
        a = np.vstack([vertices[index].T, np.ones(len(index))])  # (4, k)
        b = np.append(centre, 1.0)
        weights = a.T @ np.linalg.solve(a @ a.T, b)  # minimum-norm affine combination
        out[str(name)] = (index, weights)
    return out


def rig_bone_ends(rig: dict, vertices, what: str):
    """Heads and tails of an MPFB2 rig's bones on a mesh with the MakeHuman body topology.

    ``CUBE`` ends are placed by affine combinations of body vertices around
    the cube (exact on the default body, exact under affine changes of shape);
    ``MEAN`` ends average listed vertices or cubes; ``VERTEX`` ends take a vertex.

    Parameters
    ----------
    rig : dict
        A parsed ``rig.*.json``.
    vertices : (13380, 3) float, mm
        Body vertices in MakeHuman order.
    what : str
        The rig file, for messages.

    Returns
    -------
    names : list of str, (B,)
    heads, tails : (B, 3) float64, mm
    """
    transfer = _cube_transfer()

    def cube(name):
        if name not in transfer:
            raise BodyModelError(f"{what}: expected a MakeHuman joint cube name, got {name!r}")
        index, weights = transfer[name]
        return weights @ vertices[index]

    def end(spec, bone, which):
        strategy = spec.get("strategy") if isinstance(spec, dict) else None
        if strategy == "CUBE":
            return cube(spec["cube_name"])
        if strategy == "MEAN" and "vertex_indices" in spec:
            return vertices[np.asarray(spec["vertex_indices"], dtype=np.int64)].mean(axis=0)
        if strategy == "MEAN" and "cube_names" in spec:
            return np.mean([cube(n) for n in spec["cube_names"]], axis=0)
        if strategy == "VERTEX":
            return vertices[int(spec["vertex_index"])]
        raise BodyModelError(f"{what}: {bone}.{which}: expected strategy CUBE, MEAN or VERTEX, got {strategy!r}")

    names = sorted(rig)
    heads = np.array([end(rig[b].get("head"), b, "head") for b in names])
    tails = np.array([end(rig[b].get("tail"), b, "tail") for b in names])
    return names, heads, tails


def read_json_file(path, what: str):
    """Parse a JSON file; a :class:`BodyModelError` names the file and line when it cannot."""
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise BodyModelError(f"{path}: expected a readable {what} JSON file, got {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise BodyModelError(f"{path}: line {exc.lineno}: expected valid {what} JSON, got {exc.msg}") from None


def read_rig_weights(path, bone_names, n_vertices):
    """Read an MPFB2 weights JSON (``{"weights": {bone: [[vertex, weight], ...]}}``).

    Returns
    -------
    skin_bone_index : (V, 4) int64
    skin_bone_weight : (V, 4) float64
        The 4 largest weights per vertex, renormalised.
    """
    data = read_json_file(path, "MPFB2 weights")
    weights = data.get("weights") if isinstance(data, dict) else None
    if not isinstance(weights, dict):
        raise BodyModelError(f"{path}: expected a mapping with 'weights: {{bone: [[vertex, weight], ...]}}', got {type(data).__name__}")
    unknown = sorted(set(weights) - set(bone_names))
    if unknown:
        raise BodyModelError(f"{path}: expected weights for the rig's bones, got unknown bones {unknown}")
    dense = np.zeros((n_vertices, len(bone_names)))
    for bone, pairs in weights.items():
        pairs = np.asarray(pairs, dtype=np.float64).reshape(-1, 2)
        keep = pairs[:, 0] < n_vertices
        dense[pairs[keep, 0].astype(np.int64), bone_names.index(bone)] += pairs[keep, 1]
    empty = np.flatnonzero(dense.sum(axis=1) <= 0)
    if len(empty):
        raise BodyModelError(f"{path}: expected a weight on every body vertex, got {len(empty)} vertices without (first: {empty[:5].tolist()})")
    return _segments.top_weights(dense)


def write_joint_file(path, joint_centres: dict, *, units: str = "mm") -> None:
    """Write joint centres (mm, Z up) as a joint-centre YAML file readable by :func:`read_joint_file`.

    Parameters
    ----------
    path : str or Path
    joint_centres : dict of str to (3,) float, mm
    units : {'mm', 'cm', 'dm', 'm'}
        Units written (the coordinates are converted).
    """
    factor = _units_factor(units, "units")
    data = {"units": units, "up": "z", "joints": {k: [round(float(x) / factor, 6) for x in v] for k, v in joint_centres.items()}}
    write_text_atomic(path, dump_yaml(data, width=80, allow_unicode=False), option="joint-centre file")
