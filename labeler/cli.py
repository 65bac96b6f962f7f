"""Command-line entry point ``labeler``.

Subcommands::

    labeler fit TRIAL --groups PRESET|groups.yaml --out markerset.yaml [--json]
    labeler label INPUT --markers markerset.yaml|layout.yaml --out OUT.c3d|OUT.trc
                  [--report report.json] [--tracking] [--frame-independent] [--json]
    labeler evaluate TRIAL --groups PRESET|groups.yaml [--fit-frames N] [--dropout R]
                  [--ghosts G] [--noise-mm X] [--seed S] [--tracking] [--frame-independent]
                  [--json] [--per-group]

Trials are read in mm, Z up (a Y-up file is rotated, see :mod:`labeler.trials`);
the labeled output is written back in the input's own axes, unit and frame
numbers (a C3D output of a C3D input keeps its analog data, events and
parameter groups), atomically. Every output is checked before the work starts
(an existing, writable folder; not the input). ``labeler --version`` prints
the version. Bad input ends with ``labeler: error: ...`` on stderr and exit status 2.
"""
from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from pathlib import Path

import numpy as np

__all__ = ["main", "build_parser"]

_log = logging.getLogger(__name__)

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own errors: same format, exit 2
        self.exit(EXIT_USAGE, f"labeler: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``labeler`` (for documentation and tests)."""
    p = _Parser(prog="labeler", description="Label motion-capture points by polyhedron search.")
    p.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    p.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    f = sub.add_parser("fit", help="fit a marker set (positions and distance ranges) on a labeled trial")
    f.add_argument("trial", help="labeled trial (.c3d or .trc)")
    f.add_argument("--groups", required=True, help="a preset (cmu41, pig, gait2392) or a groups YAML file")
    f.add_argument("--out", required=True, help="marker-set YAML to write")
    f.add_argument("--json", action="store_true", help="print one JSON object")

    lab = sub.add_parser("label", help="label the points of a trial (each frame an unordered set)")
    lab.add_argument("input", help="trial to label (.c3d or .trc); its labels are ignored")
    lab.add_argument("--markers", required=True, help="marker-set YAML (from fit) or layout YAML")
    lab.add_argument("--out", required=True, help="labeled output (.c3d or .trc)")
    lab.add_argument("--report", help="write a JSON report of the labeling")
    lab.add_argument("--tracking", action="store_true", help="use the previous frame to predict (falls back)")
    lab.add_argument("--frame-independent", action="store_true",
                     help="keep each frame's own labels (no agreement along trajectories)")
    lab.add_argument("--json", action="store_true", help="print the report as one JSON object")
    lab.add_argument("--online", action="store_true",
                     help="label causally, as a live system would (frames one at a time, no future frames)")
    lab.add_argument("--lag", type=int, default=0, metavar="L",
                     help="with --online: each frame's answer may wait for L more frames (default 0)")

    e = sub.add_parser("evaluate", help="fit on the first part of a labeled trial, label the rest, score it")
    e.add_argument("trial", help="labeled trial (.c3d or .trc)")
    e.add_argument("--groups", required=True, help="a preset (cmu41, pig, gait2392) or a groups YAML file")
    e.add_argument("--fit-frames", type=int, default=None, help="frames used to fit (default: first third, >= 60)")
    e.add_argument("--dropout", type=float, default=0.0, help="fraction of marker samples dropped, in bursts")
    e.add_argument("--ghosts", type=int, default=0, help="mean ghost points added per frame (Poisson)")
    e.add_argument("--noise-mm", type=float, default=0.0, help="Gaussian noise per coordinate (mm)")
    e.add_argument("--seed", type=_seed, default=0, help="random seed of corruption and shuffling")
    e.add_argument("--tracking", action="store_true", help="use the labeler's tracking mode")
    e.add_argument("--frame-independent", action="store_true",
                   help="score each frame's own labels (no agreement along trajectories)")
    e.add_argument("--online", action="store_true",
                   help="score the causal labeler (frames one at a time, as a live system labels them)")
    e.add_argument("--lag", type=int, default=0, metavar="L",
                   help="with --online: each frame's answer may wait for L more frames (default 0)")
    e.add_argument("--json", action="store_true", help="print one JSON object")
    e.add_argument("--per-group", action="store_true",
                   help="also give, per group, what became of the marker points (correct, wrong, ambiguous, ...)")
    return p


def _version() -> str:
    import importlib.metadata

    try:
        return importlib.metadata.version("asymmark")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def _seed(text: str) -> int:
    """argparse type of ``--seed``: a non-negative integer."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {value}")
    return value


def _json_value(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, np.generic):
        return _json_value(v.item())
    return v


def _cmd_fit(args) -> int:
    from body_models.files import check_output_path

    from .groups import load_groups
    from .markerset import markerset_from_trajectories
    from .markerset_file import write_markerset
    from .plausibility import trial_warnings
    from .trials import TrialFileError, read_trial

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


def label_points(markerset, points, *, tracking: bool = False, trajectories: bool = True, online: bool = False,
                 lag: int = 0):
    """Label every frame of (T, K, 3) points; return labels, positions, status, times.

    Returns
    -------
    labels : (T, K) int64
    positions : (T, M, 3) float64, mm
    status : (T, M) int8
    frame_ms : (T,) float64
    """
    from .search import Labeler

    res = Labeler(markerset, tracking=tracking).label_trial(points, trajectories=trajectories, online=online, lag=lag)
    return res.labels, res.positions, res.status, res.elapsed_ms


def _cmd_label(args) -> int:
    from body_models.files import check_output_path, write_text_atomic

    from .markerset_file import read_markerset
    from .metrics import STATUS_AMBIGUOUS, STATUS_ESTIMATED, STATUS_MISSING, STATUS_OBSERVED
    from .plausibility import labeling_fit, trial_warnings
    from .trials import TrialFileError, read_trial, write_trial

    ext = Path(args.out).suffix.lower()
    if ext not in (".c3d", ".trc"):
        raise TrialFileError(f"--out: expected a .c3d or .trc file, got {args.out!r}")
    check_output_path(args.out, inputs=[args.input, args.markers])
    if args.report:
        check_output_path(args.report, option="--report", inputs=[args.input, args.markers, args.out])
    ms = read_markerset(args.markers)  # refuses more than markerset_file.MAX_MARKERS markers
    trial = read_trial(args.input)
    pts = np.array(trial.points)
    _check_lag(args)
    labels, positions, status, frame_ms = label_points(ms, pts, tracking=args.tracking,
                                                      trajectories=not args.frame_independent,
                                                      online=args.online, lag=args.lag)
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
    report = {k: _json_value(v) for k, v in report.items()}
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


def _mode(args) -> str:
    if args.online:
        return f"causal, online, lag {args.lag}"
    return "each frame on its own" if args.frame_independent else "labels agreed along trajectories"


def _check_lag(args) -> None:
    from .search import LabelerError

    if args.lag < 0:
        raise LabelerError(f"--lag: expected a non-negative number of frames, got {args.lag}")
    if args.lag and not args.online:
        raise LabelerError(f"--lag: expected together with --online, got --lag {args.lag} alone")


def _cmd_evaluate(args) -> int:
    from .evaluate import evaluate_trial
    from .groups import load_groups
    from .trials import read_trial

    _check_lag(args)
    trial = read_trial(args.trial)
    spec = load_groups(args.groups, labels=trial.labels)
    ev = evaluate_trial(
        trial,
        spec,
        fit_frames=args.fit_frames,
        dropout=args.dropout,
        ghosts=args.ghosts,
        noise_mm=args.noise_mm,
        tracking=args.tracking,
        trajectories=not args.frame_independent,
        online=args.online,
        lag=args.lag,
        rng=args.seed,
    )
    d = {k: _json_value(v) for k, v in ev.score.as_dict().items()}
    d.update(fit_frames=ev.fit_frames, test_frames=ev.test_frames, trial=str(args.trial), groups=str(args.groups),
             dropout=args.dropout, ghosts=args.ghosts, noise_mm=args.noise_mm, seed=args.seed,
             tracking=bool(args.tracking), trajectories=not args.frame_independent, online=bool(args.online),
             lag=int(args.lag), notes=list(trial.notes))
    if args.per_group:
        d["per_group"] = ev.outcomes
    if args.json:
        print(json.dumps(d))
        return 0
    s = ev.score

    def pct(v):
        return "n/a" if not math.isfinite(v) else f"{100 * v:.2f} %"

    def num(v, unit):
        return "n/a" if not math.isfinite(v) else f"{v:.2f} {unit}"

    lines = [
        f"{args.trial}: fitted on {ev.fit_frames} frames, labeled {ev.test_frames} "
        f"(dropout {args.dropout}, ghosts {args.ghosts}, noise {args.noise_mm} mm, seed {args.seed}; "
        f"{_mode(args)})",
        f"  accuracy              {pct(s.accuracy)}  (of {s.n_marker_points} marker samples; "
        f"all points, SOMA's figure: {pct(s.accuracy_all_points)})",
        f"  ghost rejection       {pct(s.ghost_rejection)}  ({s.n_ghosts_labeled} of {s.n_ghost_points} ghosts named)",
        f"  precision / recall    {pct(s.precision)} / {pct(s.recall)}   F1 {pct(s.f1)}",
        f"  frames fully correct  {pct(s.frames_fully_correct)}",
        f"  wrong-label rate      {pct(s.wrong_label_rate)}  ({s.n_wrong} of {s.n_marker_points} marker samples named wrongly)",
        f"  ambiguous rate        {pct(s.ambiguous_rate)}",
        f"  estimated error       median {num(s.missing_error_mm_median, 'mm')}, "
        f"p95 {num(s.missing_error_mm_p95, 'mm')} ({s.n_estimated_scored} samples)",
        f"  time per frame        median {num(s.median_ms_per_frame, 'ms')}, p99 {num(s.p99_ms_per_frame, 'ms')}",
    ]
    if args.per_group:
        from .metrics import OUTCOMES

        lines.append("  per group: " + " / ".join(OUTCOMES))
        for g, c in ev.outcomes.items():
            total = sum(c.values())
            if total:
                lines.append(f"    {g:<14s}" + "  ".join(f"{100 * c[o] / total:6.2f}" for o in OUTCOMES) + " %")
    for n in trial.notes:
        lines.append(f"  note: {n}")
    print("\n".join(lines))
    return 0


def main(argv=None) -> int:
    """Run ``labeler``; returns the exit status (0 ok, 2 bad input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.verbose:
        logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    handlers = {"fit": _cmd_fit, "label": _cmd_label, "evaluate": _cmd_evaluate}
    try:
        return handlers[args.command](args)
    except (ValueError, OSError) as exc:
        # bad input: our errors subclass ValueError (labeler.*Error); files raise OSError.
        # A ValueError from elsewhere is a bug and keeps its traceback.
        if isinstance(exc, ValueError) and not type(exc).__module__.startswith("labeler."):
            raise
        print(f"labeler: error: {exc}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
