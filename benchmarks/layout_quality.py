"""Layout quality: the optimized layout against its baselines, paired over seeds, in every scoring mode.

Designs a layout on the default body (48 markers, seed 0, ``layoutopt design``'s
defaults: visibility rows, counts per group from visibility, spreads from the
soft-tissue model, shortlist scored by simulated labeling) and compares it with

- ``symmetric``: the same layout with the left limbs mirrored from the right
  (:func:`layoutopt.baselines.symmetric_layout`), as classic marker sets do;
- ``random_best_of_n``: the best of N random layouts by the exact objective, N the
  optimizer's number of objective evaluations (:func:`layoutopt.baselines.best_random_params`);
- ``start``: the optimizer's own starting layout (of its best start).

Each layout is scored by ``layoutopt score`` (the motion library) at the ``std``
condition (dropout 0.2, 5 ghosts, 1 mm noise, 5 mm soft tissue) and the ``hard``
one (dropout 0.3, 10 ghosts, 10 mm soft tissue), on ``--seeds`` seeds each, in the
three modes (``trial``: labels agreed along trajectories; ``online``: the causal
labeler; ``frame_independent``: each frame alone); every scoring run is an
independent task (``--workers`` / ``--scheduler``, dask.distributed). A mode the
installed labeler cannot score (``online`` before ``labeler.online`` lands) is
``null``, and ``unavailable_modes`` says why.

The JSON object (``--json``) holds ``layouts[NAME][CONDITION][MODE]`` =
``{"accuracy", "wrong_label_rate", "ambiguous_rate", "per_seed": [{"seed",
"accuracy", "wrong_label_rate"}, ...], "paired": {BASELINE: {"accuracy_diff",
"accuracy_diff_se", "wrong_label_rate_diff", "wrong_label_rate_diff_se"}}}``
(``paired``: the optimized layout minus each baseline, seed by seed, mean and
standard error, under ``optimized`` only), ``layouts[NAME]["margins"]`` (the
``layoutopt check --json`` keys, sigma margins and visibility included), and
``design_s``, ``n_evals``, ``workers``, ``frames``, ``seeds``, ``targets``.

    python benchmarks/layout_quality.py [--json] [--time-limit-s 300] [--frames 1000] [--seeds 5]
                                        [--conditions std,hard] [--modes trial,online,frame_independent]
                                        [--workers N | --scheduler ADDRESS] [--layout FILE]

Where the time goes (idle 2-core machine, 2 workers): the design (its 300 s limit,
shortlist included); the random baseline, whose N draws are made in order in this process
(about 5 ms each, rejection sampling of allowed places) while its evaluations (about 5 ms
each) run on the workers; and the scoring runs, one task per (layout, seed) that
scores every condition, each in all three modes from one simulated session (about 25-30 s per
condition at 1,000 frames: the occlusion ray casting about 8 s, the trial pass 7 s, the causal
labeler 6 s, the calibration fit 3 s; the conditions of a task share the motion and the ray
casting, :func:`layoutopt.scoring.score_conditions`). The default run is 20 scoring tasks. ``random_s``, ``score_s`` and ``check_s`` report the parts.

``--layout FILE`` scores an existing layout instead of designing one: its design problem is rebuilt
from the file (counts per group, tolerances), the random baseline gets the file's recorded
``n_evals``, and there is no ``start`` baseline (nor ``design_s``).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time

NAMES = ("optimized", "symmetric", "random_best_of_n", "start")
BASELINES = ("symmetric", "random_best_of_n", "start")
MARGIN_KEYS = ("congruence_margin_mm", "polyhedron_margin_mm", "mirror_margin_mm", "isosceles_margin_mm",
               "min_spacing_mm", "left_right_margin_mm", "min_altitude_mm", "congruence_margin_sigma",
               "polyhedron_margin_sigma", "mirror_margin_sigma", "isosceles_margin_sigma",
               "group_3_visible_fraction", "verdict_ok")


def _mean_se(values):
    n = len(values)
    mean = sum(values) / n
    if n < 2:
        return mean, None
    var = sum((v - mean) ** 2 for v in values) / (n - 1)
    return mean, math.sqrt(var / n)


def _design(args, runner):
    """The optimized layout, its setup and result, as ``layoutopt design`` makes it."""
    from body_models.mesh import load_default_body
    from layoutopt.design import (DEFAULT_PER_GROUP, DEFAULT_SHORTLIST, build_design_problem, choose_marker_counts,
                                  design_layout_on_body, measured_group_spreads)
    from layoutopt.surface import build_charts
    from layoutopt.visibility import load_visibility

    body = load_default_body()
    t0 = time.perf_counter()
    groups = tuple(str(g) for g in body.group_names)
    vmap = load_visibility(body, build_charts(body, list(groups)))
    per_group = dict(DEFAULT_PER_GROUP) if args.markers is None else choose_marker_counts(vmap, args.markers, groups)
    spreads = measured_group_spreads(body, per_group)
    setup = build_design_problem(body, per_group, spread_mm=spreads, visibility=vmap)
    outcome = design_layout_on_body(body, setup=setup, seed=args.seed, time_limit_s=args.time_limit_s,
                                    runner=runner, shortlist=DEFAULT_SHORTLIST,
                                    counts_from="default layout" if args.markers is None else "visibility",
                                    spread_from="soft-tissue simulation")
    return body, setup, outcome, time.perf_counter() - t0


def _given(args):
    """A layout file instead of a design: its body, its design problem (for the random baseline) and
    its recorded number of evaluations; no optimizer start (``start`` is left out)."""
    from layoutopt.design import build_design_problem
    from layoutopt.layout_file import layout_body, read_layout
    from layoutopt.surface import build_charts
    from layoutopt.visibility import load_visibility

    layout = read_layout(args.layout)
    body = layout_body(layout)
    groups = list(layout.group_names)
    per_group = {g: int((layout.marker_group == k).sum()) for k, g in enumerate(groups)}
    spreads = {g: float(t) / 3.0 for g, t in zip(groups, layout.group_tolerance_mm) if t == t}
    vmap = load_visibility(body, build_charts(body, groups))
    setup = build_design_problem(body, per_group, spread_mm=spreads, visibility=vmap)
    n_evals = int(layout.settings.get("n_evals", 6000))
    return body, setup, layout, n_evals


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--seed", type=int, default=0, help="design seed; scoring seeds are seed, seed+1, ...")
    parser.add_argument("--time-limit-s", type=float, default=300.0)
    parser.add_argument("--frames", type=int, default=1000, help="library frames per scoring run")
    parser.add_argument("--seeds", type=int, default=5, help="scoring runs per layout and condition")
    parser.add_argument("--modes", default="trial,online,frame_independent",
                        help="comma-separated scoring modes (default all three)")
    parser.add_argument("--conditions", default="std,hard",
                        help="comma-separated conditions (default both: std,hard)")
    parser.add_argument("--layout", default=None,
                        help="score this layout file instead of designing one (no 'start' baseline; "
                             "the random baseline gets the file's recorded n_evals)")
    parser.add_argument("--out", default=None, help="also write the optimized layout here")
    parser.add_argument("--markers", type=int, default=None,
                        help="as layoutopt design --markers: the design chooses the counts per group "
                             "(default: the paper's 48-marker layout)")
    from layoutopt.tasks import add_task_arguments, runner_from_args

    add_task_arguments(parser)
    args = parser.parse_args(argv)
    if args.seeds < 1:
        parser.error(f"--seeds: expected a positive number of runs, got {args.seeds}")

    from layoutopt.baselines import best_random_params, symmetric_layout
    from layoutopt.layout_check import check_layout
    from layoutopt.design import layout_from_params
    from layoutopt.layout_file import write_layout
    from layoutopt.scoring import (CONDITIONS, MODES, ConditionsTask, ScoringError, ScoringTask, mode_scores,
                                   score_condition_tasks)

    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    unknown = sorted(set(modes) - set(MODES))
    if unknown:
        parser.error(f"--modes: expected names among {', '.join(MODES)}, got {', '.join(unknown)}")
    conditions = [c.strip() for c in args.conditions.split(",") if c.strip()]
    unknown = sorted(set(conditions) - set(CONDITIONS))
    if unknown or not conditions:
        parser.error(f"--conditions: expected names among {', '.join(CONDITIONS)}, got {args.conditions!r}")
    names = NAMES if args.layout is None else tuple(n for n in NAMES if n != "start")
    baselines = tuple(b for b in BASELINES if b in names)
    runner = runner_from_args(args)
    with runner:
        runner.start()
        workers = runner.n_workers
        if args.layout is None:
            body, setup, outcome, design_s = _design(args, runner)
            result = outcome.result
            optimized, n_evals, stopped_by = outcome.layout, int(result.n_evals), result.stopped_by
        else:
            body, setup, optimized, n_evals = _given(args)
            design_s, result, stopped_by = None, None, optimized.settings.get("stopped_by")
        if args.out:
            write_layout(args.out, optimized)
        t0 = time.perf_counter()
        # judged by the margins and the spacing, as random layouts were before visibility rows existed: most
        # random places break a visibility row, which would make the draw with the least breach the "best"
        plain = dataclasses.replace(setup.problem, visibility=None)
        x_random, _, _ = best_random_params(plain, n_evals, rng=args.seed, runner=runner)
        random_s = time.perf_counter() - t0
        layouts = {
            "optimized": optimized,
            "symmetric": symmetric_layout(optimized, body),
            "random_best_of_n": layout_from_params(setup, x_random, settings={"baseline": "random"}),
        }
        if result is not None:
            best_start = max(result.starts, key=lambda s: s.score) if result.starts else None
            layouts["start"] = layout_from_params(setup, best_start.x0 if best_start else result.x,
                                                  settings={"baseline": "optimizer start"})
        seeds = [args.seed + i for i in range(args.seeds)]
        # one task per (layout, seed) scores every condition: they share the motion and the occlusion ray casting
        joint = [ConditionsTask(layout=layouts[name], seed=s, frames=args.frames, tag=(name, s),
                                conditions=tuple((cond, tuple(CONDITIONS[cond].items())) for cond in conditions))
                 for name in names for s in seeds]
        t0 = time.perf_counter()
        joint_runs = score_condition_tasks(joint, body, runner=runner)
        score_s = time.perf_counter() - t0
        tasks, runs = [], []
        for name in names:
            for cond in conditions:
                for task, run in zip(joint, joint_runs):
                    if task.tag[0] == name:
                        tasks.append(ScoringTask(layout=task.layout, seed=task.seed, frames=task.frames,
                                                 settings=tuple(CONDITIONS[cond].items()), tag=(name, cond, task.seed)))
                        runs.append(run[cond])

    report = {"design_s": None if design_s is None else round(design_s, 1), "n_evals": n_evals,
              "workers": workers, "layout": args.layout,
              "random_s": round(random_s, 1), "score_s": round(score_s, 1), "stopped_by": stopped_by,
              "frames": args.frames, "seeds": seeds, "conditions": {c: CONDITIONS[c] for c in conditions},
              "modes": modes,
              "shortlist": {k: v for k, v in optimized.settings.items()
                            if k.startswith(("shortlist", "selected"))},
              "unavailable_modes": {}, "layouts": {}}
    t0 = time.perf_counter()
    for name in names:
        margins = check_layout(layouts[name], body=body, simulate=True)
        entry = {"margins": {k: margins.get(k) for k in MARGIN_KEYS}}
        for cond in conditions:
            entry[cond] = {}
            for mode in modes:
                per_seed = []
                for task, run in zip(tasks, runs):
                    if task.tag[:2] != (name, cond):
                        continue
                    try:
                        block = mode_scores(run, mode)
                    except ScoringError as exc:
                        report["unavailable_modes"][mode] = str(exc)
                        per_seed = None
                        break
                    per_seed.append({"seed": task.seed, "accuracy": block["accuracy"],
                                     "wrong_label_rate": block["wrong_label_rate"],
                                     "ambiguous_rate": block.get("ambiguous_rate")})
                if per_seed is None:
                    entry[cond][mode] = None
                    continue
                mean = lambda key: sum(p[key] for p in per_seed) / len(per_seed)  # noqa: E731
                amb = [p["ambiguous_rate"] for p in per_seed]
                entry[cond][mode] = {
                    "accuracy": mean("accuracy"), "wrong_label_rate": mean("wrong_label_rate"),
                    "ambiguous_rate": (sum(amb) / len(amb)) if all(a is not None for a in amb) else None,
                    "per_seed": [{k: p[k] for k in ("seed", "accuracy", "wrong_label_rate")} for p in per_seed]}
        report["layouts"][name] = entry
    report["check_s"] = round(time.perf_counter() - t0, 1)
    opt = report["layouts"]["optimized"]
    for cond in conditions:
        for mode in modes:
            if opt[cond][mode] is None:
                continue
            paired = {}
            for base in baselines:
                other = report["layouts"][base][cond][mode]
                da, sa = _mean_se([a["accuracy"] - b["accuracy"]
                                   for a, b in zip(opt[cond][mode]["per_seed"], other["per_seed"])])
                dw, sw = _mean_se([a["wrong_label_rate"] - b["wrong_label_rate"]
                                   for a, b in zip(opt[cond][mode]["per_seed"], other["per_seed"])])
                paired[base] = {"accuracy_diff": da, "accuracy_diff_se": sa,
                                "wrong_label_rate_diff": dw, "wrong_label_rate_diff_se": sw}
            opt[cond][mode]["paired"] = paired
    m = opt["margins"]
    causal = "online" if "hard" in opt and opt["hard"].get("online") else None
    targets = {
        "congruence_ge_12_mm_and_3_sigma": m["congruence_margin_mm"] >= 12 and (m["congruence_margin_sigma"] or 0) >= 3,
        "polyhedron_ge_12_mm_and_3_sigma": m["polyhedron_margin_mm"] >= 12 and (m["polyhedron_margin_sigma"] or 0) >= 3,
        "mirror_ge_10_mm": m["mirror_margin_mm"] >= 10,
        "isosceles_ge_10_mm": m["isosceles_margin_mm"] >= 10,
        "spacing_ge_40_mm": m["min_spacing_mm"] >= 40,
    }
    if design_s is not None:
        targets["design_within_300_s"] = design_s <= 300
    if causal:
        hard = opt["hard"][causal]
        for base in ("symmetric", "random_best_of_n"):
            p, b = hard["paired"][base], report["layouts"][base]["hard"][causal]
            targets[f"hard_online_wrong_le_half_{base}"] = hard["wrong_label_rate"] <= 0.5 * b["wrong_label_rate"]
            targets[f"hard_online_accuracy_plus_1_point_{base}"] = (
                p["accuracy_diff"] >= 0.01 and p["accuracy_diff_se"] is not None
                and p["accuracy_diff"] > 2 * p["accuracy_diff_se"])
    report["targets"] = targets
    if args.json:
        print(json.dumps(report, default=lambda v: None))
        return 0
    print(f"design: {report['design_s'] or args.layout} s on {workers} workers, {report['n_evals']} evaluations "
          f"({report['stopped_by']}); scoring {report['score_s']} s; seeds {seeds}, {args.frames} frames")
    print(f"{'':28s}" + "".join(f"{c:>18s}" for c in names))
    for k in MARGIN_KEYS:
        if k == "group_3_visible_fraction":
            continue
        row = [report["layouts"][c]["margins"][k] for c in names]
        print(f"{k:28s}" + "".join(f"{'-' if v is None else float(v):>18}" if not isinstance(v, float)
                                   else f"{v:18.2f}" for v in row))
    for cond in conditions:
        for mode in modes:
            if opt[cond][mode] is None:
                print(f"{cond} {mode}: unavailable ({report['unavailable_modes'].get(mode)})")
                continue
            print(f"{cond} {mode}:" + "".join(
                f"  {c} {report['layouts'][c][cond][mode]['accuracy']:.4f}/"
                f"{report['layouts'][c][cond][mode]['wrong_label_rate']:.5f}" for c in names))
            for base, p in opt[cond][mode]["paired"].items():
                se = "-" if p["accuracy_diff_se"] is None else f"{p['accuracy_diff_se']:.4f}"
                sew = "-" if p["wrong_label_rate_diff_se"] is None else f"{p['wrong_label_rate_diff_se']:.5f}"
                print(f"    optimized - {base}: accuracy {p['accuracy_diff']:+.4f} (se {se}), "
                      f"wrong {p['wrong_label_rate_diff']:+.5f} (se {sew})")
    for k, v in targets.items():
        print(f"target {k}: {'met' if v else 'SHORT'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
