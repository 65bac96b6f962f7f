"""Posing speed: forward kinematics, skinning the whole default body, BVH loading. Prints JSON.

Run: python benchmarks/posing.py
"""
import json
import os
import time
from pathlib import Path

import numpy as np

from body_models.bvh import load_bvh
from body_models.mesh import load_default_body
from body_models.motion import synthetic_motion
from body_models.skeleton import forward_kinematics
from body_models.skinning import skin_points


def best_of(function, repeat=3, cpu=None):
    """Best wall time of ``repeat`` runs (and, into ``cpu``, the CPU time of that run)."""
    best = (np.inf, np.inf)
    for _ in range(repeat):
        start, start_cpu = time.perf_counter(), time.process_time()
        result = function()
        best = min(best, (time.perf_counter() - start, time.process_time() - start_cpu))
    if cpu is not None:
        cpu.append(best[1])
    return best[0], result


def main():
    start = time.perf_counter()
    body = load_default_body()
    load_s = time.perf_counter() - start
    skeleton = body.skeleton
    motion = synthetic_motion("rom", skeleton, duration_s=1000 / 120.0, rate_hz=120.0, rng=0)
    cpu = []
    fk_s, transforms = best_of(lambda: forward_kinematics(skeleton, motion.q), cpu=cpu)
    skin_s, posed = best_of(lambda: skin_points(transforms, skeleton.rest_transforms, body.vertices, body.skin_index, body.skin_weight), repeat=3, cpu=cpu)
    out = {
        "load_default_body_s": round(load_s, 3),
        "n_frames": int(motion.n_frames),
        "n_vertices": int(len(body.vertices)),
        "forward_kinematics_s": round(fk_s, 4),
        "skin_all_vertices_s": round(skin_s, 3),
        "forward_kinematics_cpu_s": round(cpu[0], 4),
        "skin_all_vertices_cpu_s": round(cpu[1], 3),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "cpu_count": os.cpu_count(),
        "synthetic_motion_walk_s": round(best_of(lambda: synthetic_motion("walk", skeleton, duration_s=1000 / 120.0, rng=0))[0], 3),
    }
    shared = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "cmu_bvh"
    for name in ("cmu_12_01_walk.bvh", "131_01.bvh"):
        if (shared / name).exists():
            out[f"load_bvh_{name}_s"] = round(best_of(lambda: load_bvh(shared / name, skeleton))[0], 3)
    assert posed.shape == (1000, len(body.vertices), 3) and np.isfinite(posed).all()
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
