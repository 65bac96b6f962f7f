"""Speed-up of the design's starts on 2 dask workers over 1, and the same layout on both.

Runs the multi-start of ``layoutopt design`` (48 markers on the default body, the
design's problem: visibility rows, soft-tissue spreads) with a fixed evaluation
budget and no clock, so that both runs do the same work: ``--starts`` starts of
``--evals`` evaluations each (refinement starts when some converge early, as in the
design), first on a local cluster of 1 worker, then of 2. The time is the wall clock
of the starts alone (``layoutopt.optimize.design_layout``), the clusters started and
their workers warmed by a first task before it; the shortlist is not run.

    python benchmarks/design_workers.py [--json] [--starts 4] [--evals 400] [--seed 0]

The JSON object holds ``workers_1_s``, ``workers_2_s``, ``speedup`` (the first over
the second), ``n_evals`` (of each run), ``same_layout`` (the two runs' best parameters
are equal), ``load_before`` / ``load_after`` (the 1-minute load average: on a shared
machine the figure is only as good as the load was low) and ``cpu_count``.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np


def _warm(_):
    return os.getpid()


def _setup():
    from body_models.mesh import load_default_body
    from layoutopt.design import DEFAULT_PER_GROUP, build_design_problem, measured_group_spreads
    from layoutopt.surface import build_charts
    from layoutopt.visibility import load_visibility

    body = load_default_body()
    groups = [str(g) for g in body.group_names]
    vmap = load_visibility(body, build_charts(body, groups))
    per_group = dict(DEFAULT_PER_GROUP)
    return build_design_problem(body, per_group, spread_mm=measured_group_spreads(body, per_group),
                                visibility=vmap)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--starts", type=int, default=4, help="starts (default 4, the design's)")
    parser.add_argument("--evals", type=int, default=400, help="evaluations per start (default 400)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.starts < 2 or args.evals < 1:
        parser.error(f"--starts, --evals: expected at least 2 starts and 1 evaluation, got {args.starts}, {args.evals}")

    from layoutopt.design import ALGORITHM
    from layoutopt.optimize import Budget, design_layout
    from layoutopt.tasks import TaskRunner

    setup = _setup()
    total = args.starts * args.evals
    report = {"starts": args.starts, "evals_per_start": args.evals, "cpu_count": os.cpu_count(),
              "load_before": round(os.getloadavg()[0], 2)}
    results = {}
    for workers in (1, 2):
        with TaskRunner(workers=workers) as runner:
            runner.map(_warm, range(workers))
            # a first tiny design imports the optimizer's modules on every worker
            design_layout(setup.problem, n_starts=workers, budget=Budget(max_evals=2), max_total_evals=2 * workers,
                          seed=args.seed, algorithm=ALGORITHM, runner=runner)
            t0 = time.perf_counter()
            result = design_layout(setup.problem, n_starts=args.starts, n_refine=200,
                                   budget=Budget(max_evals=args.evals), max_total_evals=total, seed=args.seed,
                                   algorithm=ALGORITHM, runner=runner, refine_batch=2)
            report[f"workers_{workers}_s"] = round(time.perf_counter() - t0, 2)
            results[workers] = result
    report["n_evals"] = [int(results[w].n_evals) for w in (1, 2)]
    report["speedup"] = round(report["workers_1_s"] / report["workers_2_s"], 3)
    report["same_layout"] = bool(np.array_equal(results[1].x, results[2].x))
    report["load_after"] = round(os.getloadavg()[0], 2)
    if args.json:
        print(json.dumps(report))
    else:
        print(f"starts on 1 worker {report['workers_1_s']} s, on 2 workers {report['workers_2_s']} s: "
              f"speed-up {report['speedup']}x ({report['n_evals']} evaluations, same layout "
              f"{report['same_layout']}; load {report['load_before']} -> {report['load_after']} "
              f"on {report['cpu_count']} cores)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
