"""Layout quality: the optimized layout against its baselines, margins and labeling scores.

Designs a layout on the default body (48 markers, seed 0) and compares it with

(a) the best of N random layouts at the optimizer's number of objective evaluations,
(b) the symmetric layout (left limbs mirrored from right, as classic marker sets do),
(c) the optimizer's own starting layout;

each with its margins (``layoutopt check``) and its labeling score (``layoutopt score``
with dropout 0.2, 5 ghosts, 1 mm noise, 5 mm soft tissue, 8 cameras). One 1,000-frame run
moves by about half a point of accuracy from seed to seed, so each layout is scored on
``--score-seeds`` seeds: ``score`` holds the means, ``score_per_seed`` every run, and
``frame_independent`` the means of each frame's own answers (before the trajectory pass,
which hides much of a layout's weakness).

    python benchmarks/layout_quality.py [--json] [--time-limit-s 300] [--frames 1000] [--score-seeds 3]
"""
from __future__ import annotations

import argparse
import json
import sys
import time

MARGIN_KEYS = ("congruence_margin_mm", "polyhedron_margin_mm", "mirror_margin_mm", "isosceles_margin_mm",
               "min_spacing_mm", "left_right_margin_mm", "min_altitude_mm")
SCORE_KEYS = ("accuracy", "f1", "wrong_label_rate", "ambiguous_rate", "frames_fully_correct",
              "missing_error_mm_median", "median_ms_per_frame")


def _mean(runs, keys):
    """Mean of each key over the runs (None when a run has no number for it)."""
    return {k: (sum(r[k] for r in runs) / len(runs) if all(isinstance(r.get(k), (int, float)) for r in runs)
                else None) for k in keys}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--time-limit-s", type=float, default=300.0)
    parser.add_argument("--frames", type=int, default=1000, help="frames scored per layout")
    parser.add_argument("--score-seeds", type=int, default=3, help="scoring runs per layout (seeds seed, seed+1, ...)")
    parser.add_argument("--out", default=None, help="also write the optimized layout here")
    args = parser.parse_args(argv)

    from body_models.mesh import load_default_body
    from layoutopt.baselines import best_random_params, symmetric_layout
    from layoutopt.check_command import check_layout
    from layoutopt.design import build_design_problem, design_layout_on_body, layout_from_params
    from layoutopt.layout_file import write_layout
    from layoutopt.scoring import FRAME_INDEPENDENT_KEYS, score_layout

    body = load_default_body()
    setup = build_design_problem(body)
    t0 = time.perf_counter()
    outcome = design_layout_on_body(body, setup=setup, seed=args.seed, time_limit_s=args.time_limit_s)
    design_s = time.perf_counter() - t0
    result = outcome.result
    if args.out:
        write_layout(args.out, outcome.layout)
    t0 = time.perf_counter()
    x_random, _, _ = best_random_params(setup.problem, result.n_evals, rng=args.seed)
    random_s = time.perf_counter() - t0
    start_x = min(result.starts, key=lambda s: -s.score).x0 if result.starts else result.x
    layouts = {
        "optimized": outcome.layout,
        "random_best_of_n": layout_from_params(setup, x_random, settings={"baseline": "random"}),
        "symmetric": symmetric_layout(outcome.layout, body),
        "start": layout_from_params(setup, start_x, settings={"baseline": "optimizer start"}),
    }
    if args.score_seeds < 1:
        parser.error(f"--score-seeds: expected a positive number of runs, got {args.score_seeds}")
    seeds = [args.seed + i for i in range(args.score_seeds)]
    report = {"design_s": round(design_s, 1), "n_evals": int(result.n_evals), "random_s": round(random_s, 1),
              "stopped_by": result.stopped_by, "frames": args.frames, "score_seeds": seeds, "layouts": {}}
    for name, layout in layouts.items():
        margins = check_layout(layout, body=body)
        runs = [score_layout(layout, body, frames=args.frames, dropout=0.2, ghosts=5, noise_mm=1.0,
                             sta_mm=5.0, seed=s) for s in seeds]
        per_seed = [{k: r.get(k) for k in SCORE_KEYS} for r in runs]
        alone = [r["frame_independent"] for r in runs]
        report["layouts"][name] = {"margins": {k: margins.get(k) for k in MARGIN_KEYS},
                                   "score": _mean(per_seed, SCORE_KEYS), "score_per_seed": per_seed,
                                   "frame_independent": _mean(alone, FRAME_INDEPENDENT_KEYS),
                                   "frame_independent_per_seed": alone}
    opt = report["layouts"]["optimized"]["margins"]
    rnd = report["layouts"]["random_best_of_n"]["margins"]
    report["targets"] = {
        "congruence_ge_10": opt["congruence_margin_mm"] >= 10,
        "isosceles_ge_10": opt["isosceles_margin_mm"] >= 10,
        "mirror_ge_10": opt["mirror_margin_mm"] >= 10,
        "spacing_ge_40": opt["min_spacing_mm"] >= 40,
        "congruence_ge_2x_random": opt["congruence_margin_mm"] >= 2 * max(rnd["congruence_margin_mm"], 1e-9),
        "design_within_300_s": design_s <= 300,
    }
    if args.json:
        print(json.dumps(report, default=lambda v: None))
        return 0
    print(f"design: {report['design_s']} s, {report['n_evals']} evaluations ({report['stopped_by']})")
    cols = list(layouts)
    print(f"{'':28s}" + "".join(f"{c:>18s}" for c in cols))
    for k in MARGIN_KEYS:
        print(f"{k:28s}" + "".join(f"{report['layouts'][c]['margins'][k]:18.2f}" for c in cols))
    print(f"scores: means over seeds {seeds}")
    for k in SCORE_KEYS:
        print(f"{k:28s}" + "".join(f"{report['layouts'][c]['score'][k]:18.4f}" for c in cols))
    print("each frame on its own (before the trajectory pass):")
    for k in FRAME_INDEPENDENT_KEYS:
        print(f"{k:28s}" + "".join(f"{report['layouts'][c]['frame_independent'][k]:18.4f}" for c in cols))
    for k, v in report["targets"].items():
        print(f"target {k}: {'met' if v else 'SHORT'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
