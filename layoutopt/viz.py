"""3D pictures of a layout on its body: numbered markers coloured by group, worst shapes highlighted.

Two uses:

- :func:`plot_layout_3d` builds a pyvista plotter with the body, the markers
  as spheres sitting on the skin, their numbers, and optionally the worst
  triangle pairs of ``layoutopt check`` drawn as coloured triangles. In
  Jupyter call :func:`use_notebook_backend` first: interactive through
  pyvista's trame backend where it is installed, a static image otherwise.
- :func:`render_layout_views` and :func:`render_group_views` render
  orthographic (parallel-projection) pictures off-screen for the placement
  sheet: the images and, for every marker, where its centre falls in the
  image (pixels) and whether the camera sees it. Visibility is decided by
  ray casting from the camera against the body (so a marker on the back is
  not numbered in the front view); the sheet draws the numbers itself.

Markers are numbered 1..M in layout order (:func:`marker_numbers`). Group
colours are those of :func:`body_models.viz.group_colours` (one qualitative
palette for the whole project).

pyvista and matplotlib are imported at the top: import this module only where pictures are made.

Marker centres in the world rest pose come from the layout's surface
records (``surface_point + surface_offset_mm * surface_normal``) when every
marker has one, otherwise from the group rest transforms of ``body``
(:func:`marker_world_centres`). A sphere drawn with a display radius ``r``
(the marker radius times ``marker_scale``) is centred ``r`` above the skin
point along the skin normal, so an enlarged marker still sits on the skin.
"""
from __future__ import annotations

import copy
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import pyvista as pv
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from scipy import ndimage

from body_models.meshqueries import body_mesh, cast_rays
from body_models.viz import group_colours
from layoutopt.errors import LayoutoptError
from layoutopt.layout_check import layout_rest_transforms
from layoutopt.surface import face_groups

__all__ = [
    "HIGHLIGHT_COLOURS",
    "LayoutView",
    "VIEW_DIRECTIONS",
    "VizError",
    "cutaway_face_mask",
    "highlight_shapes",
    "marker_display_centres",
    "marker_numbers",
    "marker_world_centres",
    "plot_layout_3d",
    "project_parallel",
    "render_group_views",
    "render_layout_views",
    "use_notebook_backend",
    "view_basis",
    "visible_points",
]

_log = logging.getLogger(__name__)

VIEW_DIRECTIONS = {
    "front": (0.0, -1.0, 0.0),
    "back": (0.0, 1.0, 0.0),
    "left": (1.0, 0.0, 0.0),
    "right": (-1.0, 0.0, 0.0),
    "front-left": (math.sqrt(0.5), -math.sqrt(0.5), 0.0),
    "back-left": (math.sqrt(0.5), math.sqrt(0.5), 0.0),
    "back-right": (-math.sqrt(0.5), math.sqrt(0.5), 0.0),
    "front-right": (-math.sqrt(0.5), -math.sqrt(0.5), 0.0),
    "top-front": (0.0, -0.5, math.sqrt(0.75)),
}
"""Unit directions from the body towards the camera (world, Z up, the body faces -Y,
its left at +X). ``left`` looks at the subject's left side."""

VIEW_LABELS = {
    "front": "front",
    "back": "back",
    "left": "left side (subject's left)",
    "right": "right side (subject's right)",
    "front-left": "front-left",
    "back-left": "back-left",
    "back-right": "back-right",
    "front-right": "front-right",
    "top-front": "from above, front",
}
"""Caption of each named view; left and right are always the subject's."""

HIGHLIGHT_COLOURS = ("#ff00ff", "#00b3ff", "#ff8c00", "#00d26a", "#8b4513", "#000000")
"""Colours of highlighted worst cases, in order (distinct from the group colours' hues)."""

SKIN_GREY = (0.86, 0.84, 0.82)
BODY_TINT = 0.35
"""Share of the group colour in the body's colour on sheet pictures (the rest is skin grey)."""


class VizError(LayoutoptError):
    """Bad arguments to a layout picture (unknown view, marker name, group)."""


@dataclass(frozen=True, eq=False)
class LayoutView:
    """One rendered orthographic view of a layout.

    Attributes
    ----------
    name : str
        View name (a key of :data:`VIEW_DIRECTIONS`).
    label : str
        Caption, e.g. ``"left side (subject's left)"``.
    image : (H, W, 3) uint8
        The picture.
    marker_xy : (M, 2) float64, px
        Column and row of every marker centre in the image (row 0 at the top).
    marker_visible : (M,) bool
        The camera sees the marker (and, for a group view, it is in the group).
    mm_per_px : float, mm
        Scale of the picture (the same across the views of one call).
    direction : (3,) float64
        Unit direction from the body to the camera.
    group : str or None
        The group a close-up shows; None for a whole-body view.
    """

    name: str
    label: str
    image: np.ndarray
    marker_xy: np.ndarray
    marker_visible: np.ndarray
    mm_per_px: float
    direction: np.ndarray
    group: str | None = None


def marker_numbers(layout) -> np.ndarray:
    """Number of each marker on sheets and pictures: 1..M in layout order.

    >>> from layoutopt.layout_file import BodyInfo, Layout
    >>> lay = Layout(names=("A1", "A2", "A3"), group_names=("head",), group_parents=(None,),
    ...              marker_group=[0, 0, 0], positions=[[0, 0, 1], [0, 1, 0], [1, 0, 0]],
    ...              body=BodyInfo("default", "", 1666.0))
    >>> marker_numbers(lay).tolist()
    [1, 2, 3]
    """
    return np.arange(1, layout.n_markers + 1, dtype=np.int64)


def marker_world_centres(layout, body=None) -> np.ndarray:
    """Marker centres (M, 3) mm in the world rest pose.

    From the surface records when every marker has one, otherwise from the
    group rest transforms of ``body`` (or of the default body scaled as the
    layout says; see :func:`layoutopt.layout_check.layout_rest_transforms`).
    """
    if layout.has_surface.all():
        return layout.surface_centres_world()
    x, _ = layout_rest_transforms(layout, body)
    x = x[layout.marker_group]
    return np.einsum("mij,mj->mi", x[:, :3, :3], layout.positions) + x[:, :3, 3]


def marker_display_centres(layout, body=None, *, marker_scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Centres (M, 3) mm and radii (M,) mm of the marker spheres as drawn.

    The drawn radius is ``marker_scale * marker_diameter_mm / 2``. With a
    surface record the sphere sits on the skin: its centre is the radius
    above ``surface_point`` along ``surface_normal``; otherwise it is the
    layout's centre moved out along its offset by the enlargement.
    """
    if not (isinstance(marker_scale, (int, float)) and marker_scale > 0 and math.isfinite(marker_scale)):
        raise VizError(f"marker_scale: expected a positive number, got {marker_scale!r}")
    radius = 0.5 * float(marker_scale) * layout.marker_diameter_mm
    centres = marker_world_centres(layout, body)
    known = layout.has_surface
    out = centres.copy()
    out[known] = layout.surface_point[known] + radius[known, None] * layout.surface_normal[known]
    return out, radius


def view_basis(direction) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Camera frame of a view: ``(d, right, up)``, unit vectors (world).

    ``d`` points from the body to the camera; ``up`` is world Z made
    orthogonal to ``d`` (world -Y for a view straight from above); ``right``
    is image-right.

    >>> d, right, up = view_basis((0.0, -1.0, 0.0))   # front view: the subject's left on the right
    >>> right.round(6).tolist(), up.round(6).tolist()
    ([1.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    """
    d = np.asarray(direction, dtype=np.float64)
    n = np.linalg.norm(d)
    if d.shape != (3,) or not np.isfinite(n) or n == 0:
        raise VizError(f"direction: expected a non-zero 3-vector, got {np.asarray(direction).tolist()}")
    d = d / n
    z = np.array([0.0, 0.0, 1.0])
    up = z - (z @ d) * d
    if np.linalg.norm(up) < 1e-6:  # straight from above or below: world -Y (or +Y) up, made orthogonal
        up = np.array([0.0, 1.0, 0.0]) * (-1.0 if d[2] > 0 else 1.0)
        up = up - (up @ d) * d
    up /= np.linalg.norm(up)
    right = np.cross(-d, up) + 0.0  # + 0.0: no negative zeros
    return d, right, up


def project_parallel(points, focal, direction, mm_per_px: float, size) -> np.ndarray:
    """Pixel coordinates (N, 2) ``(column, row)`` of points in an orthographic view.

    Parameters
    ----------
    points : (N, 3) float, mm
    focal : (3,) float, mm
        The world point at the image centre.
    direction : (3,) float
        From the body to the camera.
    mm_per_px : float, mm
    size : (int, int)
        Image ``(width, height)`` in pixels.

    >>> project_parallel([[10.0, 0.0, 20.0]], [0, 0, 0], (0, -1, 0), 1.0, (100, 50)).tolist()
    [[60.0, 5.0]]
    """
    _, right, up = view_basis(direction)
    p = np.asarray(points, dtype=np.float64) - np.asarray(focal, dtype=np.float64)
    w, h = size
    return np.stack([0.5 * w + (p @ right) / mm_per_px, 0.5 * h - (p @ up) / mm_per_px], axis=1)


def visible_points(mesh, points, direction, *, radius=0.0, face_mask=None, partial: bool = False) -> np.ndarray:
    """Whether each point is seen by an orthographic camera looking along ``-direction``.

    A point is hidden when a ray from the camera towards it hits the mesh more
    than ``radius`` before reaching it (a sphere of that radius around the
    point is in front of any skin it touches).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The occluder (the body's rest-pose mesh).
    points : (N, 3) float, mm
    direction : (3,) float
        From the body to the camera.
    radius : float or (N,) float, mm
    face_mask : (F,) bool, optional
        Only these faces occlude (e.g. a cutaway).
    partial : bool
        Count a sphere of ``radius`` as seen when its centre or any of four
        points at 0.8 ``radius`` from it across the view is seen (a marker
        peeking out from behind a silhouette).

    Returns
    -------
    (N,) bool
    """
    d, right, up = view_basis(direction)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    radius = np.broadcast_to(np.asarray(radius, dtype=np.float64), (len(pts),))
    if partial:
        shifts = 0.8 * np.array([[0, 0, 0], right, -right, up, -up], dtype=np.float64)
        samples = (pts[None] + shifts[:, None, :] * radius[None, :, None]).reshape(-1, 3)
        sample_radius = np.concatenate([radius] + [0.6 * radius] * 4)
        seen = visible_points(mesh, samples, d, radius=sample_radius, face_mask=face_mask)
        return seen.reshape(5, len(pts)).any(axis=0)
    reach = float(np.ptp(mesh.vertices, axis=0).max()) * 2.0 + 1000.0
    origins = pts + reach * d
    dirs = np.broadcast_to(-d, pts.shape).copy()
    locations, ray, tri = cast_rays(mesh, origins, dirs, multiple_hits=True)
    visible = np.ones(len(pts), dtype=bool)
    if len(ray):
        t = np.einsum("ij,ij->i", locations - origins[ray], dirs[ray])
        blocking = t < reach - radius[ray] - 1e-6
        if face_mask is not None:
            blocking &= np.asarray(face_mask, dtype=bool)[tri]
        visible[np.unique(ray[blocking])] = False
    return visible


def _uncut_groups(body, group: str) -> np.ndarray:
    """Body group indices never cut away in a close-up of ``group``: itself, its parent and children.

    The arms are cut from a thorax close-up (they hide its sides).
    """
    groups = [str(g) for g in body.group_names]
    segments = [str(s) for s in body.skeleton.segment_names]
    parents = np.asarray(body.skeleton.segment_parents)
    keep = {group}
    if group in segments:
        s = segments.index(group)
        if parents[s] >= 0:
            keep.add(segments[parents[s]])
        keep.update(segments[c] for c in np.flatnonzero(parents == s))
    if group == "thorax":
        keep -= {g for g in keep if g.startswith(("upperarm", "forearm"))}
    return np.array([groups.index(g) for g in keep if g in groups], dtype=np.int64)


def cutaway_face_mask(body, group: str, direction, *, cell_mm: float = 15.0, clearance_mm: float = 10.0) -> np.ndarray:
    """Faces (F,) bool to keep in a close-up of ``group``: those not in front of it.

    A face of another part of the body (not the group's parent or child
    segment; the arms do count for the thorax) is cut away when it lies over the
    group's silhouette (on a grid of ``cell_mm`` cells, dilated by one cell)
    and more than ``clearance_mm`` nearer the camera than the group's own
    skin there, e.g. the arm in front of the thorax in a side view, or the
    other leg in a view of the inner thigh.
    """
    groups = [str(g) for g in body.group_names]
    if group not in groups:
        raise VizError(f"group: expected one of {groups}, got {group!r}")
    gi = groups.index(group)
    kept = _uncut_groups(body, group)
    d, right, up = view_basis(direction)
    vertices = np.asarray(body.vertices, dtype=np.float64)
    faces = np.asarray(body.faces, dtype=np.int64)
    fg = face_groups(body)
    own = vertices[np.asarray(body.vertex_group) == gi]
    a, b, depth = own @ right, own @ up, own @ d
    lo = np.array([a.min(), b.min()]) - 2 * cell_mm
    shape = (np.ceil((np.array([a.max(), b.max()]) + 2 * cell_mm - lo) / cell_mm).astype(int) + 1)
    grid = np.full(tuple(shape), -np.inf)
    ia = ((a - lo[0]) / cell_mm).astype(int)
    ib = ((b - lo[1]) / cell_mm).astype(int)
    np.maximum.at(grid, (ia, ib), depth)
    grid = ndimage.maximum_filter(grid, size=3, mode="constant", cval=-np.inf)
    centroid = vertices[faces].mean(axis=1)
    ca = ((centroid @ right - lo[0]) / cell_mm).astype(int)
    cb = ((centroid @ up - lo[1]) / cell_mm).astype(int)
    inside = (ca >= 0) & (ca < shape[0]) & (cb >= 0) & (cb < shape[1])
    front = np.full(len(faces), -np.inf)
    front[inside] = grid[ca[inside], cb[inside]]
    inside &= np.isfinite(front)  # over the group's silhouette, not just its bounding box
    cut = ~np.isin(fg, kept) & inside & (centroid @ d > front + clearance_mm)
    return ~cut


def _check_views(views) -> list[str]:
    views = [views] if isinstance(views, str) else list(views)
    unknown = [v for v in views if v not in VIEW_DIRECTIONS]
    if unknown or not views:
        raise VizError(f"views: expected names among {list(VIEW_DIRECTIONS)}, got {unknown or 'none'}")
    return views


def _unit_sphere(resolution: int = 14):
    sphere = pv.Sphere(radius=1.0, theta_resolution=resolution, phi_resolution=resolution)
    return np.asarray(sphere.points, dtype=np.float64), sphere.faces.reshape(-1, 4)[:, 1:]


def _spheres(centres, radii, colours, resolution: int = 14):
    """One PolyData of spheres with per-point RGB (uint8) in ``rgb``."""
    vs, fs = _unit_sphere(resolution)
    n = len(centres)
    points = (vs[None] * np.asarray(radii)[:, None, None] + np.asarray(centres)[:, None, :]).reshape(-1, 3)
    faces = (fs[None] + (np.arange(n) * len(vs))[:, None, None]).reshape(-1, 3)
    mesh = pv.PolyData(points, np.hstack([np.full((len(faces), 1), 3), faces]).ravel())
    rgb = np.repeat(np.round(np.asarray(colours) * 255).astype(np.uint8), len(vs), axis=0)
    mesh.point_data["rgb"] = rgb
    return mesh


def _body_polydata(body, colours, face_mask=None):
    faces = np.asarray(body.faces, dtype=np.int64)
    if face_mask is not None:
        faces = faces[np.asarray(face_mask, dtype=bool)]
    mesh = pv.PolyData(np.asarray(body.vertices, dtype=np.float64),
                       np.hstack([np.full((len(faces), 1), 3), faces]).ravel())
    mesh.point_data["rgb"] = colours
    return mesh


def _layout_colours(layout) -> np.ndarray:
    """(G, 3) float RGB of the layout's groups."""
    return group_colours(layout.group_names)


def _body_colours(body, *, highlight: str | None = None, tint: float = BODY_TINT) -> np.ndarray:
    """(V, 3) uint8: skin grey tinted by group colour; with ``highlight`` only that group tinted."""
    palette = np.vstack([group_colours(body.group_names), SKIN_GREY])
    vg = np.asarray(body.vertex_group)
    group = palette[np.where(vg >= 0, vg, len(body.group_names))]
    weight = np.full(len(vg), tint)
    if highlight is not None:
        groups = [str(g) for g in body.group_names]
        weight = np.where(vg == groups.index(highlight), 0.5, 0.0)
    colours = (1 - weight[:, None]) * np.asarray(SKIN_GREY) + weight[:, None] * group
    return np.round(colours * 255).astype(np.uint8)


def _start_plotter(size, off_screen=True):
    """A white plotter; off-screen ones skip multi-sampling (3x faster in software GL)."""
    theme = copy.deepcopy(pv.global_theme)
    if off_screen:
        try:
            pv.vtk_verbosity("off")  # silences VTK's "bad X server connection" notice
        except (AttributeError, ValueError):  # older pyvista
            pass
        theme.multi_samples = 1
    plotter = pv.Plotter(off_screen=off_screen, window_size=[int(size[0]), int(size[1])], theme=theme)
    plotter.set_background("white")
    return plotter


def _snapshot(plotter, focal, direction, mm_per_px, size) -> np.ndarray:
    d, _, up = view_basis(direction)
    focal = np.asarray(focal, dtype=np.float64)
    plotter.window_size = [int(size[0]), int(size[1])]
    cam = plotter.camera
    cam.parallel_projection = True
    cam.focal_point = tuple(focal)
    cam.position = tuple(focal + 5000.0 * d)
    cam.up = tuple(up)
    cam.parallel_scale = 0.5 * size[1] * mm_per_px
    cam.clipping_range = (1.0, 20000.0)
    plotter.render()
    image = plotter.screenshot(return_img=True)
    return np.ascontiguousarray(image[..., :3])


def _save_strip(views: Sequence[LayoutView], path) -> Path:
    """Write views side by side with their captions and numbers as a PNG (matplotlib)."""
    widths = [v.image.shape[1] for v in views]
    height = max(v.image.shape[0] for v in views)
    dpi = 100.0
    fig = Figure(figsize=(sum(widths) / dpi, (height + 40) / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    x0 = 0.0
    for v, w in zip(views, widths):
        ax = fig.add_axes((x0 / sum(widths), 0.0, w / sum(widths), height / (height + 40)))
        ax.imshow(v.image)
        ax.set_axis_off()
        ax.set_title(v.label, fontsize=10)
        x0 += w
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path


def render_layout_views(body, layout, path=None, views=("front", "back", "left", "right"), *,
                        window_size=None, marker_scale: float = 1.0, margin_mm: float = 40.0) -> list[LayoutView]:
    """Orthographic off-screen pictures of the whole body with the layout's markers.

    Every view has the same scale (mm per pixel), so sizes compare across
    views. The body is skin grey lightly tinted by group; the markers are
    spheres in their group's colour.

    Parameters
    ----------
    body : body_models.mesh.Body
        The body the layout was designed on (rest pose).
    layout : layoutopt.layout_file.Layout
    path : str or Path, optional
        Also write the views side by side as a PNG.
    views : sequence of str
        Names from :data:`VIEW_DIRECTIONS`.
    window_size : (int, int), optional
        Pixels ``(width, height)`` of every view. Default: 1400 px high and as
        wide as each view's extent needs.
    marker_scale : float
        Draw markers this many times their real diameter (still on the skin).
    margin_mm : float, mm
        Space around the body.

    Returns
    -------
    list of LayoutView
        One per view, in order.
    """
    views = _check_views(views)
    vertices = np.asarray(body.vertices, dtype=np.float64)
    centres, radius = marker_display_centres(layout, body, marker_scale=marker_scale)
    true_centres = marker_world_centres(layout, body)
    colours = _layout_colours(layout)[layout.marker_group]
    low, high = vertices.min(axis=0), vertices.max(axis=0)
    focal = 0.5 * (low + high)
    extents = []
    for v in views:
        _, right, up = view_basis(VIEW_DIRECTIONS[v])
        rel = vertices - focal
        extents.append((2 * np.abs(rel @ right).max() + 2 * margin_mm, 2 * np.abs(rel @ up).max() + 2 * margin_mm))
    extents = np.asarray(extents)
    if window_size is None:
        height_px = 1400
        mm_per_px = float(extents[:, 1].max()) / height_px
        sizes = [(int(math.ceil(w / mm_per_px)), height_px) for w in extents[:, 0]]
    else:
        w, h = int(window_size[0]), int(window_size[1])
        if w <= 0 or h <= 0:
            raise VizError(f"window_size: expected two positive pixel counts, got {window_size}")
        mm_per_px = float(max((extents[:, 0] / w).max(), (extents[:, 1] / h).max()))
        sizes = [(w, h)] * len(views)
    mesh = body_mesh(body)
    plotter = _start_plotter(sizes[0])
    try:
        plotter.add_mesh(_body_polydata(body, _body_colours(body)), scalars="rgb", rgb=True,
                         smooth_shading=True, show_scalar_bar=False)
        plotter.add_mesh(_spheres(centres, radius, colours), scalars="rgb", rgb=True, smooth_shading=True,
                         show_scalar_bar=False, ambient=0.25)
        out = []
        for v, size in zip(views, sizes):
            direction = np.asarray(VIEW_DIRECTIONS[v], dtype=np.float64)
            image = _snapshot(plotter, focal, direction, mm_per_px, size)
            xy = project_parallel(true_centres, focal, direction, mm_per_px, (image.shape[1], image.shape[0]))
            seen = visible_points(mesh, centres, direction, radius=radius, partial=True)
            out.append(LayoutView(v, VIEW_LABELS[v], image, xy, seen, mm_per_px, direction / np.linalg.norm(direction)))
    finally:
        plotter.close()
    if path is not None:
        _save_strip(out, path)
    return out


def _group_view_quality(mesh, body, layout, group, names, *, marker_scale):
    """Per candidate view: quality (V, M_g) (visible * facing), cutaway masks, partly visible (V, M_g)."""
    members = layout.group_members(group)
    centres, radius = marker_display_centres(layout, body, marker_scale=marker_scale)
    normals = layout.surface_normal[members]
    if not layout.has_surface[members].all():  # no skin normal: use the direction from the group's middle
        rel = centres[members] - centres[members].mean(axis=0)
        normals = rel / np.maximum(np.linalg.norm(rel, axis=1, keepdims=True), 1e-9)
    quality, masks, partly = [], [], []
    for name in names:
        d = np.asarray(VIEW_DIRECTIONS[name], dtype=np.float64)
        d /= np.linalg.norm(d)
        keep = cutaway_face_mask(body, group, d)
        seen = visible_points(mesh, centres[members], d, radius=radius[members], face_mask=keep)
        quality.append(seen * np.clip(normals @ d, 0.0, None))
        masks.append(keep)
        partly.append(visible_points(mesh, centres[members], d, radius=radius[members], face_mask=keep,
                                     partial=True))
    return np.asarray(quality), masks, np.asarray(partly)


def render_group_views(body, layout, group: str, *, n_views: int = 2, candidates=None, height_px: int = 900,
                       marker_scale: float = 1.0, margin_mm: float = 60.0) -> list[LayoutView]:
    """Close-ups of one group: the views that best show its markers, others cut away.

    The views are chosen greedily among ``candidates`` so that every marker
    of the group faces the camera squarely in at least one of them (the
    quality of a view for a marker is ``normal . direction`` when the marker
    is visible, 0 otherwise). Body parts in front of the group are cut away
    (:func:`cutaway_face_mask`); the group's own skin is tinted with its
    colour.

    Parameters
    ----------
    body, layout
        As in :func:`render_layout_views`.
    group : str
        A group of the layout.
    n_views : int
        Views to return.
    candidates : sequence of str, optional
        View names to choose from (default: the eight horizontal ones, plus
        ``top-front`` for the head).
    height_px : int
        Image height; the width follows the group's extent.

    Returns
    -------
    list of LayoutView
        ``marker_visible`` is False for markers of other groups.
    """
    if group not in layout.group_names:
        raise VizError(f"group: expected one of {list(layout.group_names)}, got {group!r}")
    if group not in [str(g) for g in body.group_names]:
        raise VizError(f"group: {group!r} is not a segment group of the body {list(body.group_names)}")
    if candidates is None:
        candidates = [k for k in VIEW_DIRECTIONS if k != "top-front"] + (["top-front"] if group == "head" else [])
    candidates = _check_views(candidates)
    n_views = int(n_views)
    if not 1 <= n_views <= len(candidates):
        raise VizError(f"n_views: expected 1..{len(candidates)}, got {n_views}")
    vertices = np.asarray(body.vertices, dtype=np.float64)
    mesh = body_mesh(body)
    quality, masks, partly = _group_view_quality(mesh, body, layout, group, candidates, marker_scale=marker_scale)
    chosen, best = [], np.zeros(quality.shape[1])
    for _ in range(n_views):
        gain = np.maximum(quality, best).sum(axis=1) + 1e-3 * quality.sum(axis=1)
        gain[chosen] = -np.inf
        k = int(np.argmax(gain))
        chosen.append(k)
        best = np.maximum(best, quality[k])
    members = layout.group_members(group)
    centres, radius = marker_display_centres(layout, body, marker_scale=marker_scale)
    true_centres = marker_world_centres(layout, body)
    colours = _layout_colours(layout)[layout.marker_group[members]]
    gi = [str(g) for g in body.group_names].index(group)
    own = vertices[np.asarray(body.vertex_group) == gi]
    pts = np.vstack([own, centres[members]])
    out = []
    plotter = _start_plotter((height_px, height_px))
    try:
        for k in chosen:
            name = candidates[k]
            d, right, up = view_basis(VIEW_DIRECTIONS[name])
            a, b = pts @ right, pts @ up
            focal = 0.5 * (a.min() + a.max()) * right + 0.5 * (b.min() + b.max()) * up + (pts @ d).mean() * d
            width_mm = a.max() - a.min() + 2 * margin_mm
            height_mm = b.max() - b.min() + 2 * margin_mm
            mm_per_px = height_mm / height_px
            size = (int(math.ceil(max(width_mm, 0.45 * height_mm) / mm_per_px)), int(height_px))
            plotter.clear_actors()
            plotter.add_mesh(_body_polydata(body, _body_colours(body, highlight=group), masks[k]), scalars="rgb",
                             rgb=True, smooth_shading=True, show_scalar_bar=False)
            plotter.add_mesh(_spheres(centres[members], radius[members], colours), scalars="rgb", rgb=True,
                             smooth_shading=True, show_scalar_bar=False, ambient=0.25)
            image = _snapshot(plotter, focal, d, mm_per_px, size)
            xy = project_parallel(true_centres, focal, d, mm_per_px, (image.shape[1], image.shape[0]))
            seen = np.zeros(layout.n_markers, dtype=bool)
            seen[members] = partly[k]
            out.append(LayoutView(name, VIEW_LABELS[name], image, xy, seen, mm_per_px, d, group=group))
    finally:
        plotter.close()
    return out


def highlight_shapes(layout, highlight_pairs) -> list[tuple[int, list[np.ndarray]]]:
    """Marker index groups to draw for each highlighted worst case.

    Parameters
    ----------
    layout : Layout
    highlight_pairs : sequence
        Worst cases as ``layoutopt check`` lists them (dicts with ``markers``,
        e.g. the two triangles of a congruent pair: 6 names), or plain
        sequences of marker names.

    Returns
    -------
    list of (k, shapes)
        ``k`` the case's position in ``highlight_pairs``; ``shapes`` a list of
        (3,) triangles, or (2,) segments, of marker indices. Names are read
        three at a time; a leftover marker is joined to the last triangle's
        first marker, two leftovers form a segment.

    >>> from layoutopt.layout_file import BodyInfo, Layout
    >>> lay = Layout(names=tuple("ABCDEF"), group_names=("head",), group_parents=(None,),
    ...              marker_group=[0] * 6, positions=np.eye(6, 3) + np.arange(6)[:, None],
    ...              body=BodyInfo("default", "", 1666.0))
    >>> [[s.tolist() for s in shapes] for _, shapes in highlight_shapes(lay, [{"markers": list("ABCDEF")}])]
    [[[0, 1, 2], [3, 4, 5]]]
    """
    names = list(layout.names)
    out = []
    for k, case in enumerate(highlight_pairs or ()):
        markers = case.get("markers", ()) if isinstance(case, dict) else case
        if isinstance(markers, str):
            raise VizError(f"highlight_pairs[{k}]: expected a sequence of marker names, got the string {markers!r}")
        unknown = [m for m in markers if m not in names]
        if unknown:
            raise VizError(f"highlight_pairs[{k}]: expected marker names of the layout, got unknown {unknown}")
        index = [names.index(m) for m in markers]
        shapes = [np.array(index[i:i + 3]) for i in range(0, len(index) - len(index) % 3, 3)]
        rest = index[len(index) - len(index) % 3:]
        if len(rest) == 2:
            shapes.append(np.array(rest))
        elif len(rest) == 1 and shapes:
            shapes.append(np.array([shapes[-1][0], rest[0]]))
        if shapes:
            out.append((k, shapes))
    return out


def plot_layout_3d(body, layout, *, plotter=None, highlight_pairs=None, show_labels: bool = True,
                   off_screen=None, marker_scale: float = 1.0, body_opacity: float | None = None,
                   view: str = "front", window_size=(1000, 1100)):
    """A pyvista scene of the layout on its body: markers as spheres on the skin, numbered.

    Parameters
    ----------
    body : body_models.mesh.Body
    layout : Layout
    plotter : pyvista.Plotter, optional
        Draw into this plotter (default: a new one).
    highlight_pairs : sequence, optional
        Worst cases to draw as coloured triangles, e.g.
        ``check_layout(layout)["worst"][:3]`` (see :func:`highlight_shapes`);
        case ``k`` takes ``HIGHLIGHT_COLOURS[k]``: its triangles (filled, with
        thick edges) and a halo around each of its markers.
    show_labels : bool
        Marker numbers (1..M, :func:`marker_numbers`) just above each marker,
        hidden when the marker is.
    off_screen : bool, optional
        Default: pyvista's ``OFF_SCREEN`` setting (``PYVISTA_OFF_SCREEN=true``).
    marker_scale : float
        Draw markers this many times their diameter.
    body_opacity : float, optional
        Default 1, or 0.55 with highlights so triangles through the body show.
    view : str
        Initial camera (a name of :data:`VIEW_DIRECTIONS`).
    window_size : (int, int)

    Returns
    -------
    pyvista.Plotter
        Call ``.show()`` (in Jupyter see :func:`use_notebook_backend`) or ``.screenshot(path)``.
    """
    _check_views([view])
    centres, radius = marker_display_centres(layout, body, marker_scale=marker_scale)
    shapes = highlight_shapes(layout, highlight_pairs)
    if body_opacity is None:
        body_opacity = 0.55 if shapes else 1.0
    if plotter is None:
        plotter = _start_plotter(window_size, off_screen=pv.OFF_SCREEN if off_screen is None else bool(off_screen))
    if body_opacity < 1.0:
        plotter.enable_depth_peeling()
    plotter.add_mesh(_body_polydata(body, _body_colours(body)), scalars="rgb", rgb=True, smooth_shading=True,
                     show_scalar_bar=False, opacity=float(body_opacity), name="body")
    colours = _layout_colours(layout)[layout.marker_group]
    plotter.add_mesh(_spheres(centres, radius, colours), scalars="rgb", rgb=True, smooth_shading=True,
                     show_scalar_bar=False, ambient=0.25, name="markers")
    for k, case_shapes in shapes:
        colour = HIGHLIGHT_COLOURS[k % len(HIGHLIGHT_COLOURS)]
        used = np.unique(np.concatenate(case_shapes))
        plotter.add_mesh(pv.PolyData(centres[used]).glyph(geom=pv.Sphere(radius=1.0), scale=False,
                                                          factor=float(2.0 * radius[used].max()), orient=False),
                         color=colour, opacity=0.35, name=f"halo{k}")
        for j, s in enumerate(case_shapes):
            pts = centres[s]
            if len(s) == 3:
                plotter.add_mesh(pv.PolyData(pts, np.array([3, 0, 1, 2])), color=colour, opacity=0.5,
                                 name=f"worst{k}_{j}")
                ring = np.vstack([pts, pts[:1]])
                plotter.add_mesh(pv.lines_from_points(ring).tube(radius=2.5), color=colour, name=f"edges{k}_{j}")
            else:
                plotter.add_mesh(pv.Line(pts[0], pts[1]).tube(radius=2.5), color=colour, name=f"worst{k}_{j}")
    if show_labels:
        label_at = centres + np.array([0.0, 0.0, 1.0]) * (radius[:, None] + 6.0)
        plotter.add_point_labels(label_at, [str(n) for n in marker_numbers(layout)], font_size=12, bold=True,
                                 text_color="black", shape=None, show_points=False, always_visible=False,
                                 name="numbers")
    d, _, up = view_basis(VIEW_DIRECTIONS[view])
    vertices = np.asarray(body.vertices, dtype=np.float64)
    low, high = vertices.min(axis=0), vertices.max(axis=0)
    focal = 0.5 * (low + high)
    plotter.camera.focal_point = tuple(focal)
    plotter.camera.view_angle = 30.0
    distance = 1.08 * 0.5 * float(high[2] - low[2]) / math.tan(math.radians(15.0)) + float(np.ptp(vertices[:, 1]))
    plotter.camera.position = tuple(focal + distance * d)
    plotter.camera.up = tuple(up)
    return plotter


def use_notebook_backend() -> str:
    """Choose pyvista's Jupyter backend: ``'trame'`` (interactive) when available, else ``'static'``.

    Returns the backend chosen. Off-screen sessions (``PYVISTA_OFF_SCREEN``)
    always get ``'static'``.
    """
    if not pv.OFF_SCREEN:
        try:
            pv.set_jupyter_backend("trame")
            return "trame"
        except Exception as exc:  # noqa: BLE001 - any failure (trame missing, no server) means static
            _log.info("trame backend not available (%s); using static images", exc)
    pv.set_jupyter_backend("static")
    return "static"
