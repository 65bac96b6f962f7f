"""Where the cameras see the skin: visibility of candidate marker places over the motion library.

A marker the cameras do not see cannot be labeled, and a group that shows
fewer than 3 markers cannot be posed: what limits live labeling is often not
the layout's shapes but what is hidden. :func:`compute_visibility` casts rays
from a grid of candidate places on each group's skin chart (marker centres,
half a marker diameter off the skin) to the scoring cameras
(:class:`labeler.cameras.CameraRing`, 8 cameras by default, the ring
``layoutopt score`` uses), through the body posed in the frames of the
synthetic motion library, occluded by the body's own mesh, exactly as
:mod:`labeler.simulation` decides occlusion (a place is seen when at least 2
cameras see it). It is computed once per body and settings and cached on disk
(:func:`load_visibility`: ``$XDG_CACHE_HOME/asymmark`` or
``~/.cache/asymmark``, a ``.npz`` written atomically, plus an in-memory copy
for the process).

:class:`VisibilityField` interpolates the seen fraction smoothly over a
group's chart (with its gradient, for the optimizer's hard rows), and
:func:`group_visibility` reports, per group of a layout, the fraction of
library frames in which 3 or more of its markers are seen (occlusion alone,
each marker taken at the nearest grid place).
"""
from __future__ import annotations

import hashlib
import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.interpolate import RectBivariateSpline
from scipy.spatial import cKDTree

from body_models.skeleton import forward_kinematics
from body_models.skinning import skin_points
from labeler.cameras import CameraRing, cluster_mesh, count_seeing_cameras
from layoutopt.scoring import LIBRARY, scoring_motion
from layoutopt.surface import chart_normals, chart_points

__all__ = ["VISIBILITY_VERSION", "VisibilityField", "VisibilityMap", "cache_dir", "compute_visibility",
           "group_visibility", "load_visibility"]

log = logging.getLogger(__name__)

#: Bumped when the computation changes, so old cache files are not used.
VISIBILITY_VERSION = 1

_MEMORY: dict = {}


@dataclass(frozen=True, eq=False)
class VisibilityMap:
    """Seen masks of grid places on each group's chart over the library frames.

    Attributes
    ----------
    group_names : (G,) str
    u_grid : (G, NU) float64
        Chart ``u`` of the grid rows of each group.
    v_grid : (NV,) float64, rad
        Chart ``v`` of the grid columns (a full turn, periodic).
    points : (G, NU, NV, 3) float64, mm
        Marker centres of the grid places in the group frames.
    seen : (G, NU, NV, T) bool
        Seen by at least ``min_cameras`` cameras in each library frame.
    """

    group_names: tuple
    u_grid: np.ndarray
    v_grid: np.ndarray
    points: np.ndarray
    seen: np.ndarray

    @property
    def fraction(self) -> np.ndarray:
        """(G, NU, NV) fraction of frames in which each place is seen."""
        return self.seen.mean(axis=3)

    @property
    def n_frames(self) -> int:
        return int(self.seen.shape[3])


def cache_dir() -> Path:
    """The user cache folder of asymmark (``$XDG_CACHE_HOME/asymmark`` or ``~/.cache/asymmark``)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "asymmark"


def compute_visibility(body, charts, *, frames: int = 1000, every: int = 10, cameras: int = 8,
                       min_cameras: int = 2, n_u: int = 12, n_v: int = 24, offset_mm: float = 7.0,
                       seed: int = 0) -> VisibilityMap:
    """Ray-cast the visibility of a grid of places on each chart over the motion library.

    Parameters
    ----------
    body : body_models.mesh.Body
    charts : mapping of str -> layoutopt.surface.SurfaceChart
        The groups' charts (``SurfaceParameterization.charts``).
    frames : int
        Library frames (``layoutopt score``'s 1,000 by default); every ``every``-th is cast.
    cameras : int
        Cameras of the ring; ``min_cameras`` must see a place.
    n_u, n_v : int
        Grid rows along each chart's ``u`` and columns around its ``v`` (a full turn).
    offset_mm : float, mm
        Marker centres sit this far off the skin (half the marker diameter).
    seed : int
        Seeds the library's motions.

    Returns
    -------
    VisibilityMap
    """
    names = tuple(charts)
    motion = scoring_motion(body, LIBRARY, frames=frames, rng=seed)
    x = forward_kinematics(body.skeleton, motion.q[::max(int(every), 1)])   # (T, S, 4, 4)
    segment = [str(s) for s in body.skeleton.segment_names]
    rest = np.asarray(body.skeleton.rest_transforms, dtype=float)
    parents = np.asarray(body.skeleton.segment_parents)
    root = int(np.flatnonzero(parents < 0)[0]) if np.any(parents < 0) else 0
    ring = CameraRing(n=int(cameras))
    cams = ring.positions_mm(x[:, root, :2, 3].mean(axis=0))
    v_grid = np.linspace(-np.pi, np.pi, int(n_v), endpoint=False)
    u_grid = np.empty((len(names), int(n_u)))
    points = np.empty((len(names), int(n_u), int(n_v), 3))
    normals = np.empty_like(points)
    seg = np.empty(len(names), dtype=np.int64)
    for g, name in enumerate(names):
        chart = charts[name]
        lo, hi = chart.u_range
        u_grid[g] = np.linspace(lo, hi, int(n_u) + 2)[1:-1]
        uu, vv = np.meshgrid(u_grid[g], v_grid, indexing="ij")
        n = chart_normals(chart, uu.ravel(), vv.ravel())
        points[g] = (chart_points(chart, uu.ravel(), vv.ravel()) + offset_mm * n).reshape(int(n_u), int(n_v), 3)
        normals[g] = n.reshape(int(n_u), int(n_v), 3)
        seg[g] = segment.index(name)
    skin_index = np.asarray(body.skin_index)
    skin_weight = np.asarray(body.skin_weight)
    dominant = skin_index[np.arange(len(skin_index)), np.argmax(skin_weight, axis=1)]
    occ = cluster_mesh(body.vertices, body.faces, dominant, cell_mm=30.0)
    rest_v = np.asarray(body.vertices, dtype=float)[occ.vertex_index]
    flat_p = points.reshape(len(names), -1, 3)
    flat_n = normals.reshape(len(names), -1, 3)
    seen = np.empty((len(names), flat_p.shape[1], len(x)), dtype=bool)
    for t in range(len(x)):
        posed = np.asarray(skin_points(x[t:t + 1], rest, rest_v, skin_index[occ.vertex_index],
                                       skin_weight[occ.vertex_index]))[0]
        rot, tr = x[t, seg, :3, :3], x[t, seg, :3, 3]
        world = np.einsum("gij,gpj->gpi", rot, flat_p) + tr[:, None]
        nrm = np.einsum("gij,gpj->gpi", rot, flat_n)
        count = count_seeing_cameras(posed, occ.faces, world.reshape(-1, 3), nrm.reshape(-1, 3), cams,
                                     max_view_angle_deg=ring.max_view_angle_deg)
        seen[:, :, t] = count.reshape(len(names), -1) >= int(min_cameras)
    return VisibilityMap(group_names=names, u_grid=u_grid, v_grid=v_grid, points=points,
                         seen=seen.reshape(len(names), int(n_u), int(n_v), len(x)))


def _key(body, charts, settings) -> str:
    h = hashlib.sha256()
    h.update(f"v{VISIBILITY_VERSION} {sorted(settings.items())}".encode())
    h.update(np.ascontiguousarray(body.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(body.skeleton.rest_transforms, dtype=np.float64).tobytes())
    for name in sorted(charts):
        c = charts[name]
        h.update(name.encode())
        h.update(np.ascontiguousarray(c.radius, dtype=np.float64).tobytes())
        h.update(np.ascontiguousarray(c.u_range, dtype=np.float64).tobytes())
    return h.hexdigest()[:24]


def load_visibility(body, charts, *, cache: bool = True, folder=None, **settings) -> VisibilityMap:
    """:func:`compute_visibility` once per body and settings: from memory, the disk cache, or computed.

    The file ``visibility-<key>.npz`` (the key hashes the body's mesh, rest pose,
    charts and the settings) is written to ``folder`` (default :func:`cache_dir`)
    through a temporary file and a rename, and read back to check it; a cache
    file that cannot be read is computed again. ``cache=False`` neither reads nor
    writes the disk.
    """
    key = _key(body, charts, settings)
    if key in _MEMORY:
        return _MEMORY[key]
    path = Path(folder or cache_dir()) / f"visibility-{key}.npz"
    vmap = None
    if cache and path.is_file():
        try:
            with np.load(path, allow_pickle=False) as data:
                vmap = VisibilityMap(tuple(str(g) for g in data["group_names"]), data["u_grid"],
                                     data["v_grid"], data["points"], data["seen"])
        except (OSError, KeyError, ValueError) as exc:
            log.warning("visibility cache %s unreadable (%s): computing it again", path, exc)
    if vmap is None or vmap.group_names != tuple(charts):
        vmap = compute_visibility(body, charts, **settings)
        if cache:
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
                with open(tmp, "wb") as fh:
                    np.savez_compressed(fh, group_names=np.array(vmap.group_names), u_grid=vmap.u_grid,
                                        v_grid=vmap.v_grid, points=vmap.points, seen=vmap.seen)
                with np.load(tmp, allow_pickle=False) as data:      # checked before it replaces anything
                    if data["seen"].shape != vmap.seen.shape:
                        raise OSError(f"{tmp}: read back a different shape")
                os.replace(tmp, path)
            except OSError as exc:
                log.warning("visibility cache %s not written: %s", path, exc)
    _MEMORY[key] = vmap
    return vmap


class VisibilityField:
    """Smooth seen fraction over each group's chart, with its gradient in (u, v).

    Parameters
    ----------
    vmap : VisibilityMap
    """

    def __init__(self, vmap: VisibilityMap):
        self.vmap = vmap
        pad = 3
        v = vmap.v_grid
        step = v[1] - v[0]
        v_pad = np.concatenate([v[-pad:] - 2 * np.pi, v, v[:pad] + 2 * np.pi])
        self._splines = {}
        for g, name in enumerate(vmap.group_names):
            f = vmap.fraction[g]
            f_pad = np.concatenate([f[:, -pad:], f, f[:, :pad]], axis=1)
            k = min(3, len(vmap.u_grid[g]) - 1)
            self._splines[name] = RectBivariateSpline(vmap.u_grid[g], v_pad, f_pad, kx=k, ky=3, s=0)
        self._v0, self._step = float(v[0]), float(step)

    def __call__(self, group: str, u, v):
        """Seen fraction ``(N,)`` at chart parameters and its derivatives ``d/du, d/dv`` (each (N,))."""
        spline = self._splines[group]
        u = np.clip(np.asarray(u, float), self.vmap.u_grid[self.vmap.group_names.index(group)][0],
                    self.vmap.u_grid[self.vmap.group_names.index(group)][-1])
        v = (np.asarray(v, float) + np.pi) % (2 * np.pi) - np.pi
        return spline.ev(u, v), spline.ev(u, v, dx=1), spline.ev(u, v, dy=1)


def group_visibility(vmap: VisibilityMap, group_names, marker_group, positions, *, min_markers: int = 3) -> dict:
    """Per group, the fraction of library frames in which ``min_markers`` or more markers are seen.

    Each marker takes the seen mask of the grid place nearest to its centre (group frame).

    Parameters
    ----------
    vmap : VisibilityMap
    group_names : sequence of str
    marker_group : (M,) int
    positions : (M, 3) float, mm
        Marker centres in the group frames.

    Returns
    -------
    dict
        ``{"group_3_visible_fraction": {group: fraction}, "marker_visible_fraction": (M,) list}``;
        a group the map does not cover gets None.
    """
    marker_group = np.asarray(marker_group)
    positions = np.asarray(positions, dtype=float)
    per_group, per_marker = {}, [None] * len(marker_group)
    for g, name in enumerate(group_names):
        members = np.flatnonzero(marker_group == g)
        if name not in vmap.group_names:
            per_group[name] = None
            continue
        k = vmap.group_names.index(name)
        tree = cKDTree(vmap.points[k].reshape(-1, 3))
        _, nearest = tree.query(positions[members])
        seen = vmap.seen[k].reshape(-1, vmap.n_frames)[nearest]        # (m, T)
        per_group[name] = float((seen.sum(axis=0) >= min_markers).mean())
        for i, s in zip(members, seen):
            per_marker[int(i)] = float(s.mean())
    return {"group_3_visible_fraction": per_group, "marker_visible_fraction": per_marker}
