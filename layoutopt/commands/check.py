"""``layoutopt check layout.yaml [--json]``: the margins of a layout file and its worst cases.

The file is read with :func:`layoutopt.layout_file.read_layout` and checked
by :func:`layoutopt.layout_check.check_layout`: the margins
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
``recorded_margins`` (the margins written in the file); unless
``--no-simulation``, also the margins in soft-tissue spreads
(``congruence_margin_sigma``, ``polyhedron_margin_sigma``, ``mirror_margin_sigma``,
``isosceles_margin_sigma``), ``group_spread_mm``, ``group_3_visible_fraction``,
``verdict``, ``verdict_ok``, ``soft_tissue`` and ``visibility`` (see
:func:`layoutopt.layout_check.simulation_report`).
"""
from __future__ import annotations

import json

import numpy as np

from layoutopt.layout_check import check_layout
from layoutopt.layout_file import Layout, LayoutError, read_layout

__all__ = ["add_parser", "format_summary", "run"]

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
    if "verdict" in report:
        st = report["soft_tissue"]
        lines.append(f"in soft-tissue spreads (library, soft tissue {st['sta_mm']:g} mm; the labeler accepts "
                     f"distances within {report['verdict']['congruence']['tolerance_sigma']:g} spreads):")
        for kind, v in report["verdict"].items():
            sigma = "-" if v["margin_sigma"] is None else f"{v['margin_sigma']:6.2f}"
            mm = "-" if v["margin_mm"] is None else f"{v['margin_mm']:.2f} mm"
            state = "-" if v["ok"] is None else ("ok" if v["ok"] else "BELOW the labeler's tolerance")
            lines.append(f"  {kind + '_margin_sigma':32s}{sigma:>8s}   ({mm}): {state}")
        lines.append("  group distance spreads (median, mm): " + ", ".join(
            f"{g} {v:.1f}" for g, v in report["group_spread_mm"].items() if v is not None))
        lines.append("frames with 3 or more markers seen (occlusion alone, 8 cameras, 2 needed):")
        vis = report["group_3_visible_fraction"]
        lines.append("  " + ", ".join(f"{g} {'-' if v is None else f'{v:.3f}'}" for g, v in vis.items()))
        lines.append(f"verdict: {'every margin beyond the labeler tolerance' if report['verdict_ok'] else 'SOME MARGINS WITHIN the labeler tolerance'}")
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
    parser.add_argument("--sta-mm", type=float, default=5.0, metavar="A",
                        help="soft-tissue amplitude of the sigma margins' simulation (default 5, as layoutopt score)")
    parser.add_argument("--no-simulation", action="store_true",
                        help="only the millimetre margins: no soft-tissue spreads, visibility or verdict")
    parser.set_defaults(func=run)
    return parser


def run(args) -> int:
    """Run ``layoutopt check``; bad input raises a project error (printed by the CLI)."""

    if args.n_worst < 1:
        raise LayoutError(f"--n-worst: expected a positive integer, got {args.n_worst}")
    layout = read_layout(args.layout)
    if not (np.isfinite(args.sta_mm) and 0 < args.sta_mm <= 100):
        raise LayoutError(f"--sta-mm: expected a soft-tissue amplitude in (0, 100] mm, got {args.sta_mm}")
    report = check_layout(layout, n_worst=args.n_worst, simulate=not args.no_simulation, sta_mm=args.sta_mm)
    if args.json:
        print(json.dumps({"layout": str(args.layout), **report}, allow_nan=False))
    else:
        print(format_summary(str(args.layout), layout, report))
    return 0
