"""Virtual cameras and self-occlusion by the body, for the observation simulation.

A marker is *seen* by a camera when

- its outward skin normal faces the camera within ``max_view_angle_deg``
  (a retro-reflective sphere on the skin is hidden by the skin behind it), and
- the segment from the marker to the camera does not cross the posed body
  mesh (ray casting; embree through ``embreex`` when it is installed).

The body mesh is decimated first (:func:`cluster_mesh`, vertex clustering
that never merges vertices of different skeleton segments), because the ray
casting needs one acceleration structure per frame and its build time grows
with the number of faces. The clustered vertices are original vertices, so
they keep their skin weights and can be posed with
``body_models.skinning.skin_points``.

Design decisions
----------------
- Cameras only have a position: every camera is assumed to see the whole
  capture volume (no field of view, no resolution limit).
- Rays start ``ray_offset_mm`` off the marker along its normal, so the
  chords of the decimated mesh in concave regions do not hide a marker from
  itself; hits farther away than the camera do not count.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from body_models.meshqueries import segments_blocked
from labeler.errors import LabelerError

__all__ = [
    "CameraRing",
    "OccluderMesh",
    "SimulationError",
    "cluster_mesh",
    "count_seeing_cameras",
]

_log = logging.getLogger(__name__)


class SimulationError(LabelerError):
    """Arguments of the observation simulation are inconsistent or out of range."""


def _fail(what: str, expected: str, got) -> None:
    raise SimulationError(f"{what}: expected {expected}, got {got}")


def _as_points(name: str, a, n: int | None = None) -> np.ndarray:
    """Coerce ``a`` to a finite (n, 3) float64 array or raise SimulationError."""
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3 or (n is not None and arr.shape[0] != n):
        _fail(name, f"shape ({'N' if n is None else n}, 3)", f"shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        _fail(name, "finite values", "NaN or inf")
    return arr


@dataclass(frozen=True)
class CameraRing:
    """A ring of virtual cameras around the capture volume.

    Parameters
    ----------
    n : int
        Number of cameras, evenly spread in azimuth.
    radius_mm : float, mm
        Horizontal distance of every camera from the ring centre.
    heights_mm : tuple of float, mm
        Camera heights above the floor; camera ``i`` is at
        ``heights_mm[i % len(heights_mm)]`` (two heights alternate).
    centre_xy_mm : (2,) tuple of float or None, mm
        Ring centre on the floor. None: the simulation centres the ring on
        the body (the mean horizontal position of the root segment over the
        motion).
    azimuth_rad : float, rad
        Azimuth of camera 0 about +Z from +X. The default, -pi/2, puts it on
        -Y, in front of the default body (which faces -Y).
    max_view_angle_deg : float, degrees
        Largest angle between a marker's outward normal and the direction to
        a camera at which the camera still sees the marker.

    Examples
    --------
    >>> ring = CameraRing(n=4, radius_mm=3000, heights_mm=(2000, 500))
    >>> (ring.positions_mm().round(1) + 0.0).tolist()
    [[0.0, -3000.0, 2000.0], [3000.0, 0.0, 500.0], [0.0, 3000.0, 2000.0], [-3000.0, 0.0, 500.0]]
    """

    n: int = 8
    radius_mm: float = 4000.0
    heights_mm: tuple = (2000.0,)
    centre_xy_mm: tuple | None = None
    azimuth_rad: float = -math.pi / 2
    max_view_angle_deg: float = 80.0

    def __post_init__(self):
        if isinstance(self.n, bool) or not isinstance(self.n, (int, np.integer)) or self.n < 1:
            _fail("CameraRing.n", "an int >= 1", repr(self.n))
        object.__setattr__(self, "n", int(self.n))
        if not (np.isfinite(self.radius_mm) and self.radius_mm > 0):
            _fail("CameraRing.radius_mm", "a finite number > 0", self.radius_mm)
        h = np.atleast_1d(np.asarray(self.heights_mm, dtype=np.float64))
        if h.ndim != 1 or h.size == 0 or not np.all(np.isfinite(h)):
            _fail("CameraRing.heights_mm", "one or more finite heights (mm)", self.heights_mm)
        object.__setattr__(self, "heights_mm", tuple(float(x) for x in h))
        if self.centre_xy_mm is not None:
            c = np.asarray(self.centre_xy_mm, dtype=np.float64)
            if c.shape != (2,) or not np.all(np.isfinite(c)):
                _fail("CameraRing.centre_xy_mm", "None or 2 finite numbers (mm)", self.centre_xy_mm)
            object.__setattr__(self, "centre_xy_mm", (float(c[0]), float(c[1])))
        if not np.isfinite(self.azimuth_rad):
            _fail("CameraRing.azimuth_rad", "a finite angle (rad)", self.azimuth_rad)
        if not (0 < self.max_view_angle_deg <= 180):
            _fail("CameraRing.max_view_angle_deg", "an angle in (0, 180] degrees", self.max_view_angle_deg)

    def positions_mm(self, centre_xy_mm=None) -> np.ndarray:
        """Camera positions.

        Parameters
        ----------
        centre_xy_mm : (2,) float or None, mm
            Ring centre used when the ring's own ``centre_xy_mm`` is None;
            (0, 0) when both are None.

        Returns
        -------
        (C, 3) float64, mm
        """
        if self.centre_xy_mm is not None:
            centre = np.asarray(self.centre_xy_mm, dtype=np.float64)
        elif centre_xy_mm is not None:
            centre = np.asarray(centre_xy_mm, dtype=np.float64).reshape(2)
        else:
            centre = np.zeros(2)
        az = self.azimuth_rad + 2 * np.pi * np.arange(self.n) / self.n
        heights = np.asarray(self.heights_mm)[np.arange(self.n) % len(self.heights_mm)]
        return np.column_stack([centre[0] + self.radius_mm * np.cos(az), centre[1] + self.radius_mm * np.sin(az), heights])


@dataclass(frozen=True, eq=False)
class OccluderMesh:
    """A decimated body mesh for ray casting, made of original body vertices.

    Parameters
    ----------
    vertex_index : (V',) int64
        Index of each kept vertex in the original mesh (so its skin weights
        are the original vertex's).
    faces : (F', 3) int64
        Triangles over the kept vertices (indices into ``vertex_index``).
    """

    vertex_index: np.ndarray
    faces: np.ndarray

    @property
    def n_faces(self) -> int:
        """Number of triangles F'."""
        return len(self.faces)


def cluster_mesh(vertices, faces, vertex_label=None, *, cell_mm: float = 20.0) -> OccluderMesh:
    """Decimate a mesh by vertex clustering on a grid, never across labels.

    Every vertex falls in a cubic cell of side ``cell_mm``; the vertices of a
    cell with the same label (for a body: the dominant skin segment) merge
    into the one original vertex nearest to their mean. Triangles whose
    corners merge are dropped, and duplicate triangles kept once. Keeping
    labels apart stops the legs, or an arm and the trunk, from being welded
    where they touch.

    Parameters
    ----------
    vertices : (V, 3) float, mm
    faces : (F, 3) int
    vertex_label : (V,) int or None
        Vertices with different labels never merge. None: one label.
    cell_mm : float, mm
        Grid cell size; 0 keeps the mesh as it is.

    Returns
    -------
    OccluderMesh

    Examples
    --------
    >>> import trimesh
    >>> box = trimesh.creation.box(extents=(100, 100, 100)).subdivide().subdivide()
    >>> small = cluster_mesh(box.vertices, box.faces, cell_mm=60)
    >>> small.n_faces < len(box.faces)
    True
    """
    v = _as_points("cluster_mesh(vertices)", vertices)
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
        _fail("cluster_mesh(faces)", "shape (F, 3) int", f"shape {f.shape} dtype {f.dtype}")
    f = f.astype(np.int64)
    if f.size and (f.min() < 0 or f.max() >= len(v)):
        _fail("cluster_mesh(faces)", f"vertex indices in 0..{len(v) - 1}", f"range {f.min()}..{f.max()}")
    label = np.zeros(len(v), dtype=np.int64) if vertex_label is None else np.asarray(vertex_label).astype(np.int64)
    if label.shape != (len(v),):
        _fail("cluster_mesh(vertex_label)", f"shape ({len(v)},)", f"shape {label.shape}")
    if not (np.isfinite(cell_mm) and cell_mm >= 0):
        _fail("cluster_mesh(cell_mm)", "a finite number >= 0", cell_mm)
    if cell_mm == 0 or len(v) == 0:
        return OccluderMesh(np.arange(len(v), dtype=np.int64), f.copy())
    key = np.column_stack([label, np.floor(v / cell_mm).astype(np.int64)])
    _, cluster = np.unique(key, axis=0, return_inverse=True)
    cluster = cluster.reshape(-1)
    n_cluster = int(cluster.max()) + 1
    mean = np.zeros((n_cluster, 3))
    np.add.at(mean, cluster, v)
    mean /= np.bincount(cluster, minlength=n_cluster)[:, None]
    dist = np.linalg.norm(v - mean[cluster], axis=1)
    order = np.lexsort((dist, cluster))
    first = order[np.r_[True, cluster[order][1:] != cluster[order][:-1]]]
    rep = np.empty(n_cluster, dtype=np.int64)
    rep[cluster[first]] = first
    cf = cluster[f]
    keep = (cf[:, 0] != cf[:, 1]) & (cf[:, 1] != cf[:, 2]) & (cf[:, 0] != cf[:, 2])
    cf = cf[keep]
    _, unique_rows = np.unique(np.sort(cf, axis=1), axis=0, return_index=True)
    cf = cf[np.sort(unique_rows)]
    # drop clusters no triangle uses, renumber
    used = np.zeros(n_cluster, dtype=bool)
    used[cf.ravel()] = True
    renumber = np.cumsum(used) - 1
    return OccluderMesh(rep[used], renumber[cf].astype(np.int64))


def count_seeing_cameras(
    mesh_vertices,
    mesh_faces,
    points,
    normals,
    cameras,
    *,
    max_view_angle_deg: float = 80.0,
    ray_offset_mm: float = 10.0,
) -> np.ndarray:
    """Number of cameras that see each point of one frame.

    Parameters
    ----------
    mesh_vertices : (V, 3) float, mm
        Posed occluding mesh of this frame.
    mesh_faces : (F, 3) int
    points : (P, 3) float, mm
        Marker centres.
    normals : (P, 3) float
        Outward skin normal at each marker (need not be unit length).
    cameras : (C, 3) float, mm
        Camera positions.
    max_view_angle_deg : float, degrees
        A camera sees a point only if the angle between its normal and the
        direction to the camera is at most this.
    ray_offset_mm : float, mm
        The ray to a camera starts this far off the point along its normal.

    Returns
    -------
    (P,) int64
        Cameras that see each point (0..C).

    Examples
    --------
    >>> import trimesh
    >>> box = trimesh.creation.box(extents=(200, 200, 200))
    >>> pts = [[0, -110, 0], [0, 110, 0]]        # front and back of the box
    >>> nrm = [[0, -1, 0], [0, 1, 0]]
    >>> count_seeing_cameras(box.vertices, box.faces, pts, nrm, [[0, -3000, 0]]).tolist()
    [1, 0]
    """
    p = _as_points("count_seeing_cameras(points)", points)
    n = _as_points("count_seeing_cameras(normals)", normals, len(p))
    cams = _as_points("count_seeing_cameras(cameras)", cameras)
    if len(p) == 0 or len(cams) == 0:
        return np.zeros(len(p), dtype=np.int64)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)
    origin = p + ray_offset_mm * n  # (P, 3)
    to_cam = cams[None, :, :] - origin[:, None, :]  # (P, C, 3)
    dist = np.linalg.norm(to_cam, axis=2)
    direction = to_cam / np.maximum(dist, 1e-12)[..., None]
    facing = np.einsum("pk,pck->pc", n, direction) >= np.cos(np.radians(max_view_angle_deg))
    seen = facing.copy()
    pi, ci = np.nonzero(facing)
    if pi.size:
        vertices = np.asarray(mesh_vertices, dtype=np.float64)
        faces = np.asarray(mesh_faces)
        blocked = segments_blocked(vertices, faces, origin[pi], direction[pi, ci], dist[pi, ci])
        seen[pi[blocked], ci[blocked]] = False
    return seen.sum(axis=1).astype(np.int64)
