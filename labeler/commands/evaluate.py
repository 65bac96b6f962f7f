"""``labeler evaluate TRIAL --groups PRESET|groups.yaml``: fit on the first part of a labeled trial, label the rest, score it.

The run is :func:`labeler.evaluate.evaluate_trial` (corruption by dropout,
ghosts and noise; the scores of :mod:`labeler.metrics`); ``--json`` prints
one object with the score's keys and the run's settings, ``--per-group`` adds
what became of each group's marker points.
"""
from __future__ import annotations

import argparse
import json
import math

from body_models.commandline import json_value
from labeler.commands import GROUPS_HELP
from labeler.commands.label import add_online_arguments, check_lag
from labeler.evaluate import evaluate_trial
from labeler.marker_groups import load_groups
from labeler.metrics import OUTCOMES
from labeler.trials import read_trial

__all__ = ["add_parser", "run"]


def _seed(text: str) -> int:
    """argparse type of ``--seed``: a non-negative integer."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {value}")
    return value


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``evaluate`` on the ``labeler`` subparsers."""
    e = subparsers.add_parser("evaluate", help="fit on the first part of a labeled trial, label the rest, score it")
    e.add_argument("trial", help="labeled trial (.c3d or .trc)")
    e.add_argument("--groups", required=True, help=GROUPS_HELP)
    e.add_argument("--fit-frames", type=int, default=None, help="frames used to fit (default: first third, >= 60)")
    e.add_argument("--dropout", type=float, default=0.0, help="fraction of marker samples dropped, in bursts")
    e.add_argument("--ghosts", type=int, default=0, help="mean ghost points added per frame (Poisson)")
    e.add_argument("--noise-mm", type=float, default=0.0, help="Gaussian noise per coordinate (mm)")
    e.add_argument("--seed", type=_seed, default=0, help="random seed of corruption and shuffling")
    e.add_argument("--tracking", action="store_true", help="use the labeler's tracking mode")
    e.add_argument("--frame-independent", action="store_true",
                   help="score each frame's own labels (no agreement along trajectories)")
    add_online_arguments(e, "score the causal labeler (frames one at a time, as a live system labels them)")
    e.add_argument("--json", action="store_true", help="print one JSON object")
    e.add_argument("--per-group", action="store_true",
                   help="also give, per group, what became of the marker points (correct, wrong, ambiguous, ...)")
    e.set_defaults(func=run)
    return e


def _mode(args) -> str:
    if args.online:
        return f"causal, online, lag {args.lag}"
    return "each frame on its own" if args.frame_independent else "labels agreed along trajectories"


def _pct(v) -> str:
    return "n/a" if not math.isfinite(v) else f"{100 * v:.2f} %"


def _num(v, unit: str) -> str:
    return "n/a" if not math.isfinite(v) else f"{v:.2f} {unit}"


def run(args) -> int:
    """Run ``labeler evaluate``; bad input raises a project error (printed by the CLI)."""
    check_lag(args)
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
    d = {k: json_value(v) for k, v in ev.score.as_dict().items()}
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
    lines = [
        f"{args.trial}: fitted on {ev.fit_frames} frames, labeled {ev.test_frames} "
        f"(dropout {args.dropout}, ghosts {args.ghosts}, noise {args.noise_mm} mm, seed {args.seed}; "
        f"{_mode(args)})",
        f"  accuracy              {_pct(s.accuracy)}  (of {s.n_marker_points} marker samples; "
        f"all points, SOMA's figure: {_pct(s.accuracy_all_points)})",
        f"  ghost rejection       {_pct(s.ghost_rejection)}  ({s.n_ghosts_labeled} of {s.n_ghost_points} ghosts named)",
        f"  precision / recall    {_pct(s.precision)} / {_pct(s.recall)}   F1 {_pct(s.f1)}",
        f"  frames fully correct  {_pct(s.frames_fully_correct)}",
        f"  wrong-label rate      {_pct(s.wrong_label_rate)}  ({s.n_wrong} of {s.n_marker_points} marker samples named wrongly)",
        f"  ambiguous rate        {_pct(s.ambiguous_rate)}",
        f"  estimated error       median {_num(s.missing_error_mm_median, 'mm')}, "
        f"p95 {_num(s.missing_error_mm_p95, 'mm')} ({s.n_estimated_scored} samples)",
        f"  time per frame        median {_num(s.median_ms_per_frame, 'ms')}, p99 {_num(s.p99_ms_per_frame, 'ms')}",
    ]
    if args.per_group:
        lines.append("  per group: " + " / ".join(OUTCOMES))
        for g, c in ev.outcomes.items():
            total = sum(c.values())
            if total:
                lines.append(f"    {g:<14s}" + "  ".join(f"{100 * c[o] / total:6.2f}" for o in OUTCOMES) + " %")
    for n in trial.notes:
        lines.append(f"  note: {n}")
    print("\n".join(lines))
    return 0
