"""``layoutopt sheet layout.yaml --out sheet.pdf|sheet.png``: the placement sheet for suit makers.

Examples::

    layoutopt sheet l.yaml --out l_sheet.pdf
    layoutopt sheet l.yaml --out l_sheet.png --paper letter
    layoutopt sheet l.yaml --out page1.png --png-pages first --body-views front back
    layoutopt sheet scan_layout.yaml --mesh scan.ply --joints scan_joints.yaml --units m --out scan.pdf

The body is the one the layout was designed on: the embedded default body
scaled as the file's ``body`` section says, or, for a layout designed on a
mesh of yours, that mesh (``--mesh`` with ``--joints``, as for ``layoutopt
body``). A layout whose markers are not on that body's skin is refused.
"""
from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

from body_models.files import check_output_path
from layoutopt.commands.body import body_for_layout
from layoutopt.errors import CommandLineError
from layoutopt.landmarks import marker_measurements
from layoutopt.layout_file import read_layout
from layoutopt.sheet import MAX_SHEET_DPI, make_sheet, table_rows
from layoutopt.viz import VIEW_DIRECTIONS

__all__ = ["add_parser", "run"]

_log = logging.getLogger(__name__)


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``sheet`` on the ``layoutopt`` subparsers."""
    parser = subparsers.add_parser(
        "sheet", help="placement sheet of a layout (PDF pages or PNG) for suit makers",
        description="Draw a layout's placement sheet: front, back, left and right views of the body with numbered "
                    "markers coloured by group, a close-up per group, and the table of markers (number, name, "
                    "group, where to put it, position mm, diameter). Landscape A4 or Letter.")
    parser.add_argument("layout", type=Path, help="layout YAML file (asymmark-layout/1)")
    parser.add_argument("--out", type=Path, required=True, metavar="SHEET.pdf|SHEET.png",
                        help="output file: .pdf (all pages) or .png")
    parser.add_argument("--paper", choices=["a4", "letter"], default="a4", help="paper size, landscape (default a4)")
    parser.add_argument("--body-views", nargs="+", choices=list(VIEW_DIRECTIONS), default=["front", "back", "left", "right"],
                        metavar="VIEW", help=f"whole-body views on page 1 (default front back left right; any of {', '.join(VIEW_DIRECTIONS)})")
    parser.add_argument("--png-pages", choices=["all", "first"], default="all",
                        help="for a PNG: all pages stacked top to bottom (default) or page 1 only")
    parser.add_argument("--dpi", type=float, default=150.0, help="PNG resolution (default 150)")
    parser.add_argument("--name", help="layout name in the title (default: the layout file's stem)")
    parser.add_argument("--mesh", type=Path, metavar="PATH", help="the body mesh the layout was designed on (not the default body)")
    parser.add_argument("--joints", type=Path, metavar="PATH", help="joint-centre YAML file of --mesh")
    parser.add_argument("--units", choices=["mm", "cm", "dm", "m"], help="units of --mesh (default mm)")
    parser.add_argument("--up", choices=["z", "y"], help="up axis of --mesh (default z)")
    parser.add_argument("--json", action="store_true", help="print one JSON object (the file and its table of markers, with each marker's "
                        "landmark measurements)")
    parser.set_defaults(func=run)
    return parser


def run(args) -> int:
    """Run ``layoutopt sheet``; bad input raises a project error (printed by the CLI)."""
    if args.out.suffix.lower() not in (".pdf", ".png"):
        raise CommandLineError(f"--out: expected a .pdf or .png file, got {str(args.out)!r}")
    if not 0 < args.dpi <= MAX_SHEET_DPI:
        raise CommandLineError(f"--dpi: expected a resolution above 0 and at most {MAX_SHEET_DPI:g}, got {args.dpi}")
    check_output_path(args.out, inputs=[args.layout, args.mesh, args.joints])
    layout = read_layout(args.layout)
    body = body_for_layout(layout, mesh=args.mesh, joints=args.joints, units=args.units, up=args.up)
    out = make_sheet(layout, body, args.out, paper=args.paper, name=args.name or args.layout.stem,
                     body_views=args.body_views, png_pages=args.png_pages, dpi=args.dpi)
    if args.json:
        keys = ("number", "name", "group", "description", "x_mm", "y_mm", "z_mm", "diameter_mm")
        rows = [dict(zip(keys, r)) for r in table_rows(layout)]
        for r, m in zip(rows, marker_measurements(layout, body)):
            for k in ("x_mm", "y_mm", "z_mm", "diameter_mm"):
                r[k] = float(r[k])
            r["number"] = int(r["number"])
            r["from_landmark"] = m.as_dict()
        print(json.dumps({"output": str(out), "layout": str(args.layout), "paper": args.paper,
                          "n_markers": layout.n_markers, "markers": rows}))
        return 0
    print(f"wrote {out}")
    return 0
