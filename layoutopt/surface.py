"""Continuous charts of each group's skin, and the parameterization the optimizer moves.

Every group gets a two-parameter chart ``(u, v)`` of its own surface, in its
group frame (mm, the frames of ``body_models.segments``):

- **limbs** (``upperarm``, ``forearm``, ``thigh``, ``shank``): cylindrical about
  the bone axis (the frame's z axis, proximal joint at the origin).
  ``u`` is the fraction of the way from the proximal joint centre (0) to the
  distal joint centre (1); ``v`` is the angle about the axis in radians,
  0 = the frame's y axis (anterior; on the arms, whose y is the elbow's
  flexor side, roughly anterior at rest), positive toward **lateral** (so
  ``_l`` and ``_r`` use mirrored directions, and equal ``(u, v)`` on the two
  sides are mirror images: :func:`mirror_params`).
- **thorax**, **pelvis**: cylindrical about a vertical axis (parallel to the
  frame's z, through the centre of the group's bounding box): ``u`` is the
  fraction of the group's height from its lowest (0) to its highest (1)
  vertex; ``v`` as above, positive toward the subject's **left**.
- **head**: spherical about the centre of the head's bounding box: ``u`` is
  the elevation in radians (0 horizontal, positive up), ``v`` the azimuth,
  0 = anterior, positive toward the subject's left.

A chart maps ``(u, v)`` to the skin by ray casting: at each node of a fine
grid a ray runs from the axis (or centre) outward and the **outermost** hit on
the group's own faces is kept (cast from outside inward against the group's
submesh, first hit), so points are on the skin even where the surface folds.
The radius ``r(u, v)`` of the hits is interpolated by a bicubic spline
(periodic in ``v`` by padding), so positions and the analytic Jacobian are
smooth and cheap. Grid nodes whose ray misses the group are filled from the
nearest hit and flagged in ``SurfaceChart.valid``; ``SurfaceChart.incidence``
(rays grazing the skin) and ``SurfaceChart.continuous`` (jumps from one fold
of the skin to another) flag the rest of what a chart cannot follow. There
the chart's points are *not* on the skin: :mod:`layoutopt.regions` leaves
them out of the allowed region, and :meth:`SurfaceParameterization.region_margin`
gives the optimizer a smooth per-marker constraint for it (the box ``bounds``
alone cannot exclude them).

The body is not subdivided: rays hit the body's own faces (so the face and
barycentric coordinates of a hit are those of the body the layout names) and
the spline smooths the facets; at grid nodes the points are on the mesh, and
between nodes within about 1.5 mm on the default body.

Positions: skin points, marker centres
--------------------------------------
Charts and :class:`SurfaceParameterization` return **skin points** (where the
marker base touches the skin), by default. A marker's centre is
``skin + normal * diameter / 2`` (:func:`marker_offset`); a parameterization
built with ``offset_mm=d/2`` returns centres directly (its Jacobian includes
the normal's change). A layout should record the skin point (its face and
barycentric coordinates from :func:`project_to_surface`), the normal and the
marker diameter; the centre then follows. :func:`place_markers` does this
for a whole parameterization (``surface_point + offset * normal`` equals the
group-frame centre mapped to the world, exactly).

The optimizer's protocol (``layoutopt.objective.Parameterization``):
``n_params``, ``bounds``, ``param_index``, ``to_positions(x) (M, 3)`` and
``jacobian(x) (M, 3, 2)``; :meth:`SurfaceParameterization.positions_and_jacobian`
gives both in one pass.

Examples
--------
>>> import numpy as np
>>> import trimesh
>>> from layoutopt.surface import chart_from_mesh, chart_points
>>> tube = trimesh.creation.cylinder(radius=50.0, height=300.0, sections=64)
>>> _ = tube.apply_translation([0.0, 0.0, 150.0])
>>> chart = chart_from_mesh(tube.vertices, tube.faces, group="thigh_l", kind="cylinder",
...                         centre=np.zeros(3), length_mm=300.0)
>>> p = chart_points(chart, np.array([0.5]), np.array([0.0]))
>>> bool(abs(p[0, 1] - 50.0) < 0.5 and abs(p[0, 2] - 150.0) < 1e-6)
True
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import NamedTuple, Sequence

import numpy as np
import trimesh
from scipy import ndimage
from scipy.interpolate import RectBivariateSpline
from scipy.spatial import cKDTree

from body_models.meshqueries import body_mesh, cast_rays, closest_points, surface_normals, triangle_mesh
from layoutopt.errors import LayoutoptError
from layoutopt.regions import allowed_mask, bounds_for_group, chart_kind, region_margin, region_weight

__all__ = [
    "SurfaceError",
    "SurfaceChart",
    "SurfaceProjection",
    "SurfaceParameterization",
    "face_groups",
    "build_chart",
    "build_charts",
    "chart_from_mesh",
    "chart_points",
    "chart_jacobian",
    "chart_points_and_jacobian",
    "chart_normals",
    "mirror_params",
    "project_to_surface",
    "marker_offset",
    "MarkerPlacement",
    "place_markers",
]

_log = logging.getLogger(__name__)

_PAD = 8  # grid columns copied on each side of the angle seam
_JUMP = 4.0  # a step this many times the median step between grid nodes is a jump
_EPS = 1e-9


class SurfaceError(LayoutoptError):
    """A body, chart or parameter array does not fit a surface chart."""


def _fail(what: str, expected: str, got) -> None:
    raise SurfaceError(f"{what}: expected {expected}, got {got}")


@dataclass(frozen=True, eq=False)
class SurfaceChart:
    """A group's skin as a smooth function of two parameters, in the group frame.

    Attributes
    ----------
    group : str
        Group name.
    kind : str
        ``"cylinder"`` (limbs, ``u`` a fraction of ``length_mm`` along ``axis``),
        ``"trunk"`` (thorax, pelvis; same geometry, ``u`` over the group's height)
        or ``"sphere"`` (head; ``u`` the elevation in radians).
    centre : (3,) float64, mm
        Point at ``u = 0`` on the axis (cylinder, trunk) or the sphere's centre.
    axis, anterior, side : (3,) float64
        Orthonormal directions in the group frame: the chart axis (distal for
        limbs, up for trunk and head), angle ``v = 0`` and angle ``v = +pi/2``
        (lateral for limbs, the subject's left for trunk and head).
    length_mm : float, mm
        Axial length spanned by ``u`` in 0..1 (cylinder, trunk); 0 for a sphere.
    u_range : (2,) float64
        Chart domain of ``u`` (``[0, 1]`` for cylinders, elevation limits in rad).
    u_grid : (NU,) float64
        ``u`` of the grid nodes.
    v_grid : (NV,) float64, rad
        Angles of the grid nodes, ``-pi`` .. ``pi`` (excluded).
    radius : (NU, NV) float64, mm
        Distance from the axis (or centre) of the outermost hit.
    face_index : (NU, NV) int64
        Body face hit at each node; -1 where the ray missed the group.
    barycentric : (NU, NV, 3) float64
        Barycentric coordinates of each hit in its face (NaN on a miss).
    valid : (NU, NV) bool
        Whether the node's ray hit the group.
    joint_centres : (J, 3) float64, mm
        Joint centres bounding the group, in the group frame (the proximal
        joint, the distal joint of a limb, and the origins of child segments).
    incidence : (NU, NV) float64
        ``|cos|`` of the angle between each node's ray and the normal of the
        face it hit (1: the ray meets the skin square on; near 0: it grazes
        the skin and the chart is stretched there); 0 where the ray missed.
    continuous : (NU, NV) bool
        False within two nodes of a jump: a step to a neighbouring node more
        than 4 times the chart's median step in that direction (the rays pass
        from one fold of the skin to another; the spline is inaccurate there).
    neighbour_distance_mm : (NU, NV) float64, mm
        Distance from each node's skin point to the nearest vertex of a
        neighbouring group (parent or child segment) or of no group (hands,
        feet); ``inf`` when there is none. The skin-fold band of
        :mod:`layoutopt.regions` uses it.
    """

    group: str
    kind: str
    centre: np.ndarray
    axis: np.ndarray
    anterior: np.ndarray
    side: np.ndarray
    length_mm: float
    u_range: np.ndarray
    u_grid: np.ndarray
    v_grid: np.ndarray
    radius: np.ndarray
    face_index: np.ndarray
    barycentric: np.ndarray
    valid: np.ndarray
    joint_centres: np.ndarray
    incidence: np.ndarray
    continuous: np.ndarray
    neighbour_distance_mm: np.ndarray
    spline: RectBivariateSpline = field(repr=False)

    def points(self, u, v) -> np.ndarray:
        """Skin points (N, 3) mm in the group frame of parameters ``u, v`` (N,): :func:`chart_points`."""
        return chart_points(self, u, v)


def _wrap(v: np.ndarray) -> np.ndarray:
    return (v + np.pi) % (2.0 * np.pi) - np.pi


def _uv(chart: SurfaceChart, u, v) -> tuple[np.ndarray, np.ndarray]:
    u = np.atleast_1d(np.asarray(u, dtype=np.float64))
    v = np.atleast_1d(np.asarray(v, dtype=np.float64))
    if u.shape != v.shape or u.ndim != 1:
        _fail(f"chart {chart.group!r} parameters", "u and v of one shape (N,)", f"{u.shape} and {v.shape}")
    return u, v


_DERIVS = ((0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2))  # r, r_u, r_v, r_uu, r_uv, r_vv
_N_DERIVS = (1, 3, 6)  # radii needed for derivative order 0, 1, 2


def _rays(u, v, *, sphere, centre, axis, anterior, side, length):
    """Ray origins ``c`` (N, 3) and unit directions ``d`` (N, 3), with pieces for derivatives.

    ``sphere``: 1.0 for sphere charts (``u`` an elevation), 0.0 for cylinders
    (``u`` a fraction of ``length``), a scalar or (N,); the frame vectors (3,)
    or (N, 3); ``length`` a scalar or (N,).
    """
    sphere = np.broadcast_to(np.asarray(sphere, dtype=np.float64), u.shape)[:, None]
    cu = np.where(sphere > 0, np.cos(u)[:, None], 1.0)
    su = np.where(sphere > 0, np.sin(u)[:, None], 0.0)
    cv, sv = np.cos(v)[:, None], np.sin(v)[:, None]
    horiz = cv * anterior + sv * side
    horiz_v = -sv * anterior + cv * side
    d = cu * horiz + su * axis
    c = centre + (u * length)[:, None] * axis
    return c, d, (sphere, cu, su, horiz, horiz_v)


def _terms(u, v, radii, order: int, **frame):
    """Skin point ``p`` and its derivatives from the radius and its derivatives ``radii`` (K, N).

    Returns ``(p,)``, ``(p, p_u, p_v)`` or ``(p, p_u, p_v, p_uu, p_uv, p_vv, d)``.
    """
    c, d, (sph, cu, su, horiz, horiz_v) = _rays(u, v, **frame)
    r = radii[0][:, None]
    p = c + r * d
    if order == 0:
        return (p,)
    axis = frame["axis"]
    r_u, r_v = radii[1][:, None], radii[2][:, None]
    d_u = sph * (-su * horiz + cu * axis)
    d_v = cu * horiz_v
    c_u = np.broadcast_to(np.asarray(frame["length"], dtype=np.float64), u.shape)[:, None] * axis
    p_u = c_u + r_u * d + r * d_u
    p_v = r_v * d + r * d_v
    if order == 1:
        return p, p_u, p_v
    r_uu, r_uv, r_vv = radii[3][:, None], radii[4][:, None], radii[5][:, None]
    d_uu = -sph * d
    d_uv = -sph * su * horiz_v
    d_vv = -cu * horiz
    p_uu = r_uu * d + 2 * r_u * d_u + r * d_uu
    p_uv = r_uv * d + r_u * d_v + r_v * d_u + r * d_uv
    p_vv = r_vv * d + 2 * r_v * d_v + r * d_vv
    return p, p_u, p_v, p_uu, p_uv, p_vv, d


def _normal(p_u, p_v, d, second=None):
    """Outward unit normal (N, 3) along ``p_u x p_v`` (oriented by ``d``).

    With ``second = (p_uu, p_uv, p_vv)`` also its derivatives ``n_u``, ``n_v``.
    """
    m = np.cross(p_u, p_v)
    sign = np.where(np.einsum("ij,ij->i", m, d) < 0, -1.0, 1.0)[:, None]
    norm = np.maximum(np.linalg.norm(m, axis=1, keepdims=True), _EPS)
    n = sign * m / norm
    if second is None:
        return n
    p_uu, p_uv, p_vv = second
    m_u = sign * (np.cross(p_uu, p_v) + np.cross(p_u, p_uv))
    m_v = sign * (np.cross(p_uv, p_v) + np.cross(p_u, p_vv))
    n_u = (m_u - n * np.einsum("ij,ij->i", n, m_u)[:, None]) / norm
    n_v = (m_v - n * np.einsum("ij,ij->i", n, m_v)[:, None]) / norm
    return n, n_u, n_v


def _frame(chart: SurfaceChart) -> dict:
    sphere = chart.kind == "sphere"
    return dict(sphere=1.0 if sphere else 0.0, centre=chart.centre, axis=chart.axis,
                anterior=chart.anterior, side=chart.side, length=0.0 if sphere else chart.length_mm)


def _chart_radii(chart: SurfaceChart, u, v, order: int) -> np.ndarray:
    # u is clamped to the chart domain (the spline extrapolates poorly beyond it).
    uc = np.clip(u, chart.u_range[0], chart.u_range[1])
    vw = _wrap(v)
    return np.array([chart.spline.ev(uc, vw, dx=a, dy=b) for a, b in _DERIVS[:_N_DERIVS[order]]])


def _chart_terms(chart: SurfaceChart, u, v, order: int):
    u, v = _uv(chart, u, v)
    return _terms(u, v, _chart_radii(chart, u, v, order), order, **_frame(chart))


def chart_points(chart: SurfaceChart, u, v) -> np.ndarray:
    """Skin points of chart parameters.

    Parameters
    ----------
    chart : SurfaceChart
    u, v : (N,) float64
        Chart parameters (see the module docstring); ``v`` in radians, any turn.

    Returns
    -------
    points : (N, 3) float64, mm
        Points in the group frame.
    """
    return _chart_terms(chart, u, v, 0)[0]


def chart_points_and_jacobian(chart: SurfaceChart, u, v) -> tuple[np.ndarray, np.ndarray]:
    """:func:`chart_points` (N, 3) and :func:`chart_jacobian` (N, 3, 2) in one pass."""
    p, p_u, p_v = _chart_terms(chart, u, v, 1)
    return p, np.stack([p_u, p_v], axis=2)


def chart_jacobian(chart: SurfaceChart, u, v) -> np.ndarray:
    """Derivatives of :func:`chart_points` in ``u`` and ``v``.

    Returns
    -------
    jacobian : (N, 3, 2) float64
        ``[:, :, 0]`` = d point / d u (mm per unit of u), ``[:, :, 1]`` = d point / d v (mm/rad).
    """
    return chart_points_and_jacobian(chart, u, v)[1]


def chart_normals(chart: SurfaceChart, u, v) -> np.ndarray:
    """Outward unit normals (N, 3) of the chart's smooth surface, in the group frame."""
    u, v = _uv(chart, u, v)
    _, p_u, p_v = _terms(u, v, _chart_radii(chart, u, v, 1), 1, **_frame(chart))
    _, d, _ = _rays(u, v, **_frame(chart))
    return _normal(p_u, p_v, d)


def _cast_outermost(vertices: np.ndarray, faces: np.ndarray, origins: np.ndarray,
                    directions: np.ndarray, reach_mm: float):
    """Outermost hit on (vertices, faces) of each ray from ``origins`` along ``directions``."""
    starts = origins + reach_mm * directions
    locations, index_ray, index_tri = cast_rays(triangle_mesh(vertices, faces), starts, -directions,
                                                multiple_hits=False)
    n = len(origins)
    distance = np.full(n, np.nan)
    tri = np.full(n, -1, dtype=np.int64)
    loc = np.full((n, 3), np.nan)
    if len(index_ray):
        t = np.einsum("ij,ij->i", locations - origins[index_ray], directions[index_ray])
        keep = t > 0.0  # on the outward half-line
        distance[index_ray[keep]] = t[keep]
        tri[index_ray[keep]] = index_tri[keep]
        loc[index_ray[keep]] = locations[keep]
    return distance, tri, loc


def _unit(x: np.ndarray, what: str) -> np.ndarray:
    norm = np.linalg.norm(x)
    if not np.isfinite(norm) or norm < 1e-9:
        _fail(what, "a non-zero finite direction", x)
    return x / norm


def chart_from_mesh(vertices, faces, *, group: str, kind: str, centre, length_mm: float = 0.0,
                    axis=(0.0, 0.0, 1.0), anterior=(0.0, 1.0, 0.0), side=None,
                    face_index=None, u_range=None, n_u: int | None = None,
                    n_v: int | None = None, spacing_mm: float = 5.0,
                    joint_centres=None, neighbour_points=None) -> SurfaceChart:
    """Chart of one group's faces, given in the group frame.

    Parameters
    ----------
    vertices : (V, 3) float, mm
        Vertices in the group frame (may be the whole body's).
    faces : (F, 3) int
        The group's faces only (hits on other faces are not wanted).
    group : str
    kind : {"cylinder", "trunk", "sphere"}
    centre : (3,) float, mm
        Point of the axis at ``u = 0``, or the sphere's centre.
    length_mm : float, mm
        Axial length for ``u`` in 0..1 (cylinder, trunk).
    axis, anterior : (3,) float
        Chart axis and the angle-zero direction (made orthogonal to ``axis``).
    side : (3,) float, optional
        Direction of ``v = +pi/2``; default ``axis x anterior``. Only its sign
        relative to ``axis x anterior`` is used.
    face_index : (F,) int, optional
        Body face index of each row of ``faces`` (default ``arange(F)``).
    u_range : (2,) float, optional
        Domain of ``u``; default ``[0, 1]`` (cylinder, trunk) or
        ``[-60, 80]`` degrees of elevation (sphere).
    n_u, n_v : int, optional
        Grid size; default from ``spacing_mm`` on the skin (at least 16 x 32).
    spacing_mm : float, mm
        Target distance between grid nodes on the skin.
    joint_centres : (J, 3) float, optional
        Joint centres in the group frame, stored for the joint band.
    neighbour_points : (P, 3) float, optional
        Vertices of neighbouring groups in the group frame, for
        ``SurfaceChart.neighbour_distance_mm``.

    Returns
    -------
    SurfaceChart
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        _fail(f"chart {group!r} vertices", "shape (V, 3)", vertices.shape)
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        _fail(f"chart {group!r} faces", "shape (F, 3) with F > 0", faces.shape)
    if kind not in ("cylinder", "trunk", "sphere"):
        _fail(f"chart {group!r} kind", "'cylinder', 'trunk' or 'sphere'", repr(kind))
    face_index = np.arange(len(faces)) if face_index is None else np.asarray(face_index, dtype=np.int64)
    axis = _unit(np.asarray(axis, dtype=np.float64), f"chart {group!r} axis")
    anterior = np.asarray(anterior, dtype=np.float64)
    anterior = _unit(anterior - axis * (anterior @ axis), f"chart {group!r} anterior")
    side_dir = np.cross(axis, anterior)
    if side is not None and float(np.asarray(side, dtype=np.float64) @ side_dir) < 0:
        side_dir = -side_dir
    centre = np.asarray(centre, dtype=np.float64).reshape(3)
    if kind != "sphere" and not length_mm > 0:
        _fail(f"chart {group!r} length_mm", "a positive axial length", length_mm)
    if u_range is None:
        u_range = (np.deg2rad(-60.0), np.deg2rad(80.0)) if kind == "sphere" else (0.0, 1.0)
    u_range = np.asarray(u_range, dtype=np.float64)

    used = vertices[np.unique(faces)]
    rel = used - centre
    if kind == "sphere":
        radial = np.linalg.norm(rel, axis=1)
        along_mm = np.pi * np.median(radial) * (u_range[1] - u_range[0]) / np.pi
    else:
        radial = np.linalg.norm(rel - np.outer(rel @ axis, axis), axis=1)
        along_mm = length_mm * (u_range[1] - u_range[0])
    reach = 2.0 * float(radial.max()) + 10.0
    if n_u is None:
        n_u = max(16, int(np.ceil(along_mm / spacing_mm)) + 1)
    if n_v is None:
        n_v = max(32, int(np.ceil(2 * np.pi * np.median(radial) / spacing_mm)))
    u_grid = np.linspace(u_range[0], u_range[1], n_u)
    v_grid = -np.pi + 2 * np.pi * np.arange(n_v) / n_v

    uu, vv = np.meshgrid(u_grid, v_grid, indexing="ij")
    frame = dict(sphere=1.0 if kind == "sphere" else 0.0, centre=centre, axis=axis, anterior=anterior,
                 side=side_dir, length=0.0 if kind == "sphere" else float(length_mm))
    origins, d, _ = _rays(uu.ravel(), vv.ravel(), **frame)
    distance, tri, loc = _cast_outermost(vertices, faces, np.ascontiguousarray(origins), d, reach)
    valid = np.isfinite(distance)
    if not valid.any():
        _fail(f"chart {group!r}", "rays from the axis to hit the group's faces", "no hit")
    bary = np.full((len(distance), 3), np.nan)
    incidence = np.zeros(len(distance))
    if valid.any():
        corners = vertices[faces[tri[valid]]]
        bary[valid] = trimesh.triangles.points_to_barycentric(corners, loc[valid])
        face_normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        face_normal /= np.maximum(np.linalg.norm(face_normal, axis=1, keepdims=True), _EPS)
        incidence[valid] = np.abs(np.einsum("ij,ij->i", face_normal, d[valid]))
    radius = distance.reshape(n_u, n_v)
    valid = valid.reshape(n_u, n_v)
    body_face = np.where(tri >= 0, face_index[np.maximum(tri, 0)], -1).reshape(n_u, n_v)
    if not valid.all():
        # Fill misses from the nearest hit (angle treated periodically by tiling).
        tiled = np.concatenate([valid, valid, valid], axis=1)
        _, (iu, iv) = ndimage.distance_transform_edt(~tiled, return_indices=True)
        iu, iv = iu[:, n_v:2 * n_v], iv[:, n_v:2 * n_v] % n_v
        radius = radius[iu, iv]
        _log.info("chart %s: %d of %d rays missed the group, filled from neighbours",
                  group, int((~valid).sum()), valid.size)
    padded_v = np.concatenate([v_grid[-_PAD:] - 2 * np.pi, v_grid, v_grid[:_PAD] + 2 * np.pi])
    padded_r = np.concatenate([radius[:, -_PAD:], radius, radius[:, :_PAD]], axis=1)
    spline = RectBivariateSpline(u_grid, padded_v, padded_r, kx=3, ky=3, s=0)
    joints = np.zeros((0, 3)) if joint_centres is None else np.asarray(joint_centres, np.float64).reshape(-1, 3)
    skin = origins + radius.reshape(-1, 1) * d
    grid = skin.reshape(n_u, n_v, 3)
    step_u = np.linalg.norm(np.diff(grid, axis=0), axis=2)                       # (NU-1, NV)
    step_v = np.linalg.norm(np.roll(grid, -1, axis=1) - grid, axis=2)            # (NU, NV), periodic
    jump_u = step_u > _JUMP * np.median(step_u)
    jump_v = step_v > _JUMP * np.median(step_v)
    continuous = np.ones((n_u, n_v), dtype=bool)
    continuous[:-1] &= ~jump_u
    continuous[1:] &= ~jump_u
    continuous &= ~jump_v
    continuous &= ~np.roll(jump_v, 1, axis=1)
    # the spline rings for about a node beyond a jump: widen by one node
    wide = np.concatenate([continuous[:, -1:], continuous, continuous[:, :1]], axis=1)
    continuous = ndimage.binary_erosion(wide, np.ones((3, 3), bool), border_value=1)[:, 1:-1]
    neighbour = np.full(n_u * n_v, np.inf)
    if neighbour_points is not None and len(neighbour_points):
        neighbour, _ = cKDTree(np.asarray(neighbour_points, np.float64).reshape(-1, 3)).query(skin)
    return SurfaceChart(
        group=group, kind=kind, centre=centre, axis=axis, anterior=anterior, side=side_dir,
        length_mm=float(length_mm), u_range=u_range, u_grid=u_grid, v_grid=v_grid,
        radius=radius, face_index=body_face, barycentric=bary.reshape(n_u, n_v, 3), valid=valid,
        joint_centres=joints, incidence=incidence.reshape(n_u, n_v), continuous=continuous,
        neighbour_distance_mm=neighbour.reshape(n_u, n_v), spline=spline)


def face_groups(body) -> np.ndarray:
    """Group index of each body face (F,) int64: the group of most of its vertices, -1 for none.

    A face whose three vertices lie in three different groups takes its first
    vertex's group.
    """
    vg = np.asarray(body.vertex_group, dtype=np.int64)[np.asarray(body.faces, dtype=np.int64)]
    out = vg[:, 0].copy()
    agree = vg[:, 1] == vg[:, 2]
    out[agree] = vg[agree, 1]
    return out


_DISTAL_JOINT = {"upperarm": "elbow", "forearm": "wrist", "thigh": "knee", "shank": "ankle"}


def _segment_index(body, group: str) -> int:
    groups = [str(g) for g in body.group_names]
    segment_names = [str(n) for n in body.skeleton.segment_names]
    segments = getattr(body, "group_segment", None)
    if group in groups and segments is not None:
        return int(np.asarray(segments)[groups.index(group)])
    if group not in segment_names:
        _fail("group", f"one of the skeleton segments {segment_names}", repr(group))
    return segment_names.index(group)


def _parents(body) -> np.ndarray:
    names = [str(n) for n in body.skeleton.segment_names]
    out = []
    for parent in body.skeleton.segment_parents:
        if parent is None:
            out.append(-1)
        elif isinstance(parent, (str, np.str_)):
            out.append(names.index(str(parent)) if str(parent) in names else -1)
        else:
            out.append(int(parent))
    return np.array(out, dtype=np.int64)


def group_frame_vertices(body, group: str) -> np.ndarray:
    """All body vertices (V, 3) mm in the rest frame of ``group``."""
    X = np.asarray(body.skeleton.rest_transforms[_segment_index(body, group)], dtype=np.float64)
    v = np.asarray(body.vertices, dtype=np.float64)
    return (v - X[:3, 3]) @ X[:3, :3]


def build_chart(body, group: str, *, spacing_mm: float = 5.0, n_u: int | None = None,
                n_v: int | None = None) -> SurfaceChart:
    """Chart of one group of a body (see the module docstring for the parameters).

    Parameters
    ----------
    body : body_models.mesh.Body
        Or any object with ``vertices``, ``faces``, ``group_names``,
        ``vertex_group`` and a ``skeleton`` with ``segment_names``,
        ``segment_parents`` and ``rest_transforms`` (S, 4, 4).
    group : str
    spacing_mm : float, mm
        Target grid spacing on the skin.
    n_u, n_v : int, optional
        Explicit grid size.
    """
    group_names = [str(g) for g in body.group_names]
    if group not in group_names:
        _fail("group", f"one of {group_names}", repr(group))
    gi = group_names.index(group)
    seg = _segment_index(body, group)
    X = np.asarray(body.skeleton.rest_transforms, dtype=np.float64)
    R, t = X[seg, :3, :3], X[seg, :3, 3]
    verts = group_frame_vertices(body, group)
    fg = face_groups(body)
    fidx = np.flatnonzero(fg == gi)
    if len(fidx) == 0:
        _fail(f"group {group!r}", "at least one face", "none")
    faces = np.asarray(body.faces, dtype=np.int64)[fidx]
    gverts = verts[np.unique(faces)]
    left = R.T @ np.array([1.0, 0.0, 0.0])  # the subject's left (+X world) in the frame
    parents = _parents(body)
    children = np.flatnonzero(parents == seg)
    joints = [np.zeros(3)] + [(X[c, :3, 3] - t) @ R for c in children]
    # Neighbouring skin: groups on the parent or child segments, and vertices of no group.
    segments = np.array([_segment_index(body, g) for g in group_names])
    near_segment = (parents[segments] == seg) | (segments == parents[seg]) | (
        (segments == seg) & (np.arange(len(segments)) != gi))
    vg = np.asarray(body.vertex_group, dtype=np.int64)
    neighbour_mask = np.isin(vg, np.flatnonzero(near_segment))
    skin_index = getattr(body, "skin_index", None)
    if skin_index is not None:  # ungrouped skin (hands, feet) of this segment or a neighbour
        dominant = np.asarray(skin_index, dtype=np.int64)[:, 0]
        neighbour_mask |= (vg < 0) & ((dominant == seg) | (parents[dominant] == seg) | (dominant == parents[seg]))
    neighbours = verts[neighbour_mask]
    kind = chart_kind(group)
    if kind == "cylinder":
        axis = np.array([0.0, 0.0, 1.0])
        base, suffix = group.rsplit("_", 1)
        named = dict(getattr(body, "joint_centres", {}) or {}).get(f"{_DISTAL_JOINT.get(base, '')}_{suffix}")
        if named is not None:
            distal = (np.asarray(named, dtype=np.float64) - t) @ R
            joints.append(distal)
            length = float(distal[2])
        elif len(joints) > 1:
            length = float(max(j[2] for j in joints[1:]))
        else:
            length = float(gverts[:, 2].max())
            joints.append(np.array([0.0, 0.0, length]))
        lateral = left if group.endswith("_l") else -left
        return chart_from_mesh(verts, faces, group=group, kind="cylinder", centre=np.zeros(3),
                               length_mm=length, axis=axis, anterior=(0.0, 1.0, 0.0), side=lateral,
                               face_index=fidx, n_u=n_u, n_v=n_v, spacing_mm=spacing_mm,
                               joint_centres=np.array(joints), neighbour_points=neighbours)
    lo, hi = gverts.min(axis=0), gverts.max(axis=0)
    if kind == "trunk":
        centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
        return chart_from_mesh(verts, faces, group=group, kind="trunk", centre=centre,
                               length_mm=float(hi[2] - lo[2]), anterior=(0.0, 1.0, 0.0), side=left,
                               face_index=fidx, n_u=n_u, n_v=n_v, spacing_mm=spacing_mm,
                               joint_centres=np.array(joints), neighbour_points=neighbours)
    centre = (lo + hi) / 2
    return chart_from_mesh(verts, faces, group=group, kind="sphere", centre=centre,
                           anterior=(0.0, 1.0, 0.0), side=left, face_index=fidx, n_u=n_u, n_v=n_v,
                           spacing_mm=spacing_mm, joint_centres=np.array(joints),
                           neighbour_points=neighbours)


def build_charts(body, groups: Sequence[str] | None = None, **kwargs) -> dict[str, SurfaceChart]:
    """Charts of several groups (default: all of ``body.group_names``), keyed by group."""
    groups = [str(g) for g in body.group_names] if groups is None else list(groups)
    return {g: build_chart(body, g, **kwargs) for g in groups}


def mirror_params(group: str, u, v) -> tuple[str, np.ndarray, np.ndarray]:
    """The group and parameters of the mirror image (across the sagittal plane) of a point.

    Limb charts measure angles toward lateral, so a limb point mirrors to the
    same ``(u, v)`` on the other side; trunk and head points mirror to ``(u, -v)``.

    >>> mirror_params("thigh_l", 0.3, 1.0)[0]
    'thigh_r'
    >>> float(mirror_params("head", 0.2, 0.5)[2])
    -0.5
    """
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    if group.endswith("_l"):
        return group[:-2] + "_r", u.copy(), v.copy()
    if group.endswith("_r"):
        return group[:-2] + "_l", u.copy(), v.copy()
    return group, u.copy(), -v


# --------------------------------------------------------------------------- the protocol


class SurfaceParameterization:
    """Markers moving over their groups' skin: the optimizer's parameterization protocol.

    Marker ``m`` owns parameters ``x[2m]`` (its chart ``u``) and ``x[2m + 1]``
    (its chart ``v``, radians).

    Parameters
    ----------
    body : body_models.mesh.Body
    marker_group : (M,) int or str
        Group of each marker: an index into ``group_names`` or a group name.
    charts : dict of str -> SurfaceChart, optional
        Prebuilt charts (default: built from ``body`` for the groups used).
    regions : layoutopt.regions.Regions, optional
        Where markers may go; gives the bounds (default: the whole chart
        domain, ``v`` in ``[-pi, pi]``).
    group_names : sequence of str, optional
        Names that integer ``marker_group`` indexes (default ``body.group_names``).
    offset_mm : float, mm
        0 (default): positions are skin points. ``d / 2`` for markers of
        diameter ``d``: positions are marker centres, offset along the chart's
        smooth outward normal, and the Jacobian includes the normal's change.

    Attributes
    ----------
    n_params : int
        ``2 M``.
    param_index : (M, 2) int64
        ``[2 m, 2 m + 1]``: the entries of ``x`` that move marker ``m``.
    bounds : tuple of (n_params,) float64
        ``(lower, upper)``.
    charts : dict of str -> SurfaceChart
        The charts of the groups used.
    """

    def __init__(self, body, marker_group, *, charts=None, regions=None,
                 group_names: Sequence[str] | None = None, offset_mm: float = 0.0,
                 spacing_mm: float = 5.0):
        names = [str(g) for g in (body.group_names if group_names is None else group_names)]
        mg = np.asarray(marker_group)
        if mg.ndim != 1 or len(mg) == 0:
            _fail("marker_group", "a non-empty (M,) array of group indices or names", mg.shape)
        if mg.dtype.kind in "US":
            unknown = sorted(set(mg.tolist()) - set(names))
            if unknown:
                _fail("marker_group", f"group names among {names}", unknown)
            mg = np.array([names.index(g) for g in mg.tolist()], dtype=np.int64)
        else:
            mg = mg.astype(np.int64)
            if mg.min() < 0 or mg.max() >= len(names):
                _fail("marker_group", f"indices in 0..{len(names) - 1}", f"{mg.min()}..{mg.max()}")
        if not np.isfinite(offset_mm) or offset_mm < 0:
            _fail("offset_mm", "a finite offset >= 0", offset_mm)
        self.group_names = tuple(names)
        self.marker_group = mg
        self.offset_mm = float(offset_mm)
        self._cache = None
        used = [names[g] for g in np.unique(mg)]
        charts = {} if charts is None else dict(charts)
        missing = [g for g in used if g not in charts]
        charts.update(build_charts(body, missing, spacing_mm=spacing_mm) if missing else {})
        self.charts = {g: charts[g] for g in used}
        self._members = [(charts[names[g]], np.flatnonzero(mg == g)) for g in np.unique(mg)]
        per_marker = [_frame(charts[names[g]]) for g in mg]
        self._frame = {key: np.array([f[key] for f in per_marker]) for key in per_marker[0]}
        per_marker = [charts[names[g]] for g in mg]
        self._u_lo = np.array([c.u_range[0] for c in per_marker])
        self._u_hi = np.array([c.u_range[1] for c in per_marker])
        self.n_markers = len(mg)
        self.n_params = 2 * len(mg)
        self.param_index = np.arange(self.n_params, dtype=np.int64).reshape(-1, 2)
        lower = np.empty(self.n_params)
        upper = np.empty(self.n_params)
        for chart, idx in self._members:
            if regions is None:
                lo = np.array([chart.u_range[0], -np.pi])
                hi = np.array([chart.u_range[1], np.pi])
            else:

                lo, hi = bounds_for_group(regions, chart.group, chart=chart)
            lower[2 * idx], lower[2 * idx + 1] = lo[0], lo[1]
            upper[2 * idx], upper[2 * idx + 1] = hi[0], hi[1]
        self.bounds = (lower, upper)
        self.regions = regions

    def region_weight(self, x) -> tuple[np.ndarray, np.ndarray]:
        """Weight of each marker's place and its gradient (higher is better).

        The smooth map of :func:`layoutopt.regions.region_weight` with each
        group's chart (landmark bumps, minus ``exclude_weight`` where the
        allowed mask is off).

        Returns
        -------
        weight : (M,) float64
        gradient : (M, 2) float64
            d weight / d (u, v).
        """
        if self.regions is None:
            _fail("region_weight", "a parameterization built with regions", None)

        uv = self._split(x)
        w = np.empty(self.n_markers)
        grad = np.empty((self.n_markers, 2))
        for chart, idx in self._members:
            w[idx], grad[idx, 0], grad[idx, 1] = region_weight(
                self.regions, chart.group, uv[idx, 0], uv[idx, 1], chart=chart)
        return w, grad

    def region_margin(self, x) -> tuple[np.ndarray, np.ndarray]:
        """Smooth allowed-region constraint of each marker: ``>= 0`` inside (regions required).

        See :func:`layoutopt.regions.region_margin`. Use it as a hard
        constraint per marker: the box ``bounds`` alone lets markers into
        excluded zones, bands and places the chart's rays missed (where the
        chart's points are not on the skin).

        Returns
        -------
        value : (M,) float64
        gradient : (M, 2) float64
            d value / d (u, v).
        """
        if self.regions is None:
            _fail("region_margin", "a parameterization built with regions", None)

        uv = self._split(x)
        value = np.empty(self.n_markers)
        grad = np.empty((self.n_markers, 2))
        for chart, idx in self._members:
            value[idx], grad[idx, 0], grad[idx, 1] = region_margin(self.regions, chart, uv[idx, 0], uv[idx, 1])
        return value, grad

    def allowed(self, x) -> np.ndarray:
        """Whether each marker (M,) bool lies in its group's allowed region (regions required)."""
        if self.regions is None:
            _fail("allowed", "a parameterization built with regions", None)

        uv = self._split(x)
        out = np.empty(self.n_markers, dtype=bool)
        for chart, idx in self._members:
            out[idx] = allowed_mask(self.regions, chart, uv[idx, 0], uv[idx, 1])
        return out

    def random_params(self, rng=None, *, max_tries: int = 200) -> np.ndarray:
        """Parameters (n_params,) uniform in the bounds, each marker redrawn until allowed.

        Allowed: :meth:`allowed` and :meth:`region_margin` ``>= 0``. With no
        regions, uniform in the bounds. ``rng``: Generator, int seed or None.
        """
        rng = np.random.default_rng(rng)
        lower, upper = self.bounds
        x = rng.uniform(lower, upper)
        if self.regions is None:
            return x
        bad = self._not_allowed(x, np.ones(self.n_markers, dtype=bool))
        for _ in range(max_tries):
            if not bad.any():
                return x
            redrawn = np.flatnonzero(bad)
            idx = np.concatenate([2 * redrawn, 2 * redrawn + 1])
            x[idx] = rng.uniform(lower[idx], upper[idx])
            # only the redrawn markers can change their verdict: the tests are per marker
            bad[redrawn] = self._not_allowed(x, bad)[redrawn]
        _fail("random_params", f"allowed places within {max_tries} draws", f"{int(bad.sum())} markers left")

    def _not_allowed(self, x, which: np.ndarray) -> np.ndarray:
        """(M,) bool: the markers of ``which`` that are outside :meth:`allowed` or at ``region_margin < 0``
        (the others False); the per-marker tests of :meth:`random_params`, on those markers only."""
        uv = self._split(x)
        out = np.zeros(self.n_markers, dtype=bool)
        for chart, idx in self._members:
            sub = idx[which[idx]]
            if len(sub):
                u, v = uv[sub, 0], uv[sub, 1]
                out[sub] = ~allowed_mask(self.regions, chart, u, v) | (region_margin(self.regions, chart, u, v)[0] < 0)
        return out

    def _split(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (self.n_params,):
            _fail("x", f"shape ({self.n_params},)", x.shape)
        return x.reshape(-1, 2)

    def _evaluate(self, x, order: int):
        """Skin points and their derivatives up to ``order``, vectorised over markers (see ``_terms``)."""
        uv = self._split(x)
        u, v = uv[:, 0], uv[:, 1]
        radii = np.empty((_N_DERIVS[order], self.n_markers))
        uc = np.clip(u, self._u_lo, self._u_hi)
        vw = _wrap(v)
        for chart, idx in self._members:
            for k, (du, dv) in enumerate(_DERIVS[:_N_DERIVS[order]]):
                radii[k, idx] = chart.spline.ev(uc[idx], vw[idx], dx=du, dy=dv)
        return _terms(u, v, radii, order, **self._frame)

    def _with_normal(self, x, jacobian: bool):
        # One-entry cache: optimizers ask for positions, then the Jacobian, at the same x.
        key = np.asarray(x, dtype=np.float64).tobytes()
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1].copy(), self._cache[2].copy()
        p, p_u, p_v, p_uu, p_uv, p_vv, d = self._evaluate(x, 2)
        n, n_u, n_v = _normal(p_u, p_v, d, (p_uu, p_uv, p_vv))
        pos = p + self.offset_mm * n
        jac = np.stack([p_u + self.offset_mm * n_u, p_v + self.offset_mm * n_v], axis=2)
        self._cache = (key, pos, jac)
        return pos.copy(), jac.copy()

    def to_positions(self, x) -> np.ndarray:
        """Positions (M, 3) mm of the markers, each in its group frame."""
        if self.offset_mm:
            return self._with_normal(x, False)[0]
        return self._evaluate(x, 0)[0]

    def jacobian(self, x) -> np.ndarray:
        """d position / d (u, v) of each marker (M, 3, 2) (mm per unit of u, mm/rad)."""
        return self.positions_and_jacobian(x)[1]

    def positions_and_jacobian(self, x) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`to_positions` (M, 3) and :meth:`jacobian` (M, 3, 2) in one pass."""
        if self.offset_mm:
            return self._with_normal(x, True)
        p, p_u, p_v = self._evaluate(x, 1)
        return p, np.stack([p_u, p_v], axis=2)

    def skin_points(self, x) -> np.ndarray:
        """Skin points (M, 3) mm in the group frames (without ``offset_mm``)."""
        return self._evaluate(x, 0)[0]

    def normals(self, x) -> np.ndarray:
        """Outward unit normals (M, 3) of the charts' smooth surfaces at the markers."""
        uv = self._split(x)
        _, p_u, p_v = self._evaluate(x, 1)
        _, d, _ = _rays(uv[:, 0], uv[:, 1], **self._frame)
        return _normal(p_u, p_v, d)


# --------------------------------------------------------------------------- final placement


class SurfaceProjection(NamedTuple):
    """Closest body-surface points: what a layout file records for each marker.

    face_index : (N,) int64 ; barycentric : (N, 3) float64 ; normal : (N, 3) float64
    (unit, barycentric-interpolated vertex normals, outward) ; points : (N, 3) float64, mm.
    """

    face_index: np.ndarray
    barycentric: np.ndarray
    normal: np.ndarray
    points: np.ndarray


def project_to_surface(body, world_points, *, faces_mask=None) -> SurfaceProjection:
    """Closest point of the body surface to each point, with its face, barycentric and normal.

    Parameters
    ----------
    body : body_models.mesh.Body
        Or any object with ``vertices`` (V, 3) and ``faces`` (F, 3).
    world_points : (N, 3) float, mm
        Points in the world (rest) frame.
    faces_mask : (F,) bool, optional
        Restrict to these faces (e.g. one group's).

    Returns
    -------
    SurfaceProjection
        ``face_index`` into ``body.faces``; ``points`` in the world frame.
    """
    pts = np.asarray(world_points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or not np.isfinite(pts).all():
        _fail("world_points", "a finite (N, 3) array", pts.shape)
    vertices = np.asarray(body.vertices, dtype=np.float64)
    faces = np.asarray(body.faces, dtype=np.int64)
    index = np.arange(len(faces))
    if faces_mask is not None:
        index = np.flatnonzero(np.asarray(faces_mask, dtype=bool))
    mesh = body_mesh(body) if faces_mask is None else triangle_mesh(vertices, faces[index])
    points, _, tri = closest_points(mesh, pts)
    tri = np.asarray(tri, dtype=np.int64)
    bary = trimesh.triangles.points_to_barycentric(mesh.triangles[tri], points)
    body_face = index[tri]
    normal = surface_normals(body_mesh(body), body_face, bary)
    return SurfaceProjection(body_face, bary, normal, points)


class MarkerPlacement(NamedTuple):
    """Final markers on the body, as a layout file records them.

    positions : (M, 3) float64, mm -- marker centres in their group frames;
    surface_face : (M,) int64 ; surface_barycentric : (M, 3) float64 ;
    surface_point : (M, 3) float64, mm -- skin points, world rest pose ;
    surface_normal : (M, 3) float64 -- outward unit mesh normals, world ;
    surface_offset_mm : (M,) float64, mm. They satisfy
    ``R_g @ positions + t_g == surface_point + surface_offset_mm * surface_normal``.
    """

    positions: np.ndarray
    surface_face: np.ndarray
    surface_barycentric: np.ndarray
    surface_point: np.ndarray
    surface_normal: np.ndarray
    surface_offset_mm: np.ndarray


def place_markers(body, parameterization: SurfaceParameterization, x, *,
                  offset_mm: float | None = None) -> MarkerPlacement:
    """Put a parameterization's markers on the body's mesh: skin point, face, normal, centre.

    The chart's skin points are projected onto the group's own faces
    (:func:`project_to_surface`); the centre sits ``offset_mm`` along the mesh
    normal (default the parameterization's ``offset_mm``), and ``positions``
    are those centres in the group frames. They differ from
    ``parameterization.to_positions(x)`` by the chart's distance to the mesh
    (< 0.5 mm at grid nodes) plus, with an offset, the angle between the
    chart's smooth normal and the mesh's (a few degrees).

    Parameters
    ----------
    body : body_models.mesh.Body
    parameterization : SurfaceParameterization
    x : (n_params,) float
    offset_mm : float, optional, mm

    Returns
    -------
    MarkerPlacement
    """
    offset = parameterization.offset_mm if offset_mm is None else float(offset_mm)
    if not np.isfinite(offset) or offset < 0:
        _fail("offset_mm", "a finite offset >= 0", offset)
    local = parameterization.skin_points(x)
    names = list(parameterization.group_names)
    seg = np.array([_segment_index(body, names[g]) for g in parameterization.marker_group])
    X = np.asarray(body.skeleton.rest_transforms, dtype=np.float64)[seg]
    world = np.einsum("mij,mj->mi", X[:, :3, :3], local) + X[:, :3, 3]
    fg = face_groups(body)
    body_groups = [str(g) for g in body.group_names]
    m = len(local)
    face = np.empty(m, np.int64)
    bary = np.empty((m, 3))
    point = np.empty((m, 3))
    normal = np.empty((m, 3))
    for g in np.unique(parameterization.marker_group):
        idx = np.flatnonzero(parameterization.marker_group == g)
        proj = project_to_surface(body, world[idx], faces_mask=fg == body_groups.index(names[g]))
        face[idx], bary[idx], normal[idx], point[idx] = proj.face_index, proj.barycentric, proj.normal, proj.points
    centre = point + offset * normal
    positions = np.einsum("mji,mj->mi", X[:, :3, :3], centre - X[:, :3, 3])
    return MarkerPlacement(positions, face, bary, point, normal, np.full(m, offset))


def marker_offset(skin_points, normals, *, diameter_mm: float) -> np.ndarray:
    """Marker centres (N, 3) mm: skin points moved out along the normals by the marker radius.

    >>> marker_offset([[0.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]], diameter_mm=14.0).tolist()
    [[0.0, 0.0, 7.0]]
    """
    p = np.asarray(skin_points, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    if p.shape != n.shape or p.ndim != 2 or p.shape[1] != 3:
        _fail("skin_points and normals", "two (N, 3) arrays", f"{p.shape} and {n.shape}")
    if not np.isfinite(diameter_mm) or diameter_mm < 0:
        _fail("diameter_mm", "a finite diameter >= 0", diameter_mm)
    return p + 0.5 * diameter_mm * n
