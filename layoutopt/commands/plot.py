"""``layoutopt plot scores.json [more.json ...] --out curves.png``: robustness curves computed earlier.

Each JSON file holds a curves dict (``{layout: {axis: {x, accuracy,
wrong_label_rate, ...}}}``, see :mod:`layoutopt.plots`), as
:func:`layoutopt.scoring.robustness_curves` returns it, or an object with
that dict under ``curves``. Several files are drawn side by side, one line
per layout; a layout name found in two files gets the second file's stem
appended.

Examples::

    layoutopt plot curves.json --out curves.png
    layoutopt plot optimized.json symmetric.json --out compare.pdf --metrics accuracy wrong_label_rate f1
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from body_models.files import check_output_path
from layoutopt.errors import CommandLineError
from layoutopt.plots import MAX_PLOT_DPI, merge_curves, plot_robustness, read_curves

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``plot`` on the ``layoutopt`` subparsers."""
    parser = subparsers.add_parser(
        "plot", help="draw robustness curves from JSON files",
        description="Draw accuracy and wrong-label rate against dropout rate, ghost count and soft-tissue "
                    "amplitude, one line per layout, from curves computed earlier (JSON).")
    parser.add_argument("curves", nargs="+", type=Path, metavar="CURVES.json", help="curves JSON file(s)")
    parser.add_argument("--out", type=Path, required=True, metavar="PLOT.png", help="output image (.png, .pdf or .svg)")
    parser.add_argument("--metrics", nargs="+", default=["accuracy", "wrong_label_rate"], metavar="METRIC",
                        help="rows of the figure (default accuracy wrong_label_rate)")
    parser.add_argument("--title", help="figure title")
    parser.add_argument("--dpi", type=float, default=150.0, help="resolution of a PNG (default 150)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(func=run)
    return parser


def run(args) -> int:
    """Run ``layoutopt plot``; bad input raises a project error (printed by the CLI)."""
    if args.out.suffix.lower() not in (".png", ".pdf", ".svg"):
        raise CommandLineError(f"--out: expected a .png, .pdf or .svg file, got {str(args.out)!r}")
    if not 0 < args.dpi <= MAX_PLOT_DPI:
        raise CommandLineError(f"--dpi: expected a resolution above 0 and at most {MAX_PLOT_DPI:g}, got {args.dpi}")
    check_output_path(args.out, inputs=args.curves)
    curves = merge_curves([(str(p), read_curves(p)) for p in args.curves])
    plot_robustness(curves, args.out, metrics=args.metrics, title=args.title, dpi=args.dpi)
    if args.json:
        print(json.dumps({"output": str(args.out), "inputs": [str(p) for p in args.curves],
                          "layouts": list(curves), "metrics": list(args.metrics)}))
    else:
        print(f"wrote {args.out} ({len(curves)} layouts)")
    return 0
