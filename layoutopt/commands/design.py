"""``layoutopt design``: optimize a layout on a body and write its YAML file.

A progress bar shows the current margin. Ctrl-C (or SIGTERM, as a batch
system sends) stops the run and writes the best layout found so far (and the
checkpoint); ``--resume`` continues from a checkpoint, with the checkpoint's
seed. Every option is checked before the design starts.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import signal
import sys
import time
from pathlib import Path

from tqdm import tqdm

from body_models.files import check_output_path
from body_models.mesh import load_default_body
from layoutopt.commands.body import add_body_arguments, load_body
from layoutopt.commands.check import format_summary
from layoutopt.design import (
    DEFAULT_EVALS_PER_START,
    DEFAULT_N_STARTS,
    DEFAULT_PER_GROUP,
    DEFAULT_SHORTLIST,
    DEFAULT_SHORTLIST_MODE,
    DEFAULT_SHORTLIST_SEEDS,
    SHORTLIST_MAX_RUNS,
    DEFAULT_TOTAL_EVALS,
    build_design_problem,
    choose_marker_counts,
    design_layout_on_body,
    measured_group_spreads,
    read_per_group_file,
    split_marker_count,
)
from layoutopt.errors import CommandLineError
from layoutopt.layout_check import check_layout
from layoutopt.layout_file import write_layout
from layoutopt.optimize import load_checkpoint
from layoutopt.surface import build_charts
from layoutopt.tasks import add_task_arguments, runner_from_args
from layoutopt.visibility import load_visibility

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
                        help="total number of markers; the design chooses how many each group carries "
                             "(3 to 5), so that groups show 3 or more markers to the cameras (default: the "
                             "paper's 48-marker layout, 4 or 5 per group)")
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
    p.add_argument("--starts", type=int, default=None, metavar="N", help=f"independent starts, run in parallel (default {DEFAULT_N_STARTS})")
    p.add_argument("--evals-per-start", type=int, default=None, metavar="N",
                   help=f"objective evaluations per start (default {DEFAULT_EVALS_PER_START}; the whole run stops after "
                        f"{DEFAULT_TOTAL_EVALS}); a run that ends by its budget rather than the time limit is "
                        "reproducible")
    p.add_argument("--max-evals", type=int, default=None, metavar="N",
                   help=f"objective evaluations of the whole run (default {DEFAULT_TOTAL_EVALS})")
    p.add_argument("--time-limit-s", type=float, default=300.0, metavar="T",
                   help="wall-clock limit of the whole run (default 300)")
    p.add_argument("--resume", type=Path, default=None, metavar="CHECKPOINT",
                   help="continue a run from its checkpoint file")
    p.add_argument("--checkpoint", type=Path, default=None, metavar="FILE",
                   help="where to keep the checkpoint (default: OUT with .checkpoint.npz)")
    p.add_argument("--shortlist", type=int, default=None, metavar="K",
                   help="up to K distinct layouts of the starts that meet the margin floors (shape margins 10 mm, "
                        "spacing 40 mm) are scored by simulated labeling and the best is written "
                        "(default 6; 1: the best margin, no simulation)")
    p.add_argument("--shortlist-mode", choices=("frame_independent", "trial", "online"), default=None,
                   help="scoring mode of the shortlist (default: the causal labeler, online)")
    p.add_argument("--no-visibility", action="store_true",
                   help="do not keep markers where the scoring cameras see them (no visibility rows; "
                        "--markers then splits the counts in proportion to the default layout)")
    add_task_arguments(p)
    p.add_argument("--out", type=Path, required=True, metavar="layout.yaml", help="layout file to write")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (the layout's check, as layoutopt check --json, and the run)")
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
            raise CommandLineError(f"{name}: expected a positive finite {kind}, got {value}")

    positive("--time-limit-s", args.time_limit_s)
    positive("--evals-per-start", args.evals_per_start, integer=True)
    positive("--starts", args.starts, integer=True)
    positive("--max-evals", args.max_evals, integer=True)
    positive("--marker-diameter-mm", args.marker_diameter_mm)
    positive("--min-spacing-mm", args.min_spacing_mm)
    if args.seed is not None and args.seed < 0:
        raise CommandLineError(f"--seed: expected a non-negative integer, got {args.seed}")
    if args.markers is not None:
        if args.markers < 3:
            raise CommandLineError(f"--markers: expected at least 3 markers, got {args.markers}")
        if args.markers > MAX_DESIGN_MARKERS:
            raise CommandLineError(f"--markers: expected at most {MAX_DESIGN_MARKERS} markers (the limit of what the "
                                   f"design can hold in memory and time), got {args.markers}")


class _ProgressBar:
    """tqdm bar counting finished tasks (starts, then the shortlist's scoring runs), best margin so far."""

    def __init__(self, total_tasks, quiet):
        self.bar = None
        if not quiet:
            self.bar = tqdm(total=total_tasks, unit="task", file=sys.stderr, dynamic_ncols=True,
                            bar_format="{desc} {bar} {n_fmt}/{total_fmt} tasks {elapsed}")
        self.margin = float("nan")

    def __call__(self, progress):
        if self.bar is None:
            return
        self.margin = progress.best_margin_mm
        self.bar.set_description_str(
            f"start {progress.start_index + 1}  evals {progress.n_evals:5d}  "
            f"margin {progress.best_margin_mm:6.2f} mm", refresh=False)
        if progress.n_tasks_done is not None:
            self.bar.update(1)
        else:
            self.bar.refresh()

    def started(self, n_workers):
        """The tasks are about to run (on ``n_workers`` workers, 0: in this process)."""
        if self.bar is not None:
            where = f"{n_workers} workers" if n_workers else "this process"
            self.bar.set_description_str(f"starts on {where}", refresh=True)

    def task_done(self):
        """A shortlist scoring run finished."""
        if self.bar is not None:
            self.bar.set_description_str(f"shortlist  margin {self.margin:6.2f} mm", refresh=False)
            self.bar.update(1)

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
    # --time-limit-s counts from the command's start (body_models.commandline.run_command_line): the setup is part of it
    started = getattr(args, "command_started", None) or time.perf_counter()

    check_design_arguments(args)
    if args.resume is not None and not args.resume.is_file():
        raise CommandLineError(f"--resume {args.resume}: expected a checkpoint file, got no such file")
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
    if args.shortlist is not None and args.shortlist < 1:
        raise CommandLineError(f"--shortlist: expected a positive number of layouts, got {args.shortlist}")
    groups = tuple(str(g) for g in body.group_names)
    visibility = None
    if not args.no_visibility:
        visibility = load_visibility(body, build_charts(body, list(groups)))
    counts_from = "per-group file"
    if args.per_group is not None:
        per_group = read_per_group_file(args.per_group)
    elif args.markers is None:
        per_group = dict(DEFAULT_PER_GROUP)   # the paper's 48-marker layout
        counts_from = "default layout"
    elif visibility is not None:
        per_group = choose_marker_counts(visibility, args.markers, groups)
        counts_from = "visibility"
    else:
        per_group = split_marker_count(48 if args.markers is None else args.markers, groups)
        counts_from = "default proportions"
    if sum(per_group.values()) > MAX_DESIGN_MARKERS:
        raise CommandLineError(f"--per-group {args.per_group}: expected at most {MAX_DESIGN_MARKERS} markers in all "
                               f"(the limit of what the design can hold in memory and time), got {sum(per_group.values())}")
    spreads = measured_group_spreads(body, per_group, regions=args.regions)
    setup = build_design_problem(body, per_group, min_spacing_mm=args.min_spacing_mm,
                                 marker_diameter_mm=args.marker_diameter_mm, regions=args.regions,
                                 spread_mm=spreads, visibility=visibility)
    checkpoint = args.checkpoint or out.with_name(out.name + ".checkpoint.npz")
    check_output_path(checkpoint, option="--checkpoint", inputs=[args.per_group, args.regions, out])
    shortlist = DEFAULT_SHORTLIST if args.shortlist is None else args.shortlist
    n_starts = DEFAULT_N_STARTS if args.starts is None else args.starts
    evals = DEFAULT_EVALS_PER_START if args.evals_per_start is None else args.evals_per_start
    planned = max(n_starts, -(-(args.max_evals or DEFAULT_TOTAL_EVALS) // evals)) + (min(len(DEFAULT_SHORTLIST_SEEDS) * shortlist, SHORTLIST_MAX_RUNS) if shortlist > 1 else 0)
    bar = _ProgressBar(planned, args.quiet)
    scale = None
    if args.height_mm is not None and args.mesh is None:
        scale = {"height": float(body.height_mm) / float(load_default_body().height_mm)}
    runner = runner_from_args(args)
    try:
        with runner:
            bar.started(runner.n_workers)
            outcome = design_layout_on_body(
                body, setup=setup, seed=seed, time_limit_s=args.time_limit_s, n_starts=n_starts,
                max_evals_per_start=args.evals_per_start, max_total_evals=args.max_evals,
                callback=bar, checkpoint_path=checkpoint,
                resume=resume, body_name=body_name, body_scale=scale, runner=runner,
                shortlist=shortlist, score_mode=args.shortlist_mode or DEFAULT_SHORTLIST_MODE,
                on_task_done=bar.task_done, counts_from=counts_from, spread_from="soft-tissue simulation",
                started=started)
    finally:
        bar.close()
    write_layout(out, outcome.layout)
    report = check_layout(outcome.layout, body=body, simulate=True)
    if getattr(args, "json", False):
        run_keys = ("seed", "stopped_by", "n_evals", "time_limit_s", "shortlist_skipped")
        print(json.dumps({"output": str(out), "checkpoint": str(checkpoint), "interrupted": bool(outcome.interrupted),
                          "elapsed_s": round(outcome.result.elapsed_s, 3),
                          **{k: outcome.layout.settings.get(k) for k in run_keys}, "layout": str(out), **report},
                         allow_nan=False, default=str))
    else:
        print(format_summary(str(out), outcome.layout, report))
        print(f"wrote {out} ({outcome.layout.n_markers} markers); checkpoint {checkpoint}")
    if outcome.interrupted:
        print("interrupted: the layout written is the best found so far; "
              f"continue with --resume {checkpoint}", file=sys.stderr)
        return 130
    return 0
