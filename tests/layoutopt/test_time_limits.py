"""The clock paths of a design: starts that would only overrun are not run, the end's reserve follows the setup."""
import math
import time

import numpy as np
import pytest

from body_models.commandline import process_started
from layoutopt import design as design_module
from layoutopt.cli import main as layoutopt_main
from layoutopt.commands import design as design_command
from layoutopt.objective import evaluate_problem
from layoutopt.optimize import (
    _START_COST_EVALS,
    Budget,
    _run_start_task,
    _StartTask,
    design_layout,
    initial_layouts,
)
from tests.layouts import cylinder_problem


@pytest.fixture(scope="module")
def problem():
    return cylinder_problem()


def test_initial_layouts_time_an_evaluation_and_score_the_first_even_past_the_deadline(problem):
    timings = {}
    starts = initial_layouts(problem, 2, rng=5, deadline=0.0, timings=timings)   # a deadline long past
    v = evaluate_problem(problem, starts[0], with_jacobian=False)
    assert timings["first"] == (pytest.approx(v.score), pytest.approx(v.violation_mm))
    assert 0.0 < timings["eval_s"] < 5.0
    # without a deadline the same layouts as before, and the quickest evaluation of the pool
    free = {}
    np.testing.assert_array_equal(initial_layouts(problem, 2, rng=5, timings=free), initial_layouts(problem, 2, rng=5))
    assert free["eval_s"] > 0.0


def test_a_start_without_time_for_a_round_is_not_run(problem):
    x0 = initial_layouts(problem, 1, rng=1)[0]
    late = _StartTask(x0=x0, seed=7, budget=Budget(max_evals=100), algorithm="LD_SLSQP", formulation="epigraph",
                      start_index=3, deadline=time.time() + 0.5 * _START_COST_EVALS, eval_s=1.0)
    t = time.perf_counter()
    result = _run_start_task(problem, late)
    assert time.perf_counter() - t < 0.2
    assert result.n_evals == 0 and result.stopped_by == "time" and result.score == -math.inf
    assert result.violation_mm == math.inf and result.seed == 7 and np.array_equal(result.x, x0)
    # with the time for it, the same task runs
    on_time = _StartTask(x0=x0, seed=7, budget=Budget(max_evals=5, round_evals=5), algorithm="LD_SLSQP",
                         formulation="epigraph", start_index=3, deadline=time.time() + 1e4, eval_s=1e-3)
    assert _run_start_task(problem, on_time).n_evals > 0


def test_a_design_whose_evaluations_outlast_its_limit_returns_the_scored_starting_layout(problem, monkeypatch):
    import layoutopt.optimize as optimize

    calls = []
    real = optimize.evaluate_problem

    def slow(*a, **k):   # every evaluation takes 0.3 s: a limit of 1 s has no time for a start's round
        calls.append(1)
        time.sleep(0.3)
        return real(*a, **k)

    monkeypatch.setattr(optimize, "evaluate_problem", slow)
    t = time.perf_counter()
    result = design_layout(problem, n_starts=3, budget=Budget(max_evals=10 ** 6), seed=0, time_limit_s=1.0)
    assert time.perf_counter() - t < 1.6
    assert result.stopped_by == "time" and result.starts == () and len(calls) <= 4
    assert result.score == pytest.approx(real(problem, result.x, with_jacobian=False).score)


def test_process_started_counts_the_interpreter_start():
    now = time.perf_counter()
    started = process_started()
    assert 0.0 < now - started <= 600.0 or started == pytest.approx(now, abs=0.1)


def test_a_command_called_with_argv_counts_from_its_own_start(monkeypatch):
    """main([...]) in a long-lived process (a notebook, this test run) does not inherit the process's age."""
    seen = {}

    def fake_run(args):
        seen["started"] = args.command_started
        return 0

    monkeypatch.setattr(design_command, "_run", fake_run)
    before = time.perf_counter()
    assert layoutopt_main(["design", "--quiet", "--out", "unused.yaml"]) == 0
    assert before <= seen["started"] <= time.perf_counter()


def test_the_end_reserve_grows_with_a_slow_setup(monkeypatch):
    from body_models.mesh import load_default_body

    body = load_default_body()
    seen = {}

    def fake_design(problem, **kwargs):
        seen["limit"] = kwargs["time_limit_s"]
        raise KeyboardInterrupt

    monkeypatch.setattr(design_module, "design_layout", fake_design)
    per_group = {"thigh_l": 3, "thigh_r": 3, "shank_l": 3}
    setup = design_module.build_design_problem(body, per_group)
    for setup_s in (0.0, 20.0):
        with pytest.raises(KeyboardInterrupt):
            design_module.design_layout_on_body(body, setup=setup, time_limit_s=60.0, shortlist=1,
                                                started=time.perf_counter() - setup_s)
        finish = max(design_module.FINISH_TIME_SHARE * 60 + design_module.FINISH_S_PER_MARKER * 9,
                     design_module.FINISH_SETUP_RATIO * setup_s)
        assert seen["limit"] == pytest.approx(60.0 - setup_s - finish, abs=0.5)
    assert design_module.FINISH_SETUP_RATIO * 20.0 > design_module.FINISH_TIME_SHARE * 60 + 9 * 0.05
