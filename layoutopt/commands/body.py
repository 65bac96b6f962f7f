"""``layoutopt body``: load a body (the default one or a user's mesh), summarise it, render it.

Examples::

    layoutopt body --json
    layoutopt body --height-mm 1800 --render body.png
    layoutopt body --mesh scan.ply --joints scan_joints.yaml --units m
    layoutopt body --mesh base.obj --rig rig.cmu_mb.json --weights weights.cmu_mb.json --units dm --up y
    layoutopt body --motion walk --render walk.png
    layoutopt body --motion cmu_12_01_walk.bvh --json
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from body_models import viz
from body_models.bvh import load_bvh
from body_models.mesh import load_body_mesh, load_default_body, scale_body
from body_models.motion import SYNTHETIC_MOTIONS, synthetic_motion
from body_models.segments import segment_areas
from body_models.skeleton import forward_kinematics
from layoutopt.errors import CommandLineError
from layoutopt.layout_file import LayoutError, layout_body, validate_layout_on_body


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``body`` on the ``layoutopt`` subparsers."""
    parser = subparsers.add_parser(
        "body",
        help="load a body, print its segment groups, render it",
        description="Load the default body (or a mesh of yours), print its segment groups and skeleton, optionally load a motion and render the body.",
    )
    add_body_arguments(parser)
    parser.add_argument("--motion", metavar="NAME|FILE.bvh", help="a synthetic motion name or a BVH file")
    parser.add_argument("--render", type=Path, metavar="OUT.png", help="draw the body coloured by group (with --motion: a strip of poses)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the text summary")
    parser.add_argument("--seed", type=int, default=0, help="seed of a synthetic motion (default 0)")
    parser.set_defaults(func=run)
    return parser


def add_body_arguments(parser: argparse.ArgumentParser) -> None:
    """The options that choose a body, shared by every command that works on one."""
    parser.add_argument("--height-mm", type=float, metavar="H", help="scale the body to this standing height (mm)")
    parser.add_argument("--mesh", type=Path, metavar="PATH", help="a body mesh (OBJ, PLY, STL, GLB) instead of the default body; needs --joints (or --rig and --weights)")
    parser.add_argument("--joints", type=Path, metavar="PATH", help="joint-centre YAML file for --mesh (units, joints: {name: [x, y, z]})")
    parser.add_argument("--rig", type=Path, metavar="RIG.json", help="instead of --joints: an MPFB2 rig JSON for a MakeHuman-topology --mesh (with --weights)")
    parser.add_argument("--weights", type=Path, metavar="WEIGHTS.json", help="the MPFB2 skin weights JSON that goes with --rig")
    parser.add_argument("--units", choices=["mm", "cm", "dm", "m"], help="units of --mesh (default mm)")
    parser.add_argument("--up", choices=["z", "y"], help="up axis of --mesh (default z)")


def load_body(args, *, layout=None):
    """The body that :func:`add_body_arguments`'s options name: the default one, scaled, or a mesh.

    With a ``layout`` and no ``--mesh``, the default body is the layout's
    (:func:`layoutopt.layout_file.layout_body`), at ``--height-mm`` when given.
    """
    if args.mesh is None:
        given = [f"--{name}" for name in ("joints", "rig", "weights") if getattr(args, name) is not None]
        if given:
            raise CommandLineError(f"{'/'.join(given)}: expected together with --mesh, got {' '.join(given)} alone")
        if args.units is not None or args.up is not None:
            raise CommandLineError("--units/--up: expected together with --mesh (they describe its file), got no --mesh")
        if layout is not None:
            if layout.body.name != "default":
                raise CommandLineError(
                    f"--mesh: expected the body the layout was designed on ({layout.body.name!r}), "
                    f"got no --mesh: the default body is not that person (pass --mesh {layout.body.name} "
                    "--joints ...)")
            return layout_body(layout, height_mm=args.height_mm)
        return load_default_body(args.height_mm)
    if args.joints is None and (args.rig is None or args.weights is None):
        raise CommandLineError(f"--mesh {args.mesh}: expected a joint-centre file with --joints (or --rig and --weights), got none")
    if args.joints is not None and (args.rig is not None or args.weights is not None):
        raise CommandLineError("--joints: expected either --joints or --rig and --weights, got both")
    body = load_body_mesh(args.mesh, joints=args.joints, rig=args.rig, weights=args.weights, units=args.units, up=args.up)
    if args.height_mm is not None:
        body = scale_body(body, height_mm=args.height_mm)
    return body


def body_for_layout(layout, *, mesh=None, joints=None, units=None, up=None):
    """The body a layout was designed on, checked against the layout's markers.

    Parameters
    ----------
    layout : Layout
    mesh, joints : path, optional
        A user's body mesh and its joint-centre file (required when the
        layout's ``body.name`` is not ``default``).
    units, up : str, optional
        As for :func:`body_models.mesh.load_body_mesh`.

    Returns
    -------
    body_models.mesh.Body
        Scaled to the layout's ``body.height_mm`` (and, for the default body,
        its segment and girth scales).

    Raises
    ------
    LayoutError
        No body for a layout not on the default body, or markers off the body's skin.
    """
    if mesh is None:
        if joints is not None or units is not None or up is not None:
            raise CommandLineError("--joints/--units/--up: expected together with --mesh, got no --mesh")
        if layout.body.name != "default":
            raise LayoutError(f"body.name: the layout was designed on {layout.body.name!r}; expected --mesh and "
                              "--joints for that body, got none (only the default body is built in)")
        body = layout_body(layout)
    else:
        if joints is None:
            raise CommandLineError(f"--mesh {mesh}: expected a joint-centre file with --joints, got none")
        body = load_body_mesh(mesh, joints=joints, units=units, up=up)
        if abs(body.height_mm - layout.body.height_mm) > 0.5:
            body = scale_body(body, height_mm=layout.body.height_mm)
    try:
        validate_layout_on_body(layout, body)
    except LayoutError as exc:
        raise LayoutError(f"the layout does not sit on the body {body.source!r} "
                          f"({body.height_mm:.0f} mm): {exc}") from None
    return body


def load_motion(name: str, body, seed: int):
    if name.lower().endswith(".bvh"):
        return load_bvh(Path(name), body.skeleton)
    if name not in SYNTHETIC_MOTIONS:
        raise CommandLineError(f"--motion: expected a synthetic motion ({', '.join(SYNTHETIC_MOTIONS)}) or a .bvh file, got {name!r}")
    return synthetic_motion(name, body.skeleton, rng=seed)


def summarise(body, motion=None) -> dict:
    """The JSON summary of ``layoutopt body``.

    Returns
    -------
    dict
        ``segments`` [{name, n_vertices, area_mm2}], ``dof``, ``height_mm``,
        ``n_vertices``, ``n_faces``, ``source``, and with a motion ``motion``
        {name, n_frames, rate_hz, duration_s}.
    """
    areas = segment_areas(body.vertices, body.faces, body.vertex_group, body.n_groups)
    counts = np.bincount(body.vertex_group[body.vertex_group >= 0], minlength=body.n_groups)
    out = {
        "segments": [{"name": name, "n_vertices": int(counts[g]), "area_mm2": round(float(areas[g]), 1)} for g, name in enumerate(body.group_names)],
        "dof": len(body.skeleton.dof_names),
        "height_mm": round(body.height_mm, 1),
        "n_vertices": body.n_vertices,
        "n_faces": int(len(body.faces)),
        "n_joint_band_vertices": int(body.vertex_joint_band.sum()),
        "source": body.source,
    }
    if motion is not None:
        out["motion"] = {"name": motion.name, "n_frames": int(motion.n_frames), "rate_hz": float(motion.rate_hz), "duration_s": round(float(motion.duration_s), 4)}
    return out


def _text(summary: dict) -> str:
    lines = [f"body: {summary['source']}", f"  height {summary['height_mm']:.1f} mm, {summary['n_vertices']} vertices, {summary['n_faces']} triangles, {summary['dof']} degrees of freedom"]
    lines.append(f"  {'group':<12} {'vertices':>8} {'area cm2':>9}")
    for seg in summary["segments"]:
        lines.append(f"  {seg['name']:<12} {seg['n_vertices']:>8} {seg['area_mm2'] / 100:>9.1f}")
    lines.append(f"  joint bands: {summary['n_joint_band_vertices']} vertices")
    if "motion" in summary:
        m = summary["motion"]
        lines.append(f"motion: {m['name']}: {m['n_frames']} frames at {m['rate_hz']:g} Hz ({m['duration_s']:.2f} s)")
    if "render" in summary:
        lines.append(f"rendered: {summary['render']}")
    return "\n".join(lines)


def run(args) -> int:
    """Run ``layoutopt body``; returns the exit status."""
    body = load_body(args)
    motion = load_motion(args.motion, body, args.seed) if args.motion else None
    summary = summarise(body, motion)
    if args.render is not None:
        if motion is None:
            viz.render_body(body, args.render)
        else:
            viz.render_pose_strip(body, forward_kinematics(body.skeleton, motion.q), args.render, title=motion.name)
        summary["render"] = str(args.render)
    if args.json:
        json.dump(summary, sys.stdout)
        sys.stdout.write("\n")
    else:
        print(_text(summary))
    return 0
