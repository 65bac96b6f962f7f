"""``layoutopt design``: optimize a layout on a body and write its YAML file.

A progress bar shows the current margin. Ctrl-C (or SIGTERM, as a batch
system sends) stops the run and writes the best layout found so far (and the
checkpoint); ``--resume`` continues from a checkpoint, with the checkpoint's
seed. Every option is checked before the design starts.
"""
from __future__ import annotations

import argparse
import contextlib
import logging
import math
import signal
import sys
from pathlib import Path

from layoutopt.body_command import add_body_arguments, load_body

__all__ = ["add_parser", "run"]

log = logging.getLogger(__name__)

MAX_DESIGN_MARKERS = 120
"""Most markers ``layoutopt design`` takes: 120 markers peaked at 2.2 GB resident (measured; 1000 took 24 GB)."""


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``design`` on ``subparsers``."""
    p = subparsers.add_parser(
        "design", help="optimize an asymmetric marker layout on a body",
        description="Optimize marker positions on the body so that no two groups carry congruent or "
                    "mirror-image shapes and no triangle is isosceles; write the layout YAML.")
    add_body_arguments(p)
    counts = p.add_mutually_exclusive_group()
    counts.add_argument("--markers", type=int, default=None, metavar="N",
                        help="total number of markers, shared over the 11 groups (default 48)")
    counts.add_argument("--per-group", type=Path, default=None, metavar="FILE",
                        help="YAML file `group: count` (groups not named get no markers)")
    p.add_argument("--min-spacing-mm", type=float, default=40.0, metavar="D",
                   help="least centre-to-centre distance within a group and to adjacent groups (default 40)")
    p.add_argument("--marker-diameter-mm", type=float, default=14.0, metavar="D",
                   help="marker diameter (default 14)")
    p.add_argument("--regions", type=Path, default=None, metavar="FILE",
                   help="where markers may go (default: the package's regions.yaml)")
    p.add_argument("--seed", type=int, default=None,
                   help="random seed: the same seed gives the same layout (default 0; with --resume, the checkpoint's)")
    p.add_argument("--starts", type=int, default=None, metavar="N", help="independent starts (default 6)")
    p.add_argument("--evals-per-start", type=int, default=None, metavar="N",
                   help="objective evaluations per start (default 1500; the whole run stops after "
                        "6000); a run that ends by its budget rather than the time limit is "
                        "reproducible")
    p.add_argument("--time-limit-s", type=float, default=300.0, metavar="T",
                   help="wall-clock limit of the whole run (default 300)")
    p.add_argument("--resume", type=Path, default=None, metavar="CHECKPOINT",
                   help="continue a run from its checkpoint file")
    p.add_argument("--checkpoint", type=Path, default=None, metavar="FILE",
                   help="where to keep the checkpoint (default: OUT with .checkpoint.npz)")
    p.add_argument("--out", type=Path, required=True, metavar="layout.yaml", help="layout file to write")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    return p


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """While designing, SIGTERM stops the run as Ctrl-C does (best layout and checkpoint written)."""
    try:
        previous = signal.signal(signal.SIGTERM, signal.default_int_handler)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def check_design_arguments(args) -> None:
    """Refuse options that cannot give a layout, before any work (names the option and the limit)."""
    def positive(name, value, *, integer=False):
        if value is None:
            return
        if not (math.isfinite(value) and value > 0):
            kind = "integer" if integer else "number"
            raise ValueError(f"{name}: expected a positive finite {kind}, got {value}")

    positive("--time-limit-s", args.time_limit_s)
    positive("--evals-per-start", args.evals_per_start, integer=True)
    positive("--starts", args.starts, integer=True)
    positive("--marker-diameter-mm", args.marker_diameter_mm)
    positive("--min-spacing-mm", args.min_spacing_mm)
    if args.seed is not None and args.seed < 0:
        raise ValueError(f"--seed: expected a non-negative integer, got {args.seed}")
    if args.markers is not None:
        if args.markers < 3:
            raise ValueError(f"--markers: expected at least 3 markers, got {args.markers}")
        if args.markers > MAX_DESIGN_MARKERS:
            raise ValueError(f"--markers: expected at most {MAX_DESIGN_MARKERS} markers (the limit of what the "
                             f"design can hold in memory and time), got {args.markers}")


class _ProgressBar:
    """tqdm bar over the run's time limit showing the best margin so far."""

    def __init__(self, total_s, quiet):
        self.bar = None
        if not quiet:
            from tqdm import tqdm

            self.bar = tqdm(total=round(total_s) if total_s else None, unit="s", file=sys.stderr,
                            bar_format="{desc} {bar} {n_fmt}/{total_fmt} s", dynamic_ncols=True)
        self.last = 0.0

    def __call__(self, progress):
        if self.bar is None:
            return
        self.bar.set_description_str(
            f"start {progress.start_index + 1}  evals {progress.n_evals:5d}  "
            f"margin {progress.best_margin_mm:6.2f} mm", refresh=False)
        step = int(progress.elapsed_s) - int(self.last)
        if step > 0:
            self.bar.update(step)
            self.last = progress.elapsed_s

    def close(self):
        if self.bar is not None:
            self.bar.close()


def run(args) -> int:
    """Run ``layoutopt design``; returns the exit status (130 when interrupted)."""
    with _sigterm_as_interrupt():
        try:
            return _run(args)
        except KeyboardInterrupt:  # before the design's loop started or after it ended
            out = Path(args.out)
            checkpoint = args.checkpoint or out.with_name(out.name + ".checkpoint.npz")
            if Path(checkpoint).is_file():
                print(f"interrupted before the layout was written; continue with --resume {checkpoint}",
                      file=sys.stderr)
            else:
                print("interrupted before a layout was found: nothing written", file=sys.stderr)
            return 130


def _run(args) -> int:
    from layoutopt.design import (build_design_problem, design_layout_on_body, read_per_group_file,
                                  split_marker_count)
    from layoutopt.layout_file import write_layout
    from layoutopt.check_command import check_layout, format_summary

    from body_models.files import check_output_path
    from layoutopt.optimize import load_checkpoint

    check_design_arguments(args)
    if args.resume is not None and not args.resume.is_file():
        raise ValueError(f"--resume {args.resume}: expected a checkpoint file, got no such file")
    out = Path(args.out)
    check_output_path(out, inputs=[args.per_group, args.regions, args.mesh, args.joints])
    seed = 0 if args.seed is None else args.seed
    resume = None
    if args.resume is not None:
        resume = load_checkpoint(args.resume)  # a truncated or foreign file fails here, before any work
        if args.seed is not None and args.seed != resume.seed:
            print(f"note: --resume continues the run of seed {resume.seed}; --seed {args.seed} is ignored",
                  file=sys.stderr)
        seed = resume.seed
    body = load_body(args)
    body_name = "default" if args.mesh is None else str(args.mesh)
    if args.per_group is not None:
        per_group = read_per_group_file(args.per_group)
    else:
        per_group = split_marker_count(48 if args.markers is None else args.markers,
                                       tuple(str(g) for g in body.group_names))
    if sum(per_group.values()) > MAX_DESIGN_MARKERS:
        raise ValueError(f"--per-group {args.per_group}: expected at most {MAX_DESIGN_MARKERS} markers in all "
                         f"(the limit of what the design can hold in memory and time), got {sum(per_group.values())}")
    setup = build_design_problem(body, per_group, min_spacing_mm=args.min_spacing_mm,
                                 marker_diameter_mm=args.marker_diameter_mm, regions=args.regions)
    checkpoint = args.checkpoint or out.with_name(out.name + ".checkpoint.npz")
    check_output_path(checkpoint, option="--checkpoint", inputs=[args.per_group, args.regions, out])
    bar = _ProgressBar(args.time_limit_s, args.quiet)
    scale = None
    if args.height_mm is not None and args.mesh is None:
        from body_models.mesh import load_default_body

        scale = {"height": float(body.height_mm) / float(load_default_body().height_mm)}
    try:
        outcome = design_layout_on_body(body, setup=setup, seed=seed, time_limit_s=args.time_limit_s,
                                        n_starts=args.starts, max_evals_per_start=args.evals_per_start,
                                        callback=bar, checkpoint_path=checkpoint,
                                        resume=resume, body_name=body_name, body_scale=scale)
    finally:
        bar.close()
    write_layout(out, outcome.layout)
    print(format_summary(str(out), outcome.layout, check_layout(outcome.layout, body=body)))
    print(f"wrote {out} ({outcome.layout.n_markers} markers); checkpoint {checkpoint}")
    if outcome.interrupted:
        print("interrupted: the layout written is the best found so far; "
              f"continue with --resume {checkpoint}", file=sys.stderr)
        return 130
    return 0
