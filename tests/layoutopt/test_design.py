"""The designer on the default body: counts, the problem, a tiny design, the CLI, Ctrl-C."""
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from layoutopt.cli import main
from layoutopt.design import (DEFAULT_PER_GROUP, DesignError, build_design_problem,
                              design_layout_on_body, neighbour_group_pairs, read_per_group_file,
                              split_marker_count)
from layoutopt.layout_file import read_layout

TINY = {"head": 3, "thigh_l": 3, "thigh_r": 3}


@pytest.mark.parametrize("n", [33, 48, 60, 96])
def test_marker_count_is_shared_over_the_groups_in_pairs(n):
    counts = split_marker_count(n)
    assert sum(counts.values()) == n
    assert min(counts.values()) >= 3
    pairs = [(g, g[:-2] + "_r") for g in counts if g.endswith("_l")]
    assert sum(abs(counts[a] - counts[b]) for a, b in pairs) <= 1


def test_default_count_is_the_paper_layout():
    assert split_marker_count(48) == DEFAULT_PER_GROUP


def test_too_few_markers_is_refused():
    with pytest.raises(DesignError, match=r"--markers: expected an integer of at least 33 .* got 20"):
        split_marker_count(20)


def test_per_group_file_errors_name_the_file_and_group(tmp_path):
    path = tmp_path / "counts.yaml"
    path.write_text("head: 4\nthigh_l: two\n", encoding="utf-8")
    with pytest.raises(DesignError, match=r"counts.yaml: thigh_l: expected an integer count of at least 3, got 'two'"):
        read_per_group_file(path)
    path.write_text("head: [4\n", encoding="utf-8")
    with pytest.raises(DesignError, match=r"counts.yaml line 2: expected YAML"):
        read_per_group_file(path)
    path.write_text("per_group: {head: 4, pelvis: 3}\n", encoding="utf-8")
    assert read_per_group_file(path) == {"head": 4, "pelvis": 3}


def test_unknown_group_is_refused(body):
    with pytest.raises(DesignError, match=r"unknown groups \['tail'\]"):
        build_design_problem(body, {"tail": 3, "head": 3})


def test_neighbours_are_the_skeleton_parent_child_pairs(body):
    pairs = set(neighbour_group_pairs(body, DEFAULT_PER_GROUP))
    assert ("pelvis", "thigh_l") in pairs and ("thigh_l", "shank_l") in pairs
    assert ("thorax", "head") in pairs and ("upperarm_r", "forearm_r") in pairs
    assert len(pairs) == 10


def test_tiny_design_improves_on_its_start_and_is_reproducible(body):
    # one start and two refinements of 60 evaluations, the shortlist scored on one seed of 100 frames
    # (the default budget, 6,000 evaluations, and 2 x 300 frames per layout took minutes, twice)
    runs = [design_layout_on_body(body, per_group=TINY, seed=3, time_limit_s=None, n_starts=1,
                                  max_evals_per_start=60, max_total_evals=180, shortlist_seeds=(0,),
                                  shortlist_frames=100) for _ in range(2)]
    result = runs[0].result
    assert result.stopped_by in ("budget", "converged")
    assert len(result.starts) == 3 and result.n_evals <= 180
    settings = runs[0].layout.settings
    assert settings["shortlist_size"] >= 2 and "shortlist_selected" in settings
    # every candidate scored at both conditions (hard picks, std guards)
    assert {"shortlist_1_accuracy", "shortlist_1_std_accuracy", "shortlist_2_std_wrong_label_rate"} <= set(settings)
    assert settings["shortlist_guard_condition"] == "std" and settings["shortlist_condition"] == "hard"
    assert result.score > result.starts[0].start_score
    assert runs[0].layout == runs[1].layout
    layout = runs[0].layout
    assert layout.n_markers == 9 and layout.margins["min_spacing_mm"] > 35.0


def test_shortlist_is_skipped_when_the_starts_took_the_time(body):
    # a time limit the starts overrun: the layout is the best margin, and the file says why no scoring ran
    out = design_layout_on_body(body, per_group=TINY, seed=3, time_limit_s=1e-6, n_starts=2,
                                max_evals_per_start=20, shortlist=3)
    assert out.layout.settings["shortlist_skipped"].startswith("time: 0 s left of 1e-06")
    assert not any(k.startswith("shortlist_1") for k in out.layout.settings)


def test_design_command_writes_a_layout_that_reads_back(tmp_path, capsys):
    out = tmp_path / "l.yaml"
    counts = tmp_path / "counts.yaml"
    counts.write_text("head: 3\nshank_l: 3\nshank_r: 3\n", encoding="utf-8")
    # 2 starts and 2 refinements of 30 evaluations (the default budget, 6,000, took minutes here)
    args = ["design", "--per-group", str(counts), "--starts", "2", "--evals-per-start", "30", "--max-evals", "120",
            "--workers", "0", "--seed", "1", "--quiet", "--out", str(out)]
    assert main(args) == 0
    first = out.read_bytes()
    layout = read_layout(out)
    assert layout.n_markers == 9 and set(layout.group_names) == {"head", "shank_l", "shank_r"}
    assert layout.settings["max_total_evals"] == 120 and layout.settings["n_evals"] <= 120
    assert "wrote" in capsys.readouterr().out
    assert main(args) == 0
    assert out.read_bytes() == first  # the same seed gives the same file


def test_design_command_bad_input(tmp_path, capsys):
    assert main(["design", "--markers", "12", "--out", str(tmp_path / "l.yaml")]) == 2
    assert "error: --markers: expected an integer in [33, 55] (3 to 5 per group" in capsys.readouterr().err
    assert main(["design", "--resume", str(tmp_path / "none.npz"), "--out", str(tmp_path / "l.yaml")]) == 2
    assert "expected a checkpoint file, got no such file" in capsys.readouterr().err


@pytest.mark.slow
def test_ctrl_c_writes_the_best_layout_so_far(tmp_path):
    out = tmp_path / "l.yaml"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    # as from a terminal: Ctrl-C delivered (a test run started in the background inherits SIGINT ignored)
    proc = subprocess.Popen([sys.executable, "-m", "layoutopt.cli", "design", "--time-limit-s", "120",
                             "--starts", "2", "--workers", "0", "--out", str(out)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 90
    checkpoint = tmp_path / "l.yaml.checkpoint.npz"
    # wait until the optimizer runs (the progress bar shows evaluations), then interrupt
    buffer = ""
    while time.time() < deadline and "evals" not in buffer:
        buffer += proc.stderr.read(1)
    time.sleep(3)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr[-500:]
    assert "interrupted" in stderr
    layout = read_layout(out)
    assert layout.n_markers == 48
    assert checkpoint.is_file()


def test_region_rows_keep_markers_allowed_and_their_gradient_is_exact(body):
    from scipy.optimize import check_grad

    from layoutopt.objective import HARD_KINDS, evaluate_problem, region_rows

    setup = build_design_problem(body, TINY)
    param = setup.parameterization
    x = param.random_params(5)
    values, jac = region_rows(param, x)
    assert values.shape == (9,) and np.all(values >= 0)  # random_params draws allowed places
    for m in range(3):
        err = check_grad(lambda y: region_rows(param, y)[0][m], lambda y: region_rows(param, y)[1][m], x,
                         epsilon=1e-6)
        assert err < 1e-3 * max(1.0, np.abs(jac[m]).max())
    v = evaluate_problem(setup.problem, x)
    region = v.hard_kind == HARD_KINDS.index("region")
    assert region.sum() == 9 and v.hard_jac.shape == (len(v.hard_values), param.n_params)
    np.testing.assert_allclose(v.hard_values[region], values)


def test_visibility_rows_follow_the_field_and_their_gradient_is_exact(body):
    from scipy.optimize import check_grad

    from layoutopt.objective import HARD_KINDS, VISIBILITY_SCALE_MM, evaluate_problem, visibility_rows
    from layoutopt.visibility import compute_visibility

    plain = build_design_problem(body, TINY)
    vmap = compute_visibility(body, plain.parameterization.charts, frames=64, every=16, n_u=4, n_v=8)
    setup = build_design_problem(body, TINY, visibility=vmap, min_visibility=0.5)
    x = setup.parameterization.random_params(5)
    values, jac = visibility_rows(setup.problem, x)
    assert values.shape == (9,) and jac.shape == (9, setup.parameterization.n_params)
    for m in range(0, 9, 4):
        err = check_grad(lambda y: visibility_rows(setup.problem, y)[0][m],
                         lambda y: visibility_rows(setup.problem, y)[1][m], x, epsilon=1e-6)
        assert err < 1e-3 * max(1.0, np.abs(jac[m]).max())
    v = evaluate_problem(setup.problem, x)
    seen = v.hard_kind == HARD_KINDS.index("visibility")
    assert seen.sum() == 9 and (v.hard_kind == HARD_KINDS.index("region")).sum() == 9
    np.testing.assert_allclose(v.hard_values[seen], values)
    np.testing.assert_allclose(v.hard_jac[seen], jac)
    # the same problem without the rows: the other rows unchanged
    w = evaluate_problem(plain.problem, x)
    np.testing.assert_allclose(v.hard_values[~seen], w.hard_values)
    assert float(values.min()) >= -0.5 * VISIBILITY_SCALE_MM


def test_shortlist_keeps_the_best_distinct_feasible_starts():
    from types import SimpleNamespace

    from layoutopt.design import _shortlist_params

    def start(score, x, violation=0.0):
        return SimpleNamespace(score=score, x=np.array(x, float), violation_mm=violation)

    result = SimpleNamespace(starts=(start(5.0, [0, 0]), start(9.0, [1, 0]), start(9.0, [1, 0]),
                                     start(20.0, [2, 0], violation=3.0), start(7.0, [3, 0])))
    picked = _shortlist_params(result, 3)
    assert [(k, s) for k, _, s in picked] == [(1, 9.0), (4, 7.0), (0, 5.0)]   # the twin and the infeasible left out
    assert len(_shortlist_params(result, 1)) == 1


def test_shortlist_floors_are_the_design_cards_and_its_runs_are_capped():
    from layoutopt.design import SHORTLIST_FLOORS_MM, meets_margin_floors, shortlist_runs

    good = {"congruence_margin_mm": 10.1, "polyhedron_margin_mm": 10.0, "mirror_margin_mm": 10.0,
            "isosceles_margin_mm": 10.5, "min_spacing_mm": 40.2}
    assert set(SHORTLIST_FLOORS_MM) == set(good) and meets_margin_floors(good)
    for key, short in (("congruence_margin_mm", 9.99), ("polyhedron_margin_mm", 9.5), ("mirror_margin_mm", 9.9),
                       ("isosceles_margin_mm", 9.0), ("min_spacing_mm", 39.9)):
        assert not meets_margin_floors(dict(good, **{key: short})), key
    assert not meets_margin_floors({k: v for k, v in good.items() if k != "mirror_margin_mm"})
    assert shortlist_runs(4, (100, 101, 102), max_runs=12) == (4, (100, 101, 102))
    assert shortlist_runs(5, (100, 101, 102), max_runs=12) == (5, (100, 101))      # seeds cut first, to 2
    assert shortlist_runs(7, (100, 101, 102), max_runs=12) == (6, (100, 101))      # then the worst margins
    assert shortlist_runs(1, (100,), max_runs=12) == (1, (100,))


def test_shortlist_choice_takes_the_best_hard_score_among_those_level_at_std():
    from layoutopt.design import DesignError, shortlist_choice

    hard = [(0.95, 0.010), (0.97, 0.002), (0.98, 0.001)]
    # the best at hard is far behind at std: the next best, level at std, is written
    assert shortlist_choice(hard, [(0.998, 0.0), (0.997, 0.0001), (0.990, 0.001)]) == 1
    assert shortlist_choice(hard, [(0.998, 0.0), (0.997, 0.0001), (0.997, 0.0)]) == 2
    assert shortlist_choice(hard, [(0.998, 0.0), (0.990, 0.0), (0.990, 0.0)]) == 0
    # the wrong-label weight counts at both conditions; a slack of 1 is the hard score alone
    assert shortlist_choice(hard, [(0.998, 0.0), (0.999, 0.0015), (0.990, 0.0)], wrong_weight=0.0) == 1
    assert shortlist_choice(hard, [(0.998, 0.0), (0.999, 0.0015), (0.990, 0.0)]) == 0
    assert shortlist_choice(hard, [(0.5, 0.5)] * 3, slack=1.0) == 2
    assert shortlist_choice([(0.9, 0.0)] * 2, [(0.99, 0.0)] * 2) == 0    # ties: the larger margin
    with pytest.raises(DesignError, match="as many guard scores as scores"):
        shortlist_choice(hard, hard[:2])
