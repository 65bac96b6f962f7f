"""``layoutopt check layout.yaml [--json]``: the margins of a layout file and its worst cases.

The file is read with :func:`layoutopt.layout_file.read_layout`; the margins
are :func:`layoutopt.margins.layout_margins` over the layout's groups. The
cross-group spacing is measured in the rest pose between the markers of
neighbouring groups: the file's ``neighbour_pairs`` (the pairs the design
constrained), or when it records none, every group with its parent group.
The rest pose comes from the file itself when every marker has a surface
record (each group's rest transform is fitted to the recorded centres
``surface.point_mm + surface.offset_mm * surface.normal``; the fit must agree
within 1 mm), and otherwise from the embedded default body scaled to the
file's ``body.height_mm`` (``body.name: default`` only).

With ``--json`` one JSON object is printed, with keys ``n_markers``,
``congruence_margin_mm``, ``polyhedron_margin_mm``, ``mirror_margin_mm``,
``isosceles_margin_mm``, ``min_spacing_mm``, ``worst`` (the closest cases:
``{kind, value_mm, groups, markers}``) and the other fields of
:class:`layoutopt.margins.Margins`, plus ``layout`` (the file),
``n_groups``, ``rest_pose_from`` (``"surface"`` or ``"body"``) and
``recorded_margins`` (the margins written in the file).
"""
from __future__ import annotations

import json
import logging
import math

import numpy as np
from scipy.spatial.transform import Rotation

from labeler.rigid import rigid_align
from layoutopt.layout_file import Layout, LayoutError, layout_body, read_layout
from layoutopt.margins import build_layout_structure, layout_margins

__all__ = ["add_parser", "check_layout", "layout_rest_transforms", "run"]

_log = logging.getLogger(__name__)

SURFACE_FIT_TOL_MM = 1.0
"""Largest disagreement (mm) between a group's positions, rigidly fitted, and
its recorded surface centres before the file is refused."""

_SUMMARY_KEYS = (
    ("congruence_margin_mm", "congruence"),
    ("polyhedron_margin_mm", "polyhedron (one marker missing)"),
    ("polyhedron_full_margin_mm", "polyhedron (all markers)"),
    ("left_right_margin_mm", "left/right groups"),
    ("mirror_margin_mm", "mirror"),
    ("isosceles_margin_mm", "isosceles"),
    ("min_altitude_mm", "smallest altitude"),
    ("min_spacing_mm", "spacing"),
    ("min_rms_spread_mm", "smallest RMS spread"),
)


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


def check_layout(layout: Layout, *, body=None, n_worst: int = 3) -> dict:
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
    pairs = _neighbour_pairs(layout)
    group_to_world, rest_from = (None, "none")
    if pairs:
        group_to_world, rest_from = layout_rest_transforms(layout, body)
    tol = layout.group_tolerance_mm
    spread = None
    if np.isfinite(tol).all() and (tol > 0).all():
        from labeler.markerset import DEFAULT_TOLERANCE_SCALE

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
    return report


def _format_mm(value) -> str:
    return "-" if value is None else f"{value:8.2f} mm"


def format_summary(path: str, layout: Layout, report: dict) -> str:
    """The human-readable summary printed by ``layoutopt check``."""
    lines = [
        f"{path}: {report['n_markers']} markers in {report['n_groups']} groups "
        f"(body {layout.body.name}, {layout.body.height_mm:.0f} mm; software {layout.software_version})",
        "margins:",
    ]
    for key, label in _SUMMARY_KEYS:
        if key in report:
            recorded = layout.margins.get(key)
            note = "" if recorded is None else f"   (file says {recorded:.2f})"
            lines.append(f"  {label:32s}{_format_mm(report[key])}{note}")
    setting = layout.settings.get("min_spacing_mm")
    if isinstance(setting, (int, float)) and report["min_spacing_mm"] is not None:
        status = "ok" if report["min_spacing_mm"] >= setting - 1e-6 else "BELOW the setting"
        lines.append(f"  spacing setting min_spacing_mm = {setting:g}: {status}")
    lines.append("worst cases:")
    for w in report["worst"]:
        lines.append(f"  {w['kind']:12s}{w['value_mm']:8.2f} mm  groups {'/'.join(w['groups'])}: "
                     f"{' '.join(w['markers'])}")
    return "\n".join(lines)


def add_parser(subparsers):
    """Register ``check`` on an argparse ``subparsers`` object; returns its parser."""
    parser = subparsers.add_parser(
        "check", help="margins and worst cases of a layout file",
        description="Read a layout YAML file, compute its asymmetry margins (mm) and list the closest cases.")
    parser.add_argument("layout", help="layout YAML file (asymmark-layout/1)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a summary")
    parser.add_argument("--n-worst", type=int, default=3, metavar="N", help="closest cases kept per margin (default 3)")
    parser.set_defaults(func=run)
    return parser


def run(args) -> int:
    """Run ``layoutopt check``; bad input raises a ValueError subclass (printed by the CLI)."""
    if args.n_worst < 1:
        raise LayoutError(f"--n-worst: expected a positive integer, got {args.n_worst}")
    layout = read_layout(args.layout)
    report = check_layout(layout, n_worst=args.n_worst)
    if args.json:
        print(json.dumps({"layout": str(args.layout), **report}, allow_nan=False))
    else:
        print(format_summary(str(args.layout), layout, report))
    return 0
