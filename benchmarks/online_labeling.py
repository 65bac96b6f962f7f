"""Accuracy and latency of the causal labeler (labeler.online), simulated and on real trials.

Simulated: the seed-0 design (``layoutopt design --seed 0``; pass it with
``--layout``, or it is designed here, about 4 minutes) scored by
``layoutopt score --online`` at two conditions, on seeds 0-2, lags 0 and 10:

- ``std``: ``--dropout 0.2 --ghosts 5 --noise-mm 1 --sta-mm 5``;
- ``hard``: ``--dropout 0.3 --ghosts 10 --noise-mm 1 --sta-mm 10``.

Real: the shared trials (CMU 01_01 with cmu41, OpenSim subject01_walk1 with
gait2392, Vicon zerowire with pig) as ``labeler evaluate --online --dropout
0.1 --ghosts 3 --seed 0``; each also times the online labeler's own work
beyond the per-frame search (``overhead_*``: the push with the search's
answer given on every frame, ``skip_search=0``: its time minus the search's).

Usage::

    python benchmarks/online_labeling.py [--json] [--layout seed0.yaml] [--seeds 0,1,2] [--frames 1000]

``--json`` prints one object: ``simulated[CONDITION]["lag_0" | "lag_10"]`` =
``{"accuracy", "wrong_label_rate", "ambiguous_rate", "frames_fully_correct",
"median_ms_per_frame", "p99_ms_per_frame", "per_seed": [...]}`` (means over
the seeds; latencies are the medians of the seeds' figures, wall clock of one
push including the search), and ``real_trials``: a list of the same keys
with ``"trial"`` (and ``lag``, ``overhead_median_ms_per_frame``,
``overhead_p99_ms_per_frame``). Timing on a shared machine is noisy.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

# the shared real trials and how `labeler evaluate` builds their frames: one home, the speed benchmark
from label_speed import REAL_TRIALS, real_trial_case

KEYS = ("accuracy", "wrong_label_rate", "ambiguous_rate", "frames_fully_correct", "median_ms_per_frame",
        "p99_ms_per_frame")
CONDITIONS = {
    "std": {"dropout": 0.2, "ghosts": 5.0, "noise_mm": 1.0, "sta_mm": 5.0},
    "hard": {"dropout": 0.3, "ghosts": 10.0, "noise_mm": 1.0, "sta_mm": 10.0},
}
LAGS = (0, 10)
DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"


def _design(path: Path | None) -> Path:
    if path is not None:
        return path
    from layoutopt.cli import main as layoutopt_main

    out = Path(tempfile.mkdtemp()) / "seed0.yaml"
    layoutopt_main(["design", "--seed", "0", "--time-limit-s", "300", "--out", str(out)])
    return out


def simulated(layout_path: Path, seeds, frames: int, lags=LAGS) -> dict:
    from body_models.mesh import load_default_body
    from layoutopt.layout_file import read_layout
    from layoutopt.scoring import score_layout

    layout = read_layout(layout_path)
    body = load_default_body(height_mm=layout.body.height_mm)
    out = {}
    for cond, kw in CONDITIONS.items():
        out[cond] = {}
        for lag in lags:
            per_seed = []
            for seed in seeds:
                s = score_layout(layout, body, frames=frames, seed=seed, online=True, lag=lag, **kw)
                per_seed.append({"seed": seed, **{k: s[k] for k in KEYS}})
                print(f"{cond} lag {lag} seed {seed}: " + ", ".join(f"{k} {s[k]:.5g}" for k in KEYS),
                      file=sys.stderr, flush=True)
            block = {k: float(np.mean([p[k] for p in per_seed])) for k in KEYS[:4]}
            block.update({k: float(np.median([p[k] for p in per_seed])) for k in KEYS[4:]})
            block["per_seed"] = per_seed
            out[cond][f"lag_{lag}"] = block
    return out


def _overhead(path, groups) -> tuple[float, float]:
    """Median and p99 (ms) of the online labeler's own work per push, beyond the per-frame search."""
    from labeler.online import label_trial_online

    lab, frames, _ = real_trial_case(path, groups, dropout=0.1, ghosts=3, seed=0)
    own = lab.label_trial(frames, trajectories=False)
    # every frame searched (skip_search=0), so that each push's own work is its time minus its search's
    live = label_trial_online(lab, frames, search=own, skip_search=0)
    extra = live.elapsed_ms - own.elapsed_ms
    return float(np.median(extra)), float(np.percentile(extra, 99))


def real_trials(lags=LAGS) -> list:
    from labeler.evaluate import evaluate_trial
    from labeler.marker_groups import load_groups
    from labeler.trials import read_trial

    out = []
    for rel, groups in REAL_TRIALS:
        path = DATA / rel
        if not path.exists():
            print(f"skipping {rel}: {path} not found", file=sys.stderr)
            continue
        trial = read_trial(path)
        spec = load_groups(groups, labels=trial.labels)
        for lag in lags:
            ev = evaluate_trial(trial, spec, dropout=0.1, ghosts=3, rng=0, online=True, lag=lag)
            d = ev.score.as_dict()
            row = {"trial": rel, "groups": groups, "lag": lag, **{k: float(d[k]) for k in KEYS}}
            if lag == 0:
                row["overhead_median_ms_per_frame"], row["overhead_p99_ms_per_frame"] = _overhead(path, groups)
            print(f"{rel} lag {lag}: " + ", ".join(f"{k} {v:.5g}" for k, v in row.items() if isinstance(v, float)),
                  file=sys.stderr, flush=True)
            out.append(row)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--layout", type=Path, default=None, help="the seed-0 design (default: design it, ~4 min)")
    p.add_argument("--seeds", default="0,1,2", help="simulation seeds (default 0,1,2)")
    p.add_argument("--frames", type=int, default=1000, help="simulated frames per seed (default 1000)")
    p.add_argument("--no-real", action="store_true", help="skip the real trials")
    p.add_argument("--lags", default="0,10", help="lags (default 0,10: the issue's two; fewer while developing)")
    args = p.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    lags = tuple(int(s) for s in args.lags.split(",") if s.strip())
    t0 = time.perf_counter()
    result = {"simulated": simulated(_design(args.layout), seeds, args.frames, lags),
              "real_trials": [] if args.no_real else real_trials(lags),
              "seeds": seeds, "frames": args.frames, "cpu_count": os.cpu_count(),
              "elapsed_s": round(time.perf_counter() - t0, 1)}
    if args.json:
        print(json.dumps(result))
    else:
        for cond, lags in result["simulated"].items():
            for lag, b in lags.items():
                print(f"{cond} {lag}: " + ", ".join(f"{k} {b[k]:.5g}" for k in KEYS))
        for r in result["real_trials"]:
            print(f"{r['trial']} lag {r['lag']}: " + ", ".join(f"{k} {r[k]:.5g}" for k in KEYS))
    return 0


if __name__ == "__main__":
    sys.exit(main())
