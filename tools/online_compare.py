"""Same answers, faster? The causal labeler run on fixed trials, its answers saved, two runs compared.

A speed change to the online labeler (``labeler.online``) must not change
one label, status or confidence. This tool builds fixed cases once (the
seed-0 design simulated at std and hard, and the shared real trials as
``labeler evaluate --dropout 0.1 --ghosts 3 --seed 0`` builds them), runs
the online labeler on them with whichever ``labeler`` is on ``PYTHONPATH``
(so two checkouts, a reference and a change, run the same inputs), and compares two
runs' answers exactly. It also prints the push latency (median, p99, wall
clock of each push including its per-frame search) and the accuracy.

Usage::

    python tools/online_compare.py build CASES.pkl --layout seed0.yaml [--frames 400]
    PYTHONPATH=REFERENCE_CHECKOUT python tools/online_compare.py run CASES.pkl main.npz
    PYTHONPATH=$PWD python tools/online_compare.py run CASES.pkl mine.npz [--options '{"skip_search": 0}']
    python tools/online_compare.py diff main.npz mine.npz
"""
from __future__ import annotations

import argparse
import json
import pickle
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / ".." / "shared" / "data"
CONDITIONS = {
    "std": {"dropout": 0.2, "ghosts": 5.0, "noise_mm": 1.0, "sta_mm": 5.0},
    "hard": {"dropout": 0.3, "ghosts": 10.0, "noise_mm": 1.0, "sta_mm": 10.0},
}


def build(out: Path, layout_path: Path, frames: int, seed: int) -> None:
    """Write the cases: per case a marker set, its trials (lists of (K, 3) frames) and their true labels."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from label_speed import REAL_TRIALS, real_trial_case

    from body_models.mesh import load_default_body
    from labeler.simulation import simulate_observations
    from layoutopt.layout_file import read_layout
    from layoutopt.scoring import LIBRARY, _scene, _trials, scoring_motion

    layout = read_layout(layout_path)
    body = load_default_body(height_mm=layout.body.height_mm)
    cases = {}
    for cond, kw in CONDITIONS.items():
        moving = scoring_motion(body, LIBRARY, frames=frames, rng=seed)
        scene = _scene(layout, body, moving, noise_mm=kw["noise_mm"], sta_mm=kw["sta_mm"], seed=seed)
        obs = simulate_observations(body, scene.placed, scene.session, noise_mm=kw["noise_mm"], sta_mm=kw["sta_mm"],
                                    dropout=kw["dropout"], cameras=8, ghosts=kw["ghosts"],
                                    deliver_from=scene.n_calibration, rng=seed)
        trials = [(obs.points[a:b], obs.true_labels[a:b]) for a, b in _trials(LIBRARY, obs.n_frames)]
        cases[cond] = {"markerset": scene.model, "trials": trials}
    for rel, groups in REAL_TRIALS:
        path = DATA / rel
        if not path.exists():
            print(f"skipping {rel}: not found", file=sys.stderr)
            continue
        lab, fr, truth = real_trial_case(path, groups, dropout=0.1, ghosts=3, seed=0)
        k = max(len(f) for f in fr)
        pts = np.full((len(fr), k, 3), np.nan)
        tl = np.full((len(fr), k), -1, dtype=np.int64)
        for i, (f, t) in enumerate(zip(fr, truth)):
            pts[i, : len(f)], tl[i, : len(t)] = f, t
        cases[Path(rel).stem] = {"markerset": lab.markerset, "trials": [(pts, tl)]}
    with open(out, "wb") as fh:
        pickle.dump(cases, fh)
    print(f"wrote {out}: " + ", ".join(f"{n} ({sum(len(t[0]) for t in c['trials'])} frames)"
                                        for n, c in cases.items()))


def run(cases_path: Path, out: Path, options: dict, only: list | None, repeat: int) -> None:
    """Run the online labeler on every case; save the answers, print latency and accuracy."""
    import labeler
    from labeler.online import OnlineLabeler, label_trial_online
    from labeler.search import Labeler

    with open(cases_path, "rb") as fh:
        cases = pickle.load(fh)
    print(f"labeler from {Path(labeler.__file__).parent}", file=sys.stderr)
    saved, summary = {}, {}
    for name, case in cases.items():
        if only and name not in only:
            continue
        lab = Labeler(case["markerset"])
        label_trial_online(lab, case["trials"][0][0][:20], **options)  # warm-up (compiled kernels' caches)
        meds, p99s, cpu_meds, cpu_p99s = [], [], [], []
        for rep in range(repeat):
            wall, cpu, correct, wrong, n_points, n_marker = [], [], 0, 0, 0, 0
            for ti, (pts, truth) in enumerate(case["trials"]):
                res = _push_all(OnlineLabeler(lab, **options), pts)
                wall.append(res[3])
                cpu.append(res[4])
                if rep == 0:
                    saved[f"{name}/{ti}/labels"], saved[f"{name}/{ti}/status"] = res[0], res[1]
                    saved[f"{name}/{ti}/confidence"] = res[2]
                    saved[f"{name}/{ti}/positions"] = res[5]
                    seen = np.all(np.isfinite(pts), axis=2)
                    correct += int(np.sum((res[0] == truth) & seen))
                    n_points += int(seen.sum())
                    wrong += int(np.sum(seen & (truth >= 0) & (res[0] >= 0) & (res[0] != truth)))
                    n_marker += int(np.sum(seen & (truth >= 0)))
            e, c = np.concatenate(wall), np.concatenate(cpu)
            meds.append(float(np.median(e)))
            p99s.append(float(np.percentile(e, 99)))
            cpu_meds.append(float(np.median(c)))
            cpu_p99s.append(float(np.percentile(c, 99)))
            if rep == 0:
                acc, wr = correct / max(n_points, 1), wrong / max(n_marker, 1)
        summary[name] = {"median_ms": float(np.median(meds)), "p99_ms": float(np.median(p99s)),
                         "cpu_median_ms": float(np.median(cpu_meds)), "cpu_p99_ms": float(np.median(cpu_p99s)),
                         "medians": meds, "p99s": p99s, "accuracy": acc, "wrong_rate": wr}
        print(f"{name:16s} push wall median {np.median(meds):6.3f} p99 {np.median(p99s):6.3f} ms | cpu median "
              f"{np.median(cpu_meds):6.3f} p99 {np.median(cpu_p99s):6.3f} ms | accuracy {acc:.5f} wrong {wr:.6f}",
              flush=True)
    np.savez_compressed(out, **saved)
    Path(str(out) + ".json").write_text(json.dumps(summary))


def _push_all(online, pts):
    """Push a (T, K, 3) trial frame by frame: labels (T, K), status (T, M), confidence (T, M), and each push's
    wall and CPU (thread) time, ms."""
    t = len(pts)
    m = len(online.names)
    labels = np.full(pts.shape[:2], -1, dtype=np.int64)
    status = np.zeros((t, m), dtype=np.int8)
    conf = np.zeros((t, m))
    positions = np.full((t, m, 3), np.nan)
    wall, cpu = np.zeros(t), np.zeros(t)
    online.reset()
    answers = []
    for i in range(t):
        w0, c0 = time.perf_counter(), time.thread_time()
        r = online.push(pts[i])
        cpu[i], wall[i] = (time.thread_time() - c0) * 1e3, (time.perf_counter() - w0) * 1e3
        if r is not None:
            answers.append(r)
    answers += online.flush()
    for i, r in enumerate(answers):
        labels[i], status[i], conf[i], positions[i] = r.labels, r.status, r.confidence, r.positions
    return labels, status, conf, wall, cpu, positions


def diff(a_path: Path, b_path: Path) -> int:
    """0 when the two runs' labels, statuses and confidences are identical, else 1 (the differences listed);
    positions (the estimated ones come from pose fits: compiled arithmetic may differ in the last bits) must
    agree within 1e-6 mm, and their largest difference is printed."""
    a, b = np.load(a_path), np.load(b_path)
    bad, worst_pos = 0, 0.0
    for key in sorted(set(a.files) | set(b.files)):
        if key not in a.files or key not in b.files:
            print(f"{key}: only in one run")
            bad += 1
            continue
        x, y = a[key], b[key]
        if key.endswith("/positions"):
            same_nan = x.shape == y.shape and np.array_equal(np.isnan(x), np.isnan(y))
            gap = float(np.nanmax(np.abs(x - y), initial=0.0)) if same_nan else np.inf
            worst_pos = max(worst_pos, gap)
            if gap > 1e-6:
                print(f"{key}: positions differ (largest {gap:.3g} mm)")
                bad += 1
            continue
        if x.shape != y.shape or not np.array_equal(x, y, equal_nan=x.dtype.kind == "f"):
            where = np.argwhere(x != y) if x.shape == y.shape else []
            first = where[0].tolist() if len(where) else None
            print(f"{key}: differs ({len(where)} entries; first at {first})")
            bad += 1
    print(("identical" if not bad else f"{bad} arrays differ") + f" (positions: largest difference {worst_pos:.3g} mm)")
    return int(bad > 0)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("build")
    b.add_argument("out", type=Path)
    b.add_argument("--layout", type=Path, required=True, help="the seed-0 design (a layout YAML)")
    b.add_argument("--frames", type=int, default=400)
    b.add_argument("--seed", type=int, default=0)
    r = sub.add_parser("run")
    r.add_argument("cases", type=Path)
    r.add_argument("out", type=Path)
    r.add_argument("--options", default="{}", help="options of the online labeler, as JSON")
    r.add_argument("--only", default="", help="comma-separated case names")
    r.add_argument("--repeat", type=int, default=1, help="timing runs (answers saved from the first)")
    d = sub.add_parser("diff")
    d.add_argument("a", type=Path)
    d.add_argument("b", type=Path)
    args = p.parse_args(argv)
    if args.cmd == "build":
        build(args.out, args.layout, args.frames, args.seed)
    elif args.cmd == "run":
        run(args.cases, args.out, json.loads(args.options), [s for s in args.only.split(",") if s], args.repeat)
    else:
        return diff(args.a, args.b)
    return 0


if __name__ == "__main__":
    t0 = time.perf_counter()
    code = main()
    print(f"({time.perf_counter() - t0:.1f} s)", file=sys.stderr)
    sys.exit(code)
