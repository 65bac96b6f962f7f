"""``layoutopt score``: how well the labeler labels simulated captures of a layout.

Prints the labeler's metrics (the keys of ``labeler evaluate --json``);
``--plot curves.png`` also sweeps dropout, ghost count and soft-tissue
amplitude and draws the robustness curves (with ``--baseline``, against the
layout's symmetric baseline: left mirrored from right).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from layoutopt.baselines import symmetric_layout
from layoutopt.commands.body import add_body_arguments, load_body
from layoutopt.errors import CommandLineError
from layoutopt.layout_file import read_layout
from layoutopt.plots import curves_data_path, plot_robustness, write_curves
from layoutopt.scoring import causal_mode_available, robustness_curves, score_layout
from layoutopt.tasks import add_task_arguments, runner_from_args

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``score`` on ``subparsers``."""
    p = subparsers.add_parser(
        "score", help="label simulated captures of a layout and report the labeler's metrics",
        description="Place the layout on the body, move it, add noise, soft-tissue motion, dropout, "
                    "camera occlusion and ghost points, label every frame and score the labels.")
    p.add_argument("layout", type=Path, help="layout YAML file")
    p.add_argument("--motion", default="library", metavar="NAME|FILE.bvh",
                   help="'library' (every synthetic motion in turn, default), a synthetic motion "
                        "(walk, run, turn, squat, jump, arm_raise, reach, rom) or a BVH file")
    p.add_argument("--frames", type=int, default=1000, metavar="N", help="frames to simulate (default 1000)")
    p.add_argument("--dropout", type=float, default=0.2, metavar="R",
                   help="random dropout rate, in bursts, on top of occlusion (default 0.2)")
    p.add_argument("--ghosts", type=float, default=5.0, metavar="G", help="mean ghost points per frame (default 5)")
    p.add_argument("--noise-mm", type=float, default=1.0, metavar="X", help="Gaussian noise per coordinate (default 1)")
    p.add_argument("--sta-mm", type=float, default=5.0, metavar="Y", help="soft-tissue artifact amplitude (default 5)")
    p.add_argument("--cameras", type=int, default=8, metavar="N",
                   help="virtual cameras in a ring for self-occlusion, 0 for none (default 8)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--tracking", action="store_true", help="label with the tracking mode")
    p.add_argument("--frame-independent", action="store_true",
                   help="score each frame's own labels (no agreement along trajectories); with --plot, "
                        "the curves too")
    p.add_argument("--online", action="store_true",
                   help="score the causal labeler (frames one at a time, as a live system labels them)")
    p.add_argument("--lag", type=int, default=0, metavar="L",
                   help="with --online: each frame's answer may wait for L more frames (default 0)")
    p.add_argument("--skinning", choices=("rigid", "surface"), default="rigid",
                   help="markers move with their segment plus soft-tissue artifact (rigid, default), "
                        "or with the body's skin weights (surface)")
    p.add_argument("--plot", type=Path, default=None, metavar="curves.png",
                   help="also draw robustness curves (accuracy and wrong-label rate against dropout, "
                        "ghosts and soft-tissue amplitude); their data go beside it (curves.json), "
                        "for layoutopt plot")
    p.add_argument("--baseline", action="store_true",
                   help="with --plot: draw the symmetric baseline (left mirrored from right) beside it")
    p.add_argument("--curve-frames", type=int, default=300, metavar="N",
                   help="frames per point of a curve (default 300)")
    p.add_argument("--curve-mode", choices=("online", "trial", "frame_independent"), default=None,
                   help="scoring mode of the --plot curves (default: the causal labeler, online, when the score "
                        "has it, else labels agreed over the trial; --frame-independent: each frame alone)")
    add_task_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_body_arguments(p)
    p.set_defaults(func=run)
    return p


_SUMMARY = (
    ("accuracy", "accuracy (marker samples)", "{:.4f}"),
    ("ghost_rejection", "ghost rejection", "{:.4f}"),
    ("accuracy_all_points", "accuracy over all points (SOMA)", "{:.4f}"),
    ("precision", "precision", "{:.4f}"),
    ("recall", "recall", "{:.4f}"),
    ("f1", "F1", "{:.4f}"),
    ("frames_fully_correct", "frames fully correct", "{:.4f}"),
    ("wrong_label_rate", "wrong-label rate (marker samples)", "{:.5f}"),
    ("ambiguous_rate", "ambiguous rate", "{:.5f}"),
    ("missing_error_mm_median", "estimated missing markers, median error (mm)", "{:.2f}"),
    ("missing_error_mm_p95", "estimated missing markers, p95 error (mm)", "{:.2f}"),
    ("median_ms_per_frame", "labeling time, median (ms/frame)", "{:.3f}"),
    ("p99_ms_per_frame", "labeling time, p99 (ms/frame)", "{:.3f}"),
    ("missing_rate", "marker samples not seen", "{:.4f}"),
)


def _mode(st: dict) -> str:
    if st.get("online"):
        return f"causal (online, lag {st.get('lag', 0)})"
    return "labels agreed along trajectories" if st.get("trajectories", True) else "each frame on its own"


def format_score(path, score: dict) -> str:
    """The human-readable summary of ``layoutopt score``."""
    st = score["settings"]
    lines = [f"{path}: {score['n_frames']} frames of {st['motion']}, dropout {st['dropout']:g}, "
             f"{st['ghosts']:g} ghosts, noise {st['noise_mm']:g} mm, soft tissue {st['sta_mm']:g} mm, "
             f"{st['cameras']} cameras, seed {st['seed']}; "
             f"{_mode(st)}"]
    for key, label, fmt in _SUMMARY:
        value = score.get(key)
        lines.append(f"  {label:46s} {'-' if value is None else fmt.format(value)}")
    live = score.get("online")
    if live and not st.get("online"):
        lines.append("  causal, frames one at a time (lag 0, what a live system gets):")
        for key, label, fmt in _SUMMARY:
            if key in live:
                lines.append(f"    {label:44s} {'-' if live[key] is None else fmt.format(live[key])}")
    alone = score.get("frame_independent")
    if alone:
        lines.append("  each frame on its own (before the trajectory pass):")
        for key, label, fmt in _SUMMARY:
            if key in alone:
                lines.append(f"    {label:44s} {'-' if alone[key] is None else fmt.format(alone[key])}")
    return "\n".join(lines)


_MODE_TITLE = {"online": "causal labeling (each frame as it arrives)",
               "trial": "labels agreed over the whole trial",
               "frame_independent": "each frame labeled alone"}


def curve_mode(args) -> str:
    """The scoring mode of the ``--plot`` curves: ``--curve-mode``, ``--frame-independent``, or the default
    (``online`` when :func:`layoutopt.scoring.causal_mode_available`, else ``trial``)."""
    if getattr(args, "curve_mode", None):
        return args.curve_mode
    if args.frame_independent:
        return "frame_independent"

    return "online" if causal_mode_available() else "trial"


def curve_title(layout_name: str, mode: str, frames: int, motion: str, seed: int) -> str:
    """The title of the robustness curves: which layout, scoring mode, frames and seed they show."""
    return (f"{layout_name}: {_MODE_TITLE.get(mode, mode)}; {frames} frames of {motion} per point, "
            f"seed {seed}")


def run(args) -> int:
    """Run ``layoutopt score``; returns the exit status."""

    if args.frames < 1:
        raise CommandLineError(f"--frames: expected a positive number of frames, got {args.frames}")
    if args.seed < 0:
        raise CommandLineError(f"--seed: expected a non-negative integer, got {args.seed}")
    if args.lag < 0:
        raise CommandLineError(f"--lag: expected a non-negative number of frames, got {args.lag}")
    if args.lag and not args.online:
        raise CommandLineError(f"--lag: expected together with --online, got --lag {args.lag} alone")
    if args.baseline and args.plot is None:
        raise CommandLineError("--baseline: expected together with --plot, got no --plot")
    layout = read_layout(args.layout)
    body = load_body(args, layout=layout)
    score = score_layout(layout, body, motion=args.motion, frames=args.frames, dropout=args.dropout,
                         ghosts=args.ghosts, noise_mm=args.noise_mm, sta_mm=args.sta_mm,
                         cameras=args.cameras, seed=args.seed, tracking=args.tracking,
                         trajectories=not args.frame_independent, skinning=args.skinning,
                         online=args.online, lag=args.lag)
    if args.plot is not None:
        layouts = {Path(args.layout).stem: layout}
        if args.baseline:
            layouts["symmetric baseline"] = symmetric_layout(layout, body)
        base = {"dropout": args.dropout, "ghosts": args.ghosts, "noise_mm": args.noise_mm,
                "sta_mm": args.sta_mm, "cameras": args.cameras}
        mode = curve_mode(args)
        with runner_from_args(args) as runner:
            curves = robustness_curves(layouts, body, frames=args.curve_frames, motion=args.motion,
                                       base=base, seed=args.seed, mode=mode, runner=runner)
        plot_robustness(curves, args.plot, title=curve_title(Path(args.layout).name, mode, args.curve_frames,
                                                             args.motion, args.seed))
        score["plot"] = str(args.plot)
        score["plot_data"] = str(write_curves(curves_data_path(args.plot), curves))
        score["plot_mode"] = mode
    if args.json:
        print(json.dumps(score, allow_nan=False, default=lambda v: None))
    else:
        print(format_score(args.layout, score))
        if args.plot is not None:
            print(f"plotted: {args.plot} (data: {score['plot_data']}, redraw with layoutopt plot)")
    return 0
