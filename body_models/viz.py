"""Off-screen pictures of bodies: coloured by segment group, at rest or posed.

Imports pyvista and matplotlib (import this module only where pictures are
made); rendering happens off-screen (``pyvista.OFF_SCREEN = True``).
"""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pyvista as pv
from matplotlib import colormaps
from matplotlib.colors import to_rgb

from body_models.errors import BodyModelError
from body_models.skinning import skin_points

logger = logging.getLogger(__name__)

GROUP_COLOURS = {
    "head": "#e6ab02",
    "thorax": "#1b9e77",
    "pelvis": "#7570b3",
    "upperarm_l": "#d95f02",
    "upperarm_r": "#e7298a",
    "forearm_l": "#66a61e",
    "forearm_r": "#a6761d",
    "thigh_l": "#1f78b4",
    "thigh_r": "#e31a1c",
    "shank_l": "#a6cee3",
    "shank_r": "#fb9a99",
}
"""Colour of each default group; other groups take colours from matplotlib's tab20."""

NO_GROUP_COLOUR = "#c8c8c8"
BAND_DARKEN = 0.6

VIEWS = {
    # name: (camera direction from the body, up)
    "front": ((0.0, -1.0, 0.12), (0.0, 0.0, 1.0)),
    "back": ((0.0, 1.0, 0.12), (0.0, 0.0, 1.0)),
    "left": ((1.0, 0.0, 0.12), (0.0, 0.0, 1.0)),
    "right": ((-1.0, 0.0, 0.12), (0.0, 0.0, 1.0)),
    "oblique": ((0.7, -1.0, 0.35), (0.0, 0.0, 1.0)),
}
"""Camera directions (pointing from the body to the camera) for the named views; the body faces -Y."""


def group_colours(group_names) -> np.ndarray:
    """RGB colour of each group.

    Parameters
    ----------
    group_names : sequence of str, (G,)

    Returns
    -------
    (G, 3) float64 in [0, 1]

    Examples
    --------
    >>> group_colours(["head", "my_group"]).shape
    (2, 3)
    """
    tab = colormaps["tab20"]
    out = []
    for i, name in enumerate(group_names):
        out.append(to_rgb(GROUP_COLOURS[name]) if name in GROUP_COLOURS else tab(i % 20)[:3])
    return np.asarray(out, dtype=np.float64)


def vertex_colours(body, *, show_bands: bool = True) -> np.ndarray:
    """Per-vertex RGB of a body: its group's colour, grey for no group, darker in joint bands.

    Returns
    -------
    (V, 3) uint8
    """
    palette = np.vstack([group_colours(body.group_names), to_rgb(NO_GROUP_COLOUR)])
    colours = palette[np.where(body.vertex_group >= 0, body.vertex_group, len(body.group_names))]
    if show_bands:
        colours = np.where(body.vertex_joint_band[:, None], colours * BAND_DARKEN, colours)
    return np.round(colours * 255).astype(np.uint8)


def posed_vertices(body, transforms) -> np.ndarray:
    """Vertices of ``body`` posed by segment transforms (linear blend skinning).

    Parameters
    ----------
    body : Body
    transforms : (S, 4, 4) or (T, S, 4, 4) float, mm
        World-from-segment transforms.

    Returns
    -------
    (V, 3) or (T, V, 3) float64, mm
    """
    transforms = np.asarray(transforms, dtype=np.float64)
    single = transforms.ndim == 3
    posed = skin_points(transforms[None] if single else transforms, body.skeleton.rest_transforms, body.vertices, body.skin_index, body.skin_weight)
    return posed[0] if single else posed


def _polydata(vertices, faces, colours):
    cells = np.hstack([np.full((len(faces), 1), 3, dtype=np.int64), np.asarray(faces, dtype=np.int64)]).ravel()
    mesh = pv.PolyData(np.asarray(vertices, dtype=np.float64), cells)
    mesh.point_data["rgb"] = colours
    return mesh


def _floor(pv, centre, size):
    return pv.Plane(center=(centre[0], centre[1], 0.0), direction=(0, 0, 1), i_size=size, j_size=size)


def _fit_distance(low, high, panel_aspect, view_angle_deg=30.0, margin=1.12):
    """Camera distance that fits a box (mm) into a panel of width/height ``panel_aspect``."""
    half = np.tan(np.radians(view_angle_deg / 2.0))
    extent = np.asarray(high, dtype=np.float64) - np.asarray(low, dtype=np.float64)
    half_height, half_width = 0.5 * extent[2], 0.5 * float(np.max(extent[:2]))
    return margin * max(half_height / half, half_width / (panel_aspect * half)) + 0.5 * float(np.max(extent[:2]))


def _set_view(plotter, view, bounds_centre, distance):
    direction, up = VIEWS[view]
    direction = np.asarray(direction) / np.linalg.norm(direction)
    focal = np.asarray(bounds_centre, dtype=np.float64)
    plotter.camera.position = tuple(focal + distance * direction)
    plotter.camera.focal_point = tuple(focal)
    plotter.camera.up = up
    plotter.camera.view_angle = 30.0


def _start(window_size, shape, **kwargs):
    pv.OFF_SCREEN = True
    try:
        pv.vtk_verbosity("off")  # silences VTK's "bad X server connection" notice
    except (AttributeError, ValueError):  # older pyvista
        pass
    return pv, pv.Plotter(off_screen=True, window_size=window_size, shape=shape, border=False, **kwargs)


def _check_view_names(views):
    unknown = [v for v in views if v not in VIEWS]
    if unknown:
        raise BodyModelError(f"views: expected names among {list(VIEWS)}, got {unknown}")


def render_body(body, path, *, transforms=None, views=("front", "left"), window_size=(1400, 1000), show_bands: bool = True, title: str | None = None) -> Path:
    """Render a body coloured by group (with a legend) from several views into a PNG.

    Parameters
    ----------
    body : Body
    path : str or Path
        Output PNG.
    transforms : (S, 4, 4) float, optional
        Pose the body with these world-from-segment transforms (default: rest pose).
    views : sequence of str
        Names from :data:`VIEWS`, one panel each.
    window_size : (int, int)
        Image size in pixels.
    show_bands : bool
        Darken the joint bands.
    title : str, optional
        Text above the first panel (default: the body's height and source).

    Returns
    -------
    Path
        The PNG written.
    """
    _check_view_names(views)
    vertices = body.vertices if transforms is None else posed_vertices(body, transforms)
    pv, plotter = _start(window_size, (1, len(views) + 1), col_weights=[1.0] * len(views) + [0.5])  # last column: the legend
    mesh = _polydata(vertices, body.faces, vertex_colours(body, show_bands=show_bands))
    low, high = vertices.min(axis=0), vertices.max(axis=0)
    centre = 0.5 * (low + high)
    weights = [1.0] * len(views) + [0.5]
    distance = _fit_distance(low, high, window_size[0] / sum(weights) / window_size[1])
    colours = group_colours(body.group_names)
    for i, view in enumerate(views):
        plotter.subplot(0, i)
        plotter.set_background("white")
        plotter.add_mesh(mesh.copy(), scalars="rgb", rgb=True, smooth_shading=True, show_scalar_bar=False)
        plotter.add_mesh(_floor(pv, centre, float(np.max(high[:2] - low[:2]) + 300)), color="#e4e4e4", lighting=False)
        _set_view(plotter, view, centre, distance)
        plotter.add_text(view, position="lower_left", font_size=10, color="black")
        if i == 0:
            plotter.add_text(title or f"{body.height_mm:.0f} mm, {body.n_vertices} vertices", position="upper_left", font_size=10, color="black")
    plotter.subplot(0, len(views))
    plotter.set_background("white")
    entries = [[name, tuple(colours[g])] for g, name in enumerate(body.group_names)]
    entries.append(["no group", NO_GROUP_COLOUR])
    if show_bands:
        entries.append(["joint band (darker)", "#555555"])
    plotter.add_legend(entries, bcolor="white", border=False, size=(0.95, 0.6), loc="center left", face="rectangle")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    plotter.screenshot(str(path))
    plotter.close()
    logger.info("rendered %s", path)
    return path


def pose_frames(n_frames: int, n_poses: int) -> np.ndarray:
    """Evenly spaced frame indices for a strip of ``n_poses`` poses.

    Examples
    --------
    >>> pose_frames(100, 4).tolist()
    [0, 33, 66, 99]
    """
    n = max(1, min(int(n_poses), int(n_frames)))
    return np.linspace(0, n_frames - 1, n).astype(np.int64)


def render_pose_strip(body, motion_transforms, path, n_poses: int = 6, *, views=("front", "left"), window_size=None, title: str | None = None) -> Path:
    """Render a strip of posed bodies from a motion: one column per pose, one row per view.

    Each pose is drawn where the motion puts it horizontally re-centred on its
    own panel, so a walk's poses can be compared; the floor (Z = 0) is drawn.

    Parameters
    ----------
    body : Body
    motion_transforms : (T, S, 4, 4) float, mm
        World-from-segment transforms of the motion's frames
        (:func:`body_models.skeleton.forward_kinematics`).
    path : str or Path
        Output PNG.
    n_poses : int
        Poses drawn, evenly spaced in time.
    views : sequence of str
        One row per view (names from :data:`VIEWS`).
    window_size : (int, int), optional
        Default 300 x 480 pixels per panel.
    title : str, optional

    Returns
    -------
    Path
    """
    _check_view_names(views)
    transforms = np.asarray(motion_transforms, dtype=np.float64)
    frames = pose_frames(len(transforms), n_poses)
    posed = posed_vertices(body, transforms[frames])
    n = len(frames)
    size = window_size or (300 * n, 480 * len(views))
    pv, plotter = _start(size, (len(views), n))
    colours = vertex_colours(body)
    flat = posed.reshape(-1, 3)
    extent = float(np.ptp(flat[:, 2]))
    footprint = float(np.max([np.ptp(p[:, :2], axis=0).max() for p in posed]))
    distance = _fit_distance([0, 0, 0], [footprint, footprint, extent], size[0] / n / (size[1] / len(views)))
    for j, frame in enumerate(frames):
        vertices = posed[j]
        low, high = vertices.min(axis=0), vertices.max(axis=0)
        centre = np.array([0.5 * (low[0] + high[0]), 0.5 * (low[1] + high[1]), 0.5 * extent])
        mesh = _polydata(vertices, body.faces, colours)
        for i, view in enumerate(views):
            plotter.subplot(i, j)
            plotter.set_background("white")
            plotter.add_mesh(mesh.copy(), scalars="rgb", rgb=True, smooth_shading=True, show_scalar_bar=False)
            plotter.add_mesh(_floor(pv, centre, footprint + 300.0), color="#e4e4e4", lighting=False)
            _set_view(plotter, view, centre, distance)
            label = f"frame {int(frame)}" + (f" ({view})" if j == 0 else "")
            plotter.add_text(label, position="lower_left", font_size=9, color="black")
            if i == 0 and j == 0 and title:
                plotter.add_text(title, position="upper_left", font_size=10, color="black")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    plotter.screenshot(str(path))
    plotter.close()
    logger.info("rendered %s (%d poses)", path, n)
    return path
