"""Speed of the polyhedron-search labeler, cold search every frame.

A random asymmetric 48-marker set in 11 groups (4 or 5 markers each, placed
on the 11 body segments of a standing person, deterministic seed; each group
follows the paper's rules: no near-isosceles or congruent triangles, no
flat or self-symmetric subsets), random
rigid poses per group per frame, 1 mm noise, 20 % dropout, 5 ghosts, points
shuffled; the same for 2 and 4 actors (96 and 192 markers: each actor its own
random set, the actors placed 2 m apart, 10 and 20 ghosts).

Usage::

    python benchmarks/label_speed.py [--json] [--frames N] [--seed S]

Prints ``median_ms_per_frame``, ``p99_ms_per_frame`` (wall clock),
``cpu_median_ms_per_frame`` (thread CPU time: what one core spends, honest
on a shared machine), ``frames_per_second``,
``ratio_to_paper_83ms`` (83 / median: the paper's Pentium III 700 MHz figure
for the whole body) and the accuracy, for 1 actor at the top level and under
``actors_2`` and ``actors_4`` (their medians also as ``markers_96_median_ms``
and ``markers_192_median_ms``); and ``real_trials``: the shared real trials
(CMU 01_01 with cmu41, OpenSim subject01_walk1 with gait2392, Vicon zerowire
with pig), fitted and corrupted as ``labeler evaluate --dropout 0.1 --ghosts 3
--seed 0`` does, each labeled by ``label_trial`` (trajectory pass included,
its time shared out over the frames), as a list of ``{"trial", "frames",
"median_ms_per_frame", "p99_ms_per_frame"}`` (with
``cpu_mean_ms_per_frame``, the thread CPU time of the whole ``label_trial``
per frame, ``accuracy`` and ``wrong_label_rate``; timed on a second pass over the
trial, the first loading the compiled kernels); empty, with a note, when ``../shared/data`` beside the
repository (or ``--data``) is absent.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from itertools import combinations, permutations

import numpy as np
from scipy.spatial.transform import Rotation

from labeler.markerset import concatenate_markersets, markerset_from_positions
from labeler.search import Labeler

# segment: (centre xyz mm of a standing person facing -Y, radius mm, length mm, markers)
SEGMENTS = {
    "head": ((0, 0, 1640), 85, 150, 4),
    "thorax": ((0, 0, 1330), 140, 300, 5),
    "pelvis": ((0, 0, 980), 150, 160, 5),
    "upperarm_l": ((200, 0, 1270), 50, 260, 4),
    "upperarm_r": ((-200, 0, 1270), 50, 260, 4),
    "forearm_l": ((230, 0, 1000), 40, 240, 4),
    "forearm_r": ((-230, 0, 1000), 40, 240, 4),
    "thigh_l": ((100, 0, 700), 70, 380, 5),
    "thigh_r": ((-100, 0, 700), 70, 380, 5),
    "shank_l": ((100, 0, 290), 50, 360, 4),
    "shank_r": ((-100, 0, 290), 50, 360, 4),
}


def _asymmetric(p, min_spacing_mm=40.0, min_side_gap_mm=10.0, min_height_mm=15.0):
    """The paper's placement rules for one group: spaced markers, no near-isosceles or congruent triangles, no flat group, no self-symmetric 4 markers."""
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    n = len(p)
    if np.min(d[np.triu_indices(n, 1)]) < min_spacing_mm:
        return False
    for a, b, c in combinations(range(n), 3):
        s = np.sort([d[a, b], d[a, c], d[b, c]])
        if np.min(np.diff(s)) < min_side_gap_mm:
            return False
        normal = np.cross(p[b] - p[a], p[c] - p[a])
        normal /= np.linalg.norm(normal)
        others = [k for k in range(n) if k not in (a, b, c)]
        if others and np.min(np.abs((p[others] - p[a]) @ normal)) < min_height_mm:
            return False
    # no two congruent triangles, no 4 markers matching themselves under a relabeling
    tris = [np.sort([d[a, b], d[a, c], d[b, c]]) for a, b, c in combinations(range(n), 3)]
    for t1, t2 in combinations(tris, 2):
        if np.max(np.abs(t1 - t2)) < min_side_gap_mm:
            return False
    for sub in combinations(range(n), 4):
        sub = list(sub)
        ds = d[np.ix_(sub, sub)]
        for perm in permutations(range(4)):
            if perm != (0, 1, 2, 3) and np.max(np.abs(ds - ds[np.ix_(perm, perm)])) < min_side_gap_mm:
                return False
    return True


def _sorted_triangles(p):
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    return np.array([np.sort([d[a, b], d[a, c], d[b, c]]) for a, b, c in combinations(range(len(p)), 3)])


def _no_congruent_triangle(p, placed, min_gap_mm=10.0):
    """No triangle of this group congruent (within min_gap_mm) to a triangle of a group placed before."""
    if not placed:
        return True
    mine = _sorted_triangles(p)
    theirs = np.concatenate([_sorted_triangles(q) for q in placed])
    return bool(np.all(np.abs(mine[:, None] - theirs[None]).max(axis=2) >= min_gap_mm))


def random_markerset(rng, prefix="", spread_mm=1.5):
    """Random asymmetric 48-marker set: markers on a cylinder around each segment, >= 40 mm apart.

    ``spread_mm`` is the standard deviation of a distance under the 1 mm noise of each point (sqrt(2) x 1 mm).
    """
    names, groups, positions, centres, placed = [], {}, [], {}, []
    for seg, (centre, radius, length, n) in SEGMENTS.items():
        while True:
            ang = rng.uniform(0, 2 * np.pi, n)
            z = rng.uniform(-length / 2, length / 2, n)
            r = radius * rng.uniform(0.9, 1.1, n)
            p = np.stack([r * np.cos(ang), r * np.sin(ang), z], axis=1)
            if _asymmetric(p) and _no_congruent_triangle(p, placed):
                placed.append(p)
                break
        members = [f"{prefix}{seg}_{i}" for i in range(n)]
        names += members
        groups[seg] = members
        positions.append(p)
        centres[seg] = np.asarray(centre, float)
    ms = markerset_from_positions(names, groups, np.concatenate(positions), spread_mm=spread_mm)
    return ms, centres


def simulate(ms_list, centres_list, offsets, n_frames, rng, *, noise_mm=1.0, dropout=0.2, n_ghosts=5):
    """Frames (T, K, 3) with truth (T, K) marker index (-1 ghost) for concatenated actors."""
    frames, truth = [], []
    for _ in range(n_frames):
        pts, lab, base = [], [], 0
        for ms, centres, off in zip(ms_list, centres_list, offsets):
            yaw = Rotation.from_euler("z", rng.uniform(0, 2 * np.pi))
            body_shift = off + np.r_[rng.normal(0, 300, 2), 0]
            for g, gname in enumerate(ms.group_names):
                mem = ms.group_members(g)
                rot = Rotation.from_rotvec(rng.normal(size=3) * 0.6)
                world = yaw.apply(rot.apply(ms.positions[mem]) + centres[gname] + rng.normal(0, 30, 3)) + body_shift
                world += rng.normal(0, noise_mm, world.shape)
                seen = rng.random(len(mem)) >= dropout
                pts.append(world[seen])
                lab.append(mem[seen] + base)
            base += ms.n_markers
        ghosts = rng.uniform([-1000, -1000, 0], [1000 + 2000 * (len(ms_list) - 1), 1000, 1900], (n_ghosts, 3))
        pts.append(ghosts)
        lab.append(np.full(n_ghosts, -1))
        p = np.concatenate(pts)
        lb = np.concatenate(lab)
        perm = rng.permutation(len(p))
        frames.append(p[perm])
        truth.append(lb[perm])
    k = max(len(f) for f in frames)
    out = np.full((n_frames, k, 3), np.nan)
    tr = np.full((n_frames, k), -2)
    for i, (f, t) in enumerate(zip(frames, truth)):
        out[i, : len(f)] = f
        tr[i, : len(t)] = t
    return out, tr


def run(n_actors, n_frames, seed):
    rng = np.random.default_rng(seed)
    sets, centres = [], []
    for a in range(n_actors):
        ms, c = random_markerset(rng)
        sets.append(ms)
        centres.append(c)
    offsets = [np.array([2000.0 * a, 0, 0]) for a in range(n_actors)]
    ms_all = concatenate_markersets(sets, [f"a{a}_" for a in range(n_actors)]) if n_actors > 1 else sets[0]
    labeler = Labeler(ms_all)
    frames, truth = simulate(sets, centres, offsets, n_frames, rng, n_ghosts=5 * n_actors)
    for f in frames[:20]:  # warm-up (imports, the compiled kernels' caches)
        labeler.label_frame(f)
    times = np.zeros(n_frames)
    cpu = np.zeros(n_frames)
    labels = np.full(truth.shape, -1)
    for i in range(n_frames):
        c0 = time.thread_time()
        t0 = time.perf_counter()
        r = labeler.label_frame(frames[i])
        times[i] = (time.perf_counter() - t0) * 1e3
        cpu[i] = (time.thread_time() - c0) * 1e3
        labels[i] = r.labels
    real = truth > -2
    marker_pts = truth >= 0
    correct = (labels == truth) & real
    wrong = marker_pts & (labels >= 0) & (labels != truth)
    med = float(np.median(times))
    return {
        "n_markers": ms_all.n_markers,
        "n_groups": ms_all.n_groups,
        "frames": n_frames,
        "median_ms_per_frame": round(med, 4),
        "p99_ms_per_frame": round(float(np.percentile(times, 99)), 4),
        "frames_per_second": round(1e3 / med, 1),
        "ratio_to_paper_83ms": round(83.0 / med, 1),
        "cpu_median_ms_per_frame": round(float(np.median(cpu)), 4),
        "cpu_p99_ms_per_frame": round(float(np.percentile(cpu, 99)), 4),
        "accuracy": round(float(correct.sum() / real.sum()), 5),
        "wrong_label_rate": round(float(wrong.sum() / marker_pts.sum()), 6),
        "frames_fully_correct": round(float(np.mean([np.all(correct[i] | ~real[i]) for i in range(n_frames)])), 4),
    }


REAL_TRIALS = (
    ("cmu_c3d/01_01.c3d", "cmu41"),
    ("opensim_core/subject01_walk1.trc", "gait2392"),
    ("c3d_org_samples/vicon_zerowire.c3d", "pig"),
)


def real_trial_case(path, groups, *, dropout=0.1, ghosts=3, seed=0):
    """(Labeler, frames as a list of (K_t, 3) arrays, truth (T, K)) as ``labeler evaluate`` builds them."""
    from labeler.evaluate import corrupt_points, default_fit_frames
    from labeler.marker_groups import load_groups
    from labeler.markerset import markerset_from_trajectories
    from labeler.trials import read_trial

    trial = read_trial(path)
    spec = load_groups(groups, labels=trial.labels)
    cols = spec.marker_columns(trial.labels)
    n_fit = default_fit_frames(trial.n_frames)
    ms = markerset_from_trajectories(trial.points[:n_fit, cols], spec.markers, dict(spec.groups),
                                     parents=dict(spec.parents))
    truth_col = np.full(trial.n_markers, -1, dtype=np.int64)
    truth_col[cols] = np.arange(len(cols))
    obs = corrupt_points(trial.points[n_fit:], truth_col, dropout=dropout, ghosts=ghosts, rng=seed)
    frames = [obs.points[f, obs.point_mask[f]] for f in range(obs.true_labels.shape[0])]
    truth = [obs.true_labels[f, obs.point_mask[f]] for f in range(obs.true_labels.shape[0])]
    return Labeler(ms), frames, truth


def run_real(data_dir):
    """Per shared real trial, the whole ``label_trial`` cost per frame (trajectory pass shared out)."""
    out = []
    for rel, groups in REAL_TRIALS:
        path = Path(data_dir) / rel
        if not path.exists():
            continue
        labeler, frames, truth = real_trial_case(path, groups)
        # warm-up: the whole trial once, so that every compiled kernel it needs is loaded from the cache
        # (a rarely needed one, first met in the timed pass, would add its one-time load of ~40 ms to a frame)
        labeler.label_trial(frames)
        c0 = time.thread_time()
        res = labeler.label_trial(frames)
        cpu_ms = (time.thread_time() - c0) * 1e3
        correct = n_points = wrong = n_marker = 0
        for i, tr in enumerate(truth):
            lab = res.labels[i, : len(tr)]
            correct += int(np.sum(lab == tr))
            n_points += len(tr)
            wrong += int(np.sum((tr >= 0) & (lab >= 0) & (lab != tr)))
            n_marker += int(np.sum(tr >= 0))
        out.append({
            "trial": rel,
            "frames": len(frames),
            "median_ms_per_frame": round(float(np.median(res.elapsed_ms)), 4),
            "p99_ms_per_frame": round(float(np.percentile(res.elapsed_ms, 99)), 4),
            "cpu_mean_ms_per_frame": round(cpu_ms / max(len(frames), 1), 4),
            "accuracy": round(correct / max(n_points, 1), 5),
            "wrong_label_rate": round(wrong / max(n_marker, 1), 6),
        })
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--frames", type=int, default=1000, help="frames for 1 actor (fewer for 2 and 4)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--data", default=str(Path(__file__).resolve().parents[1].parent / "shared" / "data"),
                    help="folder of the shared real trials (default: ../shared/data beside the repository)")
    ap.add_argument("--no-real", action="store_true", help="skip the real trials")
    args = ap.parse_args(argv)
    res = run(1, args.frames, args.seed)
    res["actors_2"] = run(2, max(50, args.frames // 2), args.seed + 1)
    res["actors_4"] = run(4, max(50, args.frames // 4), args.seed + 2)
    res["markers_96_median_ms"] = res["actors_2"]["median_ms_per_frame"]
    res["markers_192_median_ms"] = res["actors_4"]["median_ms_per_frame"]
    if args.no_real:
        res["real_trials"] = []
        res["real_trials_note"] = "skipped (--no-real)"
    elif Path(args.data).is_dir():
        res["real_trials"] = run_real(args.data)
    else:
        res["real_trials"] = []
        res["real_trials_note"] = f"skipped: {args.data} is absent"
    res["setup"] = "11 groups of 4-5 markers per actor, 1 mm noise, 20 % dropout, 5 ghosts per actor, cold search"
    if args.json:
        print(json.dumps(res))
        return 0
    rows = [("1 actor", res), ("2 actors", res["actors_2"]), ("4 actors", res["actors_4"])]
    keys = ["n_markers", "median_ms_per_frame", "p99_ms_per_frame", "cpu_median_ms_per_frame", "frames_per_second",
            "ratio_to_paper_83ms", "accuracy", "wrong_label_rate", "frames_fully_correct"]
    width = max(len(k) for k in keys) + 2
    print(f"{'':10s}" + "".join(f"{k:>{width}s}" for k in keys))
    for name, r in rows:
        print(f"{name:10s}" + "".join(f"{r[k]:>{width}}" for k in keys))
    for r in res["real_trials"]:
        print(f"{r['trial']}: {r['frames']} frames, median {r['median_ms_per_frame']} ms, "
              f"p99 {r['p99_ms_per_frame']} ms, accuracy {r['accuracy']}, wrong {r['wrong_label_rate']}")
    if res.get("real_trials_note"):
        print("real trials", res["real_trials_note"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
