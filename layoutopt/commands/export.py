"""``layoutopt export layout.yaml --format opensim|vsk --out FILE``: take a layout to the lab's tools.

Examples::

    layoutopt export layout.yaml --format opensim --model Rajagopal_2015.osim --out markers.xml
    layoutopt export layout.yaml --format opensim --model my.osim --mapping my_mapping.yaml --out markers.xml
    layoutopt export layout.yaml --format vsk --out suit.vsk
    layoutopt export markerset.yaml --format opensim --model Rajagopal_2015.osim --static static.trc --out markers.xml

``--format opensim`` places every marker on the model's bodies, registered by
the joint centres (see :mod:`layoutopt.export`; the ``opensim`` package reads
the model: ``pip install 'asymmark[opensim]'``). ``--format vsk`` writes a
Vicon labeling skeleton template. The body is the layout's own (as for
``layoutopt sheet``: ``--mesh``/``--joints`` for a layout designed on a mesh).
A marker set fitted by ``labeler fit`` exports to OpenSim with a static trial
of the subject (``--static``), which registers it to the model's default pose
(see :mod:`layoutopt.fitted_export`); markers that cannot be placed are
listed on stderr (and under ``skipped`` in ``--json``).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from body_models.files import check_output_path
from body_models.yamlfiles import load_yaml_file
from labeler.markerset_file import MARKERSET_SCHEMA, read_markerset
from layoutopt.commands.body import body_for_layout
from layoutopt.errors import CommandLineError
from layoutopt.export import (
    RAJAGOPAL_MAPPING,
    ExportError,
    file_schema,
    read_export_layout,
    read_mapping,
    write_opensim_markers,
    write_vsk,
)
from layoutopt.fitted_export import write_fitted_opensim_markers

__all__ = ["add_parser", "run"]

FORMATS = ("opensim", "vsk")


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``export`` on the ``layoutopt`` subparsers."""
    p = subparsers.add_parser(
        "export", help="export a layout as an OpenSim marker set or a Vicon skeleton template (VSK)",
        description="Write a layout for OpenSim (a MarkerSet on a model's bodies, registered by joint centres) "
                    "or Vicon (a labeling skeleton template, .vsk).")
    p.add_argument("layout", type=Path,
                   help="layout YAML file (asymmark-layout/1), or with --static a marker set fitted by labeler fit")
    p.add_argument("--format", required=True, choices=FORMATS, help="opensim (MarkerSet XML) or vsk")
    p.add_argument("--model", type=Path, metavar="MODEL.osim", help="with --format opensim: the OpenSim model")
    p.add_argument("--mapping", type=Path, metavar="FILE",
                   help="with --format opensim: YAML group -> {body, from, to} overriding the Rajagopal mapping")
    p.add_argument("--static", type=Path, metavar="STATIC.trc|c3d",
                   help="with a fitted marker set and --format opensim: a static trial of the subject standing, "
                        "labeled with the set's names")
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

    if args.format == "opensim" and args.model is None:
        raise CommandLineError("--format opensim: expected --model MODEL.osim, got none")
    if args.format != "opensim" and (args.model is not None or args.mapping is not None):
        raise CommandLineError(f"--model/--mapping: expected only with --format opensim, got --format {args.format}")
    check_output_path(args.out, inputs=[args.layout, args.model, args.mapping, args.mesh, args.joints, args.static])
    fitted = file_schema(args.layout) == MARKERSET_SCHEMA
    if args.static is not None and not fitted:
        raise CommandLineError(f"--static: expected only with a marker set fitted by labeler fit "
                               f"({MARKERSET_SCHEMA}), got the layout {args.layout}")
    if fitted and args.static is not None and args.format == "opensim":
        if args.mesh is not None or args.joints is not None:
            raise CommandLineError("--mesh/--joints: expected only with a layout, got a fitted marker set")
        mapping = RAJAGOPAL_MAPPING if args.mapping is None else read_mapping(args.mapping)
        if args.mapping is not None:
            _warn_unused_mapping(args.mapping, read_markerset(args.layout).group_names)
        result = write_fitted_opensim_markers(args.out, args.layout, args.static, args.model, mapping=mapping)
        markers = result.markers
        bodies = sorted({m.body for m in markers})
        for note in result.notes:
            print(f"layoutopt: warning: --static {args.static}: {note}", file=sys.stderr)
        by_group: dict = {}
        for m, g, why in result.skipped:
            by_group.setdefault((g, why), []).append(m)
        for (g, why), names in by_group.items():
            print(f"layoutopt: warning: not exported: {', '.join(names)} ({g}): {why}", file=sys.stderr)
        summary = {"output": str(args.out), "format": "opensim", "model": str(args.model), "static": str(args.static),
                   "n_markers": len(markers), "bodies": bodies, "scale": result.scale,
                   "joints": list(result.joints), "reposed_deg": result.reposed,
                   "skipped": [{"name": m, "group": g, "reason": why} for m, g, why in result.skipped],
                   "notes": list(result.notes),
                   "markers": [{"name": m.name, "body": m.body, "location_m": list(m.location_m)} for m in markers]}
        text = (f"wrote {args.out}: {len(markers)} markers on {len(bodies)} bodies of {args.model} "
                f"({', '.join(bodies)}), registered by {args.static} (model/subject size {result.scale:.3f}"
                + (f", {len(result.skipped)} not exported" if result.skipped else "")
                + (", re-posed " + ", ".join(f"{g} {a:g} deg" for g, a in result.reposed.items()) if result.reposed
                   else "") + ")")
        print(json.dumps(summary) if args.json else text)
        return 0
    layout = read_export_layout(args.layout, export_format=args.format)
    body = body_for_layout(layout, mesh=args.mesh, joints=args.joints, units=args.units, up=args.up)
    if args.format == "opensim":
        mapping = RAJAGOPAL_MAPPING if args.mapping is None else read_mapping(args.mapping)
        if args.mapping is not None:
            _warn_unused_mapping(args.mapping, layout.group_names)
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


def _warn_unused_mapping(path, group_names) -> None:
    """A --mapping entry for a group the file does not have is a typo or the wrong file: say so."""

    data, _ = load_yaml_file(path, error=ExportError, what="mapping file")
    unused = sorted(str(g) for g in data if str(g) not in {str(n) for n in group_names})
    if unused:
        print(f"layoutopt: warning: --mapping {path}: {', '.join(unused)}: not a group of the exported file "
              f"(its groups: {', '.join(map(str, group_names))}); ignored", file=sys.stderr)
