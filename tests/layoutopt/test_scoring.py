"""Scoring a layout by simulated labeling, and the baselines it is measured against."""
import json

import numpy as np
import pytest

from body_models.mesh import load_default_body
from layoutopt.baselines import best_random_params, symmetric_layout
from layoutopt.layout_check import check_layout
from layoutopt.cli import main
from layoutopt.design import build_design_problem, design_layout_on_body
from layoutopt.layout_file import write_layout
from layoutopt.scoring import (FRAME_INDEPENDENT_KEYS, ConditionsTask, ScoringError, robustness_curves,
                               score_condition_tasks, score_conditions, score_layout, scoring_motion)

PER_GROUP = {"pelvis": 4, "thigh_l": 4, "thigh_r": 4, "shank_l": 3, "shank_r": 3}
KEYS = ("accuracy", "precision", "recall", "f1", "frames_fully_correct", "wrong_label_rate",
        "ambiguous_rate", "missing_error_mm_median", "median_ms_per_frame", "p99_ms_per_frame")


@pytest.fixture(scope="module")
def layout(body):
    # a start and two refinements, no shortlist (the default budget, 6,000 evaluations, and the
    # shortlist's simulated labeling took minutes; these tests score the layout themselves)
    return design_layout_on_body(body, per_group=PER_GROUP, seed=0, time_limit_s=None, n_starts=1,
                                 max_evals_per_start=150, max_total_evals=450, shortlist=1).layout


def test_clean_captures_of_a_designed_layout_label_perfectly(layout, body):
    s = score_layout(layout, body, motion="walk", frames=60, dropout=0.0, ghosts=0, noise_mm=0.0,
                     sta_mm=0.0, cameras=0, seed=1)
    assert set(KEYS) <= set(s)
    assert s["accuracy"] == 1.0 and s["wrong_label_rate"] == 0.0 and s["n_frames"] == 60


def test_dropout_and_ghosts_are_counted(layout, body):
    s = score_layout(layout, body, motion="walk", frames=60, dropout=0.3, ghosts=4, noise_mm=1.0,
                     sta_mm=0.0, cameras=0, seed=2)
    assert 0.2 < s["missing_rate"] < 0.45
    assert s["n_ghost_points"] > 100
    assert s["wrong_label_rate"] <= 0.02
    # the same run's frames on their own: what a frame-independent score of the same seed reports
    alone = score_layout(layout, body, motion="walk", frames=60, dropout=0.3, ghosts=4, noise_mm=1.0,
                         sta_mm=0.0, cameras=0, seed=2, trajectories=False)
    assert set(s["frame_independent"]) == set(FRAME_INDEPENDENT_KEYS)
    assert s["frame_independent"] == {k: alone[k] for k in FRAME_INDEPENDENT_KEYS}
    assert "frame_independent" not in alone
    assert s["accuracy"] >= alone["accuracy"]


def test_robustness_curves_are_score_runs_along_one_axis(layout, body):
    base = dict(ghosts=2.0, noise_mm=1.0, sta_mm=0.0, cameras=0)
    for trajectories in (True, False):
        curves = robustness_curves({"l": layout}, body, axes={"dropout": (0.1, 0.3)}, frames=40, motion="walk",
                                   base=base, seed=3, trajectories=trajectories)
        row = curves["l"]["dropout"]
        assert row["x"] == [0.1, 0.3]
        for x, acc, wrong in zip(row["x"], row["accuracy"], row["wrong_label_rate"]):
            s = score_layout(layout, body, motion="walk", frames=40, dropout=x, seed=3, trajectories=trajectories,
                             **base)
            assert (acc, wrong) == (s["accuracy"], s["wrong_label_rate"])
    with pytest.raises(ScoringError, match="axes: expected dropout, ghosts, sta_mm or noise_mm, got 'speed'"):
        robustness_curves({"l": layout}, body, axes={"speed": (1,)}, frames=10)


def test_library_motion_shares_the_frames():
    from layoutopt.scoring import _trials

    body = load_default_body()
    m = scoring_motion(body, "library", frames=100, rng=0)
    assert m.n_frames == 100 and m.q.shape == (100, 34)
    # each motion is a trial of its own (labeled apart: the body jumps between them)
    trials = _trials("library", 100)
    assert len(trials) == 8 and trials[0][0] == 0 and trials[-1][1] == 100
    assert all(b == c for (_, b), (c, _) in zip(trials[:-1], trials[1:]))
    jumps = np.linalg.norm(np.diff(m.q[:, 6:], axis=0), axis=1)
    assert {b - 1 for _, b in trials[:-1]} == set(np.argsort(jumps)[-7:].tolist())
    assert _trials("walk", 100) == [(0, 100)]
    with pytest.raises(ScoringError, match="motion: expected 'library', one of walk"):
        scoring_motion(body, "moonwalk", frames=10)


def test_library_motions_keep_their_natural_pace():
    """A short share of frames shows part of each motion at its own speed, not the whole motion squeezed."""
    from body_models.motion import SYNTHETIC_MOTIONS, synthetic_motion

    body = load_default_body()
    lib = scoring_motion(body, "library", frames=8 * 60, rng=0)
    n = 60
    for k, name in enumerate(SYNTHETIC_MOTIONS):
        part = lib.q[k * n : (k + 1) * n, 6:]
        natural = synthetic_motion(name, body.skeleton, duration_s=4.0, rng=0).q[:, 6:]
        speed = np.abs(np.diff(part, axis=0)).max()
        # (the library draws its own amplitudes and targets: the same pace, not the same numbers)
        assert speed <= 1.5 * np.abs(np.diff(natural, axis=0)).max(), name
        # through the middle of the capture volume: a run does not end metres away, out of the cameras' view
        root = lib.q[k * n : (k + 1) * n, :2]
        assert np.linalg.norm(root[n // 2]) < 1e-9 and np.linalg.norm(root, axis=1).max() < 1500.0, name


def test_calibration_and_scored_trial_share_the_subjects_skin_motion(layout, body):
    """The labeler's model is learned on the calibration part of one session: the soft-tissue artifact
    of the scored part is the same function of pose, so its distances stay inside the learned ranges
    (drawn anew, 4 % of them fell outside, and one pair 27 % of the time)."""
    from labeler.simulation import simulate_observations
    from layoutopt.scoring import _scene

    moving = scoring_motion(body, "library", frames=400, rng=3)
    scene = _scene(layout, body, moving, noise_mm=1.0, sta_mm=5.0, seed=3)
    assert scene.session.n_frames == scene.n_calibration + 400
    obs = simulate_observations(body, scene.placed, scene.session, noise_mm=1.0, sta_mm=5.0, cameras=0, ghosts=0,
                                dropout=0.0, deliver_from=scene.n_calibration, rng=3)
    assert obs.n_frames == 400
    ms = scene.model
    for g in ms.group_names:
        mem = ms.group_members(g)
        i, j = np.triu_indices(len(mem), 1)
        a, b = mem[i], mem[j]
        d = np.linalg.norm(obs.true_positions[:, a] - obs.true_positions[:, b], axis=2)
        inside = (d >= ms.distance_min[a, b] - 2.0) & (d <= ms.distance_max[a, b] + 2.0)
        assert inside.mean() > 0.99, g


def test_bad_settings_are_refused(layout, body):
    with pytest.raises(ScoringError, match=r"dropout: expected a number in \[0, 0.95\], got 1.5"):
        score_layout(layout, body, dropout=1.5, frames=5)


def test_symmetric_baseline_mirrors_left_from_right(layout, body):
    sym = symmetric_layout(layout, body)
    world = sym.surface_centres_world()
    for g in ("thigh_l", "shank_l"):
        left, right = sym.group_members(g), sym.group_members(g[:-2] + "_r")
        mirrored = world[right] * [-1.0, 1.0, 1.0]
        assert np.abs(world[left] - mirrored).max() < 15.0  # the body is nearly symmetric
    assert check_layout(sym, body=body)["left_right_margin_mm"] < 3.0
    assert check_layout(layout, body=body)["left_right_margin_mm"] > 10.0


def test_random_baseline_is_the_best_of_its_draws(body):
    setup = build_design_problem(body, PER_GROUP)
    x, score, violation = best_random_params(setup.problem, 5, rng=0)
    x1, score1, violation1 = best_random_params(setup.problem, 1, rng=0)  # the same first draw
    assert x.shape == x1.shape == (setup.parameterization.n_params,)
    if violation1 <= 1e-2:  # the first draw was feasible: the best of five is feasible and no worse
        assert violation <= 1e-2 and score >= score1
    else:
        assert violation <= violation1 or violation <= 1e-2


def test_random_baseline_is_the_same_on_a_runner(body):
    # the draws stay in this process, the evaluations go to the runner's tasks (here: its serial path,
    # chunked as on workers): the same best layout either way
    from layoutopt import baselines
    from layoutopt.tasks import TaskRunner

    setup = build_design_problem(body, PER_GROUP)
    x, score, violation = best_random_params(setup.problem, 7, rng=3)
    chunk = baselines._RANDOM_CHUNK
    try:
        baselines._RANDOM_CHUNK = 2
        with TaskRunner(workers=0) as runner:
            x2, score2, violation2 = best_random_params(setup.problem, 7, rng=3, runner=runner)
    finally:
        baselines._RANDOM_CHUNK = chunk
    assert np.array_equal(x, x2) and (score, violation) == (score2, violation2)


def test_score_command_prints_the_evaluate_keys(layout, tmp_path, capsys):
    path = tmp_path / "l.yaml"
    write_layout(path, layout)
    assert main(["score", str(path), "--frames", "30", "--motion", "walk", "--cameras", "0", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(KEYS) <= set(report) and report["n_frames"] == 30
    assert main(["score", str(path), "--frames", "0"]) == 2
    assert "--frames: expected a positive number of frames, got 0" in capsys.readouterr().err


# ------------------------------------------------- the causal labeler (layoutopt score --online)
def test_every_score_reports_the_causal_labeler_of_the_same_run(layout, body):
    kw = dict(motion="walk", frames=60, dropout=0.2, ghosts=3, noise_mm=1.0, sta_mm=0.0, cameras=0, seed=2)
    s = score_layout(layout, body, **kw)
    live = score_layout(layout, body, online=True, **kw)
    assert set(s["online"]) == set(FRAME_INDEPENDENT_KEYS)
    assert s["online"] == {k: live[k] for k in FRAME_INDEPENDENT_KEYS} == live["online"]
    assert live["settings"]["online"] is True and live["settings"]["lag"] == 0
    assert live["accuracy"] >= s["frame_independent"]["accuracy"]
    lagged = score_layout(layout, body, online=True, lag=5, **kw)
    assert lagged["settings"]["lag"] == 5 and lagged["online"] == live["online"]


def test_score_command_online_flags(layout, tmp_path, capsys):
    path = tmp_path / "l.yaml"
    write_layout(path, layout)
    argv = ["score", str(path), "--motion", "walk", "--frames", "30", "--cameras", "0", "--online", "--lag", "2"]
    assert main(argv + ["--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["settings"]["online"] is True and out["settings"]["lag"] == 2 and "online" in out
    assert main(argv) == 0
    assert "causal (online, lag 2)" in capsys.readouterr().out
    assert main(["score", str(path), "--frames", "30", "--lag", "2"]) == 2
    assert "--lag: expected together with --online" in capsys.readouterr().err


def test_mode_scores_picks_the_block_of_each_mode():
    from layoutopt.scoring import MODES, mode_scores

    score = {"accuracy": 0.9, "frame_independent": {"accuracy": 0.8}}
    assert MODES == ("trial", "online", "frame_independent")
    assert mode_scores(score, "trial") is score and mode_scores(score, "frame_independent") == {"accuracy": 0.8}
    with pytest.raises(ScoringError, match="mode 'online': expected a 'online' block in the score, got none"):
        mode_scores(score, "online")
    with pytest.raises(ScoringError, match="mode: expected one of trial, online, frame_independent, got 'x'"):
        mode_scores(score, "x")


def test_a_layout_designed_on_another_body_is_not_scored_on_the_default_one(layout, tmp_path, capsys):
    """It used to be scored on the default body without a word."""
    import dataclasses

    from layoutopt.layout_file import BodyInfo

    path = tmp_path / "other.yaml"
    write_layout(path, dataclasses.replace(layout, body=BodyInfo("scan.obj", "scan.obj", layout.body.height_mm)))
    assert main(["score", str(path), "--frames", "10", "--cameras", "0"]) == 2
    err = capsys.readouterr().err
    assert "--mesh: expected the body the layout was designed on ('scan.obj'), got no --mesh" in err


_TIMING = ("median_ms_per_frame", "p99_ms_per_frame")


def _answers(score):
    """A score without its timings (which differ from run to run)."""
    out = {k: v for k, v in score.items() if k not in _TIMING}
    for mode in ("online", "frame_independent"):
        if mode in out:
            out[mode] = {k: v for k, v in out[mode].items() if k not in _TIMING}
    return out


def test_conditions_scored_together_give_each_condition_alone(layout, body):
    # std and hard share the motion and the camera occlusion: the same answers as two separate runs
    conditions = {"a": {"dropout": 0.2, "ghosts": 3.0, "noise_mm": 1.0, "sta_mm": 2.0},
                  "b": {"dropout": 0.3, "ghosts": 6.0, "noise_mm": 1.0, "sta_mm": 6.0}}
    both = score_conditions(layout, body, conditions, frames=120, seed=3)
    assert list(both) == ["a", "b"]
    for name, settings in conditions.items():
        alone = score_layout(layout, body, frames=120, seed=3, **settings)
        assert _answers(both[name]) == _answers(alone)
    assert both["a"]["missing_rate"] < both["b"]["missing_rate"]
    [run] = score_condition_tasks([ConditionsTask(layout=layout, seed=3, frames=120,
                                                  conditions=tuple((n, tuple(c.items())) for n, c in conditions.items()))],
                                  body)
    assert {n: _answers(r) for n, r in run.items()} == {n: _answers(r) for n, r in both.items()}
