"""``labeler label INPUT --markers markerset.yaml|layout.yaml --out OUT.c3d|OUT.trc``.

Labels every frame of a trial (each frame an unordered set of points) with
:class:`labeler.search.Labeler` and writes the labeled trajectories back in
the input's own axes, unit and frame numbers (a C3D output of a C3D input
keeps its analog data, events and parameter groups). ``--report`` writes the
JSON report, ``--json`` prints it. The online options (``--online``,
``--lag``), shared with ``labeler evaluate``, are :func:`add_online_arguments`.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from body_models.commandline import json_value
from body_models.files import check_output_path, write_text_atomic
from labeler.errors import LabelerError
from labeler.markerset_file import read_markerset
from labeler.plausibility import labeling_fit, trial_warnings
from labeler.search import Labeler
from labeler.status import STATUS_AMBIGUOUS, STATUS_ESTIMATED, STATUS_MISSING, STATUS_OBSERVED
from labeler.trials import TrialFileError, read_trial, write_trial

__all__ = ["add_online_arguments", "add_parser", "check_lag", "run"]


def add_online_arguments(parser: argparse.ArgumentParser, online_help: str) -> None:
    """``--online`` and ``--lag L`` (frames an answer may wait for)."""
    parser.add_argument("--online", action="store_true", help=online_help)
    parser.add_argument("--lag", type=int, default=0, metavar="L",
                        help="with --online: each frame's answer may wait for L more frames (default 0)")


def check_lag(args) -> None:
    """Refuse a negative ``--lag``, or ``--lag`` without ``--online``."""
    if args.lag < 0:
        raise LabelerError(f"--lag: expected a non-negative number of frames, got {args.lag}")
    if args.lag and not args.online:
        raise LabelerError(f"--lag: expected together with --online, got --lag {args.lag} alone")


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``label`` on the ``labeler`` subparsers."""
    lab = subparsers.add_parser("label", help="label the points of a trial (each frame an unordered set)")
    lab.add_argument("input", help="trial to label (.c3d or .trc); its labels are ignored")
    lab.add_argument("--markers", required=True, help="marker-set YAML (from fit) or layout YAML")
    lab.add_argument("--out", required=True, help="labeled output (.c3d or .trc)")
    lab.add_argument("--report", help="write a JSON report of the labeling")
    lab.add_argument("--tracking", action="store_true", help="use the previous frame to predict (falls back)")
    lab.add_argument("--frame-independent", action="store_true",
                     help="keep each frame's own labels (no agreement along trajectories)")
    lab.add_argument("--json", action="store_true", help="print the report as one JSON object")
    add_online_arguments(lab, "label causally, as a live system would (frames one at a time, no future frames)")
    lab.set_defaults(func=run)
    return lab


def run(args) -> int:
    """Run ``labeler label``; bad input raises a project error (printed by the CLI)."""
    ext = Path(args.out).suffix.lower()
    if ext not in (".c3d", ".trc"):
        raise TrialFileError(f"--out: expected a .c3d or .trc file, got {args.out!r}")
    check_output_path(args.out, inputs=[args.input, args.markers])
    if args.report:
        check_output_path(args.report, option="--report", inputs=[args.input, args.markers, args.out])
    ms = read_markerset(args.markers)  # refuses more than markerset_file.MAX_MARKERS markers
    trial = read_trial(args.input)
    pts = np.array(trial.points)
    check_lag(args)
    res = Labeler(ms, tracking=args.tracking).label_trial(pts, trajectories=not args.frame_independent,
                                                          online=args.online, lag=args.lag)
    labels, positions, status, frame_ms = res.labels, res.positions, res.status, res.elapsed_ms
    finite = np.all(np.isfinite(pts), axis=2)
    ghost_mask = finite & (labels < 0)
    n_g = int(ghost_mask.sum(axis=1).max()) if trial.n_frames else 0
    ghosts = np.full((trial.n_frames, n_g, 3), np.nan)
    for f in range(trial.n_frames):
        g = pts[f][ghost_mask[f]]
        ghosts[f, : len(g)] = g
    write_trial(args.out, ms.names, positions, rate_hz=trial.rate_hz, status=status, ghosts=ghosts, like=trial)
    fit = labeling_fit(ms, pts, labels, status)
    warnings = [n for n in trial.notes if n.startswith("truncated")] + trial_warnings(pts) + list(fit.warnings)
    counts = {name: int((status == code).sum()) for name, code in (
        ("observed", STATUS_OBSERVED), ("estimated", STATUS_ESTIMATED),
        ("missing", STATUS_MISSING), ("ambiguous", STATUS_AMBIGUOUS))}
    report = {
        "input": str(args.input),
        "markers": str(args.markers),
        "output": str(args.out),
        "notes": list(trial.notes),
        "n_frames": trial.n_frames,
        "n_markers": ms.n_markers,
        "n_points": int(finite.sum()),
        "n_points_labeled": int((finite & (labels >= 0)).sum()),
        "n_ghost_points": int(ghost_mask.sum()),
        "status_counts": counts,
        "per_marker_observed_fraction": {
            n: float(np.mean(status[:, i] == STATUS_OBSERVED)) if trial.n_frames else 0.0
            for i, n in enumerate(ms.names)
        },
        "median_ms_per_frame": float(np.median(frame_ms)) if trial.n_frames else None,
        "p99_ms_per_frame": float(np.percentile(frame_ms, 99)) if trial.n_frames else None,
        "tracking": bool(args.tracking),
        "trajectories": not args.frame_independent,
        "output_frame": {"up": trial.file_up, "unit": trial.file_unit, "first_frame": trial.first_frame},
        "fit": fit.as_dict(),
        "warnings": warnings,
        "online": bool(args.online),
        "lag": int(args.lag),
    }
    report = {k: json_value(v) for k, v in report.items()}
    if args.report:
        write_text_atomic(args.report, json.dumps(report, indent=2) + "\n", option="--report")
    for w in warnings:
        print(f"labeler: warning: {w}", file=sys.stderr)
    if args.json:
        print(json.dumps(report))
        return 0
    print(
        f"wrote {args.out}: {trial.n_frames} frames, {report['n_points_labeled']} of {report['n_points']} points "
        f"labeled; statuses {counts}"
    )
    return 0
