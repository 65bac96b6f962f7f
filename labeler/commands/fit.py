"""``labeler fit TRIAL --groups PRESET|groups.yaml --out markerset.yaml [--json]``.

Fits a marker set (positions per group, learned distance ranges, joint
centres) on a labeled trial with
:func:`labeler.markerset.markerset_from_trajectories` and writes it with
:func:`labeler.markerset_file.write_markerset`.
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from body_models.files import check_output_path
from labeler.commands import GROUPS_HELP
from labeler.marker_groups import load_groups
from labeler.markerset import markerset_from_trajectories
from labeler.markerset_file import write_markerset
from labeler.plausibility import trial_warnings
from labeler.trials import TrialFileError, read_trial

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``fit`` on the ``labeler`` subparsers."""
    f = subparsers.add_parser("fit", help="fit a marker set (positions and distance ranges) on a labeled trial")
    f.add_argument("trial", help="labeled trial (.c3d or .trc)")
    f.add_argument("--groups", required=True, help=GROUPS_HELP)
    f.add_argument("--out", required=True, help="marker-set YAML to write")
    f.add_argument("--json", action="store_true", help="print one JSON object")
    f.set_defaults(func=run)
    return f


def run(args) -> int:
    """Run ``labeler fit``; bad input raises a project error (printed by the CLI)."""
    check_output_path(args.out, inputs=[args.trial, args.groups])
    trial = read_trial(args.trial)
    spec = load_groups(args.groups, labels=trial.labels)
    cols = spec.marker_columns(trial.labels)
    _refuse_duplicated_labels(trial.labels, [trial.labels[c] for c in cols], args.trial, TrialFileError)
    ms = markerset_from_trajectories(trial.points[:, cols], spec.markers, dict(spec.groups), parents=dict(spec.parents))
    warnings = [n for n in trial.notes if n.startswith("truncated")] + trial_warnings(trial.points[:, cols])
    for w in warnings:
        print(f"labeler: warning: {args.trial}: {w}", file=sys.stderr)
    write_markerset(args.out, ms)
    if args.json:
        print(json.dumps({"trial": str(args.trial), "groups": str(args.groups), "output": str(args.out),
                          "n_markers": ms.n_markers, "n_groups": ms.n_groups, "n_frames": trial.n_frames,
                          "n_joints": int(np.isfinite(ms.joint_spread_mm).sum()),
                          "notes": list(trial.notes), "warnings": warnings}))
        return 0
    print(f"wrote {args.out}: {ms.n_markers} markers in {ms.n_groups} groups, fitted on {trial.n_frames} frames")
    for n in trial.notes:
        print(f"  note: {n}")
    return 0


def _refuse_duplicated_labels(labels, used, source, error) -> None:
    """A label the groups use must name one column: say which label, and where."""
    used = set(used)
    seen: dict[str, list[int]] = {}
    for i, s in enumerate(labels):
        seen.setdefault(s, []).append(i)
    dup = {s: c for s, c in seen.items() if len(c) > 1 and s in used}
    if dup:
        s, c = next(iter(dup.items()))
        raise error(f"{source}: expected each marker label once, got {s!r} in points {[i + 1 for i in c]}"
                    + (f" (and {len(dup) - 1} more duplicated label(s))" if len(dup) > 1 else ""))
