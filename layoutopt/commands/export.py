"""``layoutopt export layout.yaml --format opensim|vsk --out FILE``: take a layout to the lab's tools.

Examples::

    layoutopt export layout.yaml --format opensim --model Rajagopal_2015.osim --out markers.xml
    layoutopt export layout.yaml --format opensim --model my.osim --mapping my_mapping.yaml --out markers.xml
    layoutopt export layout.yaml --format vsk --out suit.vsk

``--format opensim`` places every marker on the model's bodies, registered by
the joint centres (see :mod:`layoutopt.export`; the ``opensim`` package reads
the model: ``pip install 'asymmark[opensim]'``). ``--format vsk`` writes a
Vicon labeling skeleton template. The body is the layout's own (as for
``layoutopt sheet``: ``--mesh``/``--joints`` for a layout designed on a mesh).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

__all__ = ["add_parser", "run"]

FORMATS = ("opensim", "vsk")


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``export`` on the ``layoutopt`` subparsers."""
    p = subparsers.add_parser(
        "export", help="export a layout as an OpenSim marker set or a Vicon skeleton template (VSK)",
        description="Write a layout for OpenSim (a MarkerSet on a model's bodies, registered by joint centres) "
                    "or Vicon (a labeling skeleton template, .vsk).")
    p.add_argument("layout", type=Path, help="layout YAML file (asymmark-layout/1)")
    p.add_argument("--format", required=True, choices=FORMATS, help="opensim (MarkerSet XML) or vsk")
    p.add_argument("--model", type=Path, metavar="MODEL.osim", help="with --format opensim: the OpenSim model")
    p.add_argument("--mapping", type=Path, metavar="FILE",
                   help="with --format opensim: YAML group -> {body, from, to} overriding the Rajagopal mapping")
    p.add_argument("--out", type=Path, required=True, metavar="FILE", help="file to write (.xml or .vsk)")
    p.add_argument("--mesh", type=Path, metavar="PATH", help="the body mesh the layout was designed on")
    p.add_argument("--joints", type=Path, metavar="PATH", help="joint-centre YAML file of --mesh")
    p.add_argument("--units", choices=["mm", "cm", "dm", "m"], help="units of --mesh (default mm)")
    p.add_argument("--up", choices=["z", "y"], help="up axis of --mesh (default z)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """Run ``layoutopt export``; bad input raises a ValueError/OSError subclass (printed by the CLI)."""
    from body_models.files import check_output_path

    from layoutopt.errors import CommandLineError
    from layoutopt.export import (RAJAGOPAL_MAPPING, read_export_layout, read_mapping, write_opensim_markers,
                                  write_vsk)
    from layoutopt.commands.body import body_for_layout

    if args.format == "opensim" and args.model is None:
        raise CommandLineError("--format opensim: expected --model MODEL.osim, got none")
    if args.format != "opensim" and (args.model is not None or args.mapping is not None):
        raise CommandLineError(f"--model/--mapping: expected only with --format opensim, got --format {args.format}")
    check_output_path(args.out, inputs=[args.layout, args.model, args.mapping, args.mesh, args.joints])
    layout = read_export_layout(args.layout, export_format=args.format)
    body = body_for_layout(layout, mesh=args.mesh, joints=args.joints, units=args.units, up=args.up)
    if args.format == "opensim":
        mapping = RAJAGOPAL_MAPPING if args.mapping is None else read_mapping(args.mapping)
        markers = write_opensim_markers(args.out, layout, body, args.model, mapping=mapping)
        bodies = sorted({m.body for m in markers})
        summary = {"output": str(args.out), "format": "opensim", "model": str(args.model),
                   "n_markers": len(markers), "bodies": bodies,
                   "markers": [{"name": m.name, "body": m.body, "location_m": list(m.location_m)} for m in markers]}
        text = f"wrote {args.out}: {len(markers)} markers on {len(bodies)} bodies of {args.model} ({', '.join(bodies)})"
    else:
        write_vsk(args.out, layout, body)
        summary = {"output": str(args.out), "format": "vsk", "n_markers": layout.n_markers,
                   "segments": list(layout.group_names)}
        text = f"wrote {args.out}: {layout.n_markers} markers on {layout.n_groups} segments (Vicon VSK)"
    print(json.dumps(summary) if args.json else text)
    return 0
