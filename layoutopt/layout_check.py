"""The check of a layout: its margins, worst cases and, by simulation, its margins in soft-tissue spreads.

:func:`check_layout` is what ``layoutopt check`` prints (and ``layoutopt
design`` after a run; :mod:`layoutopt.sheet` prints its margins). The margins
are :func:`layoutopt.margins.layout_margins` over the layout's groups. The
cross-group spacing is measured in the rest pose between the markers of
neighbouring groups: the layout's ``neighbour_pairs`` (the pairs the design
constrained), or when it records none, every group with its parent group.
The rest pose (:func:`layout_rest_transforms`) comes from the layout itself
when every marker has a surface record (each group's rest transform is
fitted to the recorded centres ``surface.point_mm + surface.offset_mm *
surface.normal``; the fit must agree within :data:`SURFACE_FIT_TOL_MM`), and
otherwise from the embedded default body scaled to the layout's
``body.height_mm`` (``body.name: default`` only).
:func:`simulation_report` adds the margins in soft-tissue spreads, the
visibility per group and the verdict against the labeler's tolerance.
"""
from __future__ import annotations

import logging
import math

import numpy as np
from scipy.spatial.transform import Rotation

from labeler.markerset import DEFAULT_TOLERANCE_SCALE
from labeler.rigid import rigid_align
from layoutopt.layout_file import Layout, LayoutError, layout_body
from layoutopt.margins import build_layout_structure, layout_margins
from layoutopt.spreads import DEFAULT_SPREAD_FRAMES, pair_distance_spreads, sigma_margins
from layoutopt.surface import build_charts
from layoutopt.visibility import group_visibility, load_visibility

__all__ = ["SURFACE_FIT_TOL_MM", "check_layout", "layout_rest_transforms", "simulation_report"]

_log = logging.getLogger(__name__)

SURFACE_FIT_TOL_MM = 1.0
"""Largest disagreement (mm) between a group's positions, rigidly fitted, and
its recorded surface centres before the file is refused."""

def layout_rest_transforms(layout: Layout, body=None) -> tuple[np.ndarray, str]:
    """Rest-pose world-from-group transforms of a layout's groups.

    Parameters
    ----------
    layout : Layout
    body : body_models.mesh.Body, optional
        Use this body's skeleton instead of the layout's surface records.

    Returns
    -------
    group_to_world : (G, 4, 4) float64, mm
    source : {'surface', 'body'}
        Fitted to the recorded surface centres, or the body's rest transforms.

    Raises
    ------
    LayoutError
        The surface centres disagree with the positions, or neither surface
        records nor a known body are available.
    """
    if body is None and layout.has_surface.all():
        centres = layout.surface_centres_world()
        out = np.empty((layout.n_groups, 4, 4))
        for g, name in enumerate(layout.group_names):
            members = layout.group_members(g)
            p, w = layout.positions[members], centres[members]
            if len(members) >= 3 and np.linalg.matrix_rank(p - p.mean(0), tol=1e-6) >= 2:
                r, t = rigid_align(p, w)
                x = np.eye(4)
                x[:3, :3], x[:3, 3] = r, t
            elif len(members) >= 2:  # the markers lie on a line: the rotation that turns its direction
                # (the turn about the line is free and moves no marker)
                i = int(np.argmax(np.linalg.norm(p - p[0], axis=1)))
                r = Rotation.align_vectors(w[i] - w[0], p[i] - p[0])[0].as_matrix()
                x = np.eye(4)
                x[:3, :3], x[:3, 3] = r, (w - p @ r.T).mean(axis=0)
            else:  # one marker: its translation
                x = np.eye(4)
                x[:3, 3] = (w - p).mean(axis=0)
            residual = np.linalg.norm(p @ x[:3, :3].T + x[:3, 3] - w, axis=1).max()
            if residual > SURFACE_FIT_TOL_MM:
                raise LayoutError(
                    f"group {name!r}: expected position_mm to match the surface records "
                    f"(point_mm + offset_mm * normal) up to a rigid motion within {SURFACE_FIT_TOL_MM:g} mm, "
                    f"got {residual:.2f} mm")
            out[g] = x
        return out, "surface"
    if body is None:
        if layout.body.name != "default":
            raise LayoutError(
                f"body.name: the rest pose needs every marker's surface record or the default body; "
                f"got body {layout.body.name!r} and {int((~layout.has_surface).sum())} markers without surface")
        body = layout_body(layout)
    names = [str(s) for s in body.skeleton.segment_names]
    missing = [g for g in layout.group_names if g not in names]
    if missing:
        raise LayoutError(f"groups: expected segments of the body {names}, got unknown {missing}")
    rest = np.asarray(body.skeleton.rest_transforms, dtype=np.float64)
    return rest[[names.index(g) for g in layout.group_names]], "body"


def _neighbour_pairs(layout: Layout) -> list[tuple[str, str]]:
    if layout.neighbour_pairs:
        return list(layout.neighbour_pairs)
    return [(p, g) for g, p in zip(layout.group_names, layout.group_parents) if p is not None]


def _check_body(layout: Layout, body=None):
    """The body a layout is simulated on: ``body``, or the default body at the layout's height and scale."""
    if body is not None:
        return body
    if layout.body.name != "default":
        raise LayoutError(f"body.name: the soft-tissue and visibility checks need the default body or "
                          f"--no-simulation, got body {layout.body.name!r}")
    return layout_body(layout)


def simulation_report(layout: Layout, body=None, *, sta_mm: float = 5.0, seeds=(0, 1)) -> dict:
    """Margins in soft-tissue spreads, visibility per group, and the verdict against the labeler's tolerance.

    Parameters
    ----------
    layout : Layout
    body : body_models.mesh.Body, optional
        Default: the embedded body at the layout's height.
    sta_mm : float, mm
        Soft-tissue amplitude of the simulation (``layoutopt score --sta-mm``).
    seeds : sequence of int
        Draws of the soft-tissue field pooled.

    Returns
    -------
    dict
        ``congruence_margin_sigma``, ``polyhedron_margin_sigma``, ``mirror_margin_sigma``,
        ``isosceles_margin_sigma`` (margins over the spreads of the distances they
        compare, :mod:`layoutopt.spreads`); ``group_spread_mm`` (median within-group
        distance spread per group); ``group_3_visible_fraction`` (per group, the
        fraction of library frames with 3 or more markers seen by 2 or more cameras,
        occlusion alone, :mod:`layoutopt.visibility`); ``verdict``: per margin,
        ``{"margin_mm", "margin_sigma", "tolerance_sigma", "ok"}`` with
        ``tolerance_sigma`` the labeler's acceptance (3 spreads,
        :data:`labeler.markerset.DEFAULT_TOLERANCE_SCALE`) and ``ok`` whether the
        margin exceeds it; ``verdict_ok``; ``soft_tissue`` (the settings).
    """
    body = _check_body(layout, body)
    spreads = pair_distance_spreads(layout, body, sta_mm=sta_mm, seeds=tuple(seeds))
    structure = build_layout_structure(layout.group_names, layout.marker_group, marker_names=layout.names)
    report = sigma_margins(layout.positions, structure, spreads)
    report["group_spread_mm"] = {}
    for g, name in enumerate(layout.group_names):
        m = layout.group_members(g)
        v = spreads[np.ix_(m, m)][np.triu_indices(len(m), 1)]
        report["group_spread_mm"][name] = float(np.median(v)) if v.size else None
    charts = build_charts(body, [str(g) for g in body.group_names])
    vmap = load_visibility(body, charts)
    vis = group_visibility(vmap, layout.group_names, layout.marker_group, layout.positions)
    report["group_3_visible_fraction"] = vis["group_3_visible_fraction"]
    report["soft_tissue"] = {"sta_mm": float(sta_mm), "frames": DEFAULT_SPREAD_FRAMES, "seeds": list(seeds),
                             "motion": "library", "skinning": "rigid"}
    report["visibility"] = {"cameras": 8, "min_cameras": 2, "frames": vmap.n_frames, "motion": "library"}
    return report


def _verdict(report: dict) -> dict:
    out = {}
    for kind in ("congruence", "polyhedron", "mirror", "isosceles"):
        sigma = report.get(f"{kind}_margin_sigma")
        out[kind] = {"margin_mm": report.get(f"{kind}_margin_mm"), "margin_sigma": sigma,
                     "tolerance_sigma": float(DEFAULT_TOLERANCE_SCALE),
                     "ok": None if sigma is None else bool(sigma >= DEFAULT_TOLERANCE_SCALE)}
    return out


MAX_CHECK_MARKERS = 120
"""Most markers :func:`check_layout` measures (the most ``layoutopt design`` makes; its check of 120 took 11-15 s
on the loaded 2-core machine, of 240 more than 10 minutes, of 9,600 it never ended)."""


def check_layout(layout: Layout, *, body=None, n_worst: int = 3, simulate: bool = False,
                 sta_mm: float = 5.0) -> dict:
    """The margins of a layout as a JSON-ready dict (the keys of ``check --json``).

    Parameters
    ----------
    layout : Layout
    body : body_models.mesh.Body, optional
        Rest pose from this body instead of the layout's surface records.
    n_worst : int
        Closest cases kept per margin.

    Returns
    -------
    dict
        ``n_markers``, ``congruence_margin_mm``, ``polyhedron_margin_mm``,
        ``mirror_margin_mm``, ``isosceles_margin_mm``, ``min_spacing_mm``,
        ``worst`` and the other :class:`layoutopt.margins.Margins` fields, plus
        ``n_groups``, ``rest_pose_from`` and ``recorded_margins``. NaN values
        (nothing to measure, e.g. no mirror margin without a 4-marker group)
        become None.
    """
    if layout.n_markers > MAX_CHECK_MARKERS:
        raise LayoutError(f"layout: expected at most {MAX_CHECK_MARKERS} markers to check (as layoutopt design makes; "
                          f"the margins compare every pair of triangles: 240 markers took over 10 minutes), "
                          f"got {layout.n_markers}")
    pairs = _neighbour_pairs(layout)
    group_to_world, rest_from = (None, "none")
    if pairs:
        group_to_world, rest_from = layout_rest_transforms(layout, body)
    tol = layout.group_tolerance_mm
    spread = None
    if np.isfinite(tol).all() and (tol > 0).all():
        spread = tol / DEFAULT_TOLERANCE_SCALE
    structure = build_layout_structure(
        layout.group_names, layout.marker_group, marker_names=layout.names, neighbour_pairs=pairs,
        spread_mm=spread, group_to_world=group_to_world)
    margins = layout_margins(layout.positions, structure, n_worst=n_worst)
    report = margins.as_dict()
    report = {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in report.items()}
    report["n_groups"] = layout.n_groups
    report["rest_pose_from"] = rest_from
    report["neighbour_pairs"] = [list(p) for p in pairs]
    report["recorded_margins"] = {k: (None if math.isnan(v) else v) for k, v in layout.margins.items()}
    if simulate:
        extra = simulation_report(layout, body, sta_mm=sta_mm)
        report.update({k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in extra.items()})
        report["verdict"] = _verdict(report)
        report["verdict_ok"] = all(v["ok"] is not False for v in report["verdict"].values())
    return report
