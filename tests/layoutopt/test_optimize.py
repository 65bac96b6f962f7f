"""Tests of the nlopt layout optimizer (layoutopt.optimize) on analytic cylinders and spheres."""
import math
import time
from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import check_grad

from layoutopt.margins import LayoutStructureError, layout_margins
from layoutopt.objective import Parameterization, evaluate_problem
from layoutopt.optimize import (
    Budget,
    CylinderParameterization,
    DesignCheckpoint,
    GroupShape,
    design_layout,
    initial_layouts,
    load_checkpoint,
    run_start,
    save_checkpoint,
)
from tests.layouts import CYLINDER_MARKER_GROUP, CYLINDER_SHAPES, cylinder_problem

SHAPES, MARKER_GROUP = CYLINDER_SHAPES, CYLINDER_MARKER_GROUP
SMALL_BUDGET = Budget(max_evals=150, round_evals=60)


@pytest.fixture(scope="module")
def problem():
    return cylinder_problem()


@pytest.fixture(scope="module")
def start(problem):
    return initial_layouts(problem, 1, rng=1)[0]


# --------------------------------------------------------------------------- parameterization
def test_cylinder_parameterization_is_a_parameterization(problem):
    param = problem.parameterization
    assert isinstance(param, Parameterization)
    assert param.n_params == 2 * len(MARKER_GROUP)
    lower, upper = param.bounds
    assert np.all(lower < upper)
    assert lower[1] == pytest.approx(0.15 * 400) and upper[1] == pytest.approx(0.85 * 400)


def test_cylinder_positions_on_surfaces(problem):
    param = problem.parameterization
    x = np.random.default_rng(0).uniform(*param.bounds)
    p = param.to_positions(x)
    limb = MARKER_GROUP < 2
    np.testing.assert_allclose(np.hypot(p[limb, 0], p[limb, 1]), 60.0)
    np.testing.assert_allclose(np.linalg.norm(p[~limb] - [0, 0, 120.0], axis=1), 95.0)


def test_cylinder_jacobian_check_grad(problem):
    param = problem.parameterization
    x0 = np.random.default_rng(4).uniform(*param.bounds)
    for m in range(len(MARKER_GROUP)):
        for c in range(3):
            def f(x, m=m, c=c):
                return param.to_positions(x)[m, c]

            def g(x, m=m, c=c):
                out = np.zeros(param.n_params)
                out[param.param_index[m]] = param.jacobian(x)[m, c]
                return out
            assert check_grad(f, g, x0, epsilon=1e-6) < 1e-6 * 95.0 * 10


def test_elliptic_cylinder_positions():
    shape = GroupShape("cylinder", (170.0, 110.0), (-math.pi, math.pi), (45.0, 405.0))
    param = CylinderParameterization.from_shapes([shape], [0, 0, 0])
    p = param.to_positions(np.array([0.0, 50.0, math.pi / 2, 60.0, math.pi, 70.0]))
    np.testing.assert_allclose(p, [[170, 0, 50], [0, 110, 60], [-170, 0, 70]], atol=1e-12)


@pytest.mark.parametrize("kwargs, match", [
    (dict(kind="cone", semi_axes_mm=(1, 1), u_range=(0, 1), v_range=(0, 1)), "'cylinder' or 'sphere'"),
    (dict(kind="sphere", semi_axes_mm=(1, 1), u_range=(1, 0), v_range=(0, 1)),
     r"u_range: expected lower < upper, got \(1, 0\)"),
])
def test_group_shape_errors(kwargs, match):
    with pytest.raises(LayoutStructureError, match=match):
        GroupShape(**kwargs)


def test_parameterization_x_shape_error(problem):
    with pytest.raises(LayoutStructureError, match=r"x: expected shape \(22,\), got \(3,\)"):
        problem.parameterization.to_positions(np.zeros(3))


# --------------------------------------------------------------------------- starts
def test_initial_layouts_spread_and_in_bounds(problem):
    starts = initial_layouts(problem, 4, rng=0)
    lower, upper = problem.parameterization.bounds
    assert starts.shape == (4, 22)
    assert np.all((starts >= lower) & (starts <= upper))
    assert len({s.tobytes() for s in starts}) == 4
    np.testing.assert_array_equal(starts, initial_layouts(problem, 4, rng=0))
    with pytest.raises(ValueError, match="n_starts: expected >= 1, got 0"):
        initial_layouts(problem, 0)


# --------------------------------------------------------------------------- one start
@pytest.mark.parametrize("algorithm, formulation", [
    ("LD_SLSQP", "epigraph"), ("LD_MMA", "epigraph"), ("LD_CCSAQ", "epigraph"),
    ("LN_COBYLA", "epigraph"), ("LD_SLSQP", "softmin"), ("LD_SLSQP", "hybrid")])
def test_tiny_design_improves_on_its_start(problem, start, algorithm, formulation):
    result = run_start(problem, start, 0, SMALL_BUDGET, algorithm=algorithm, formulation=formulation)
    assert result.score > result.start_score + 3.0
    assert result.violation_mm <= 1e-2
    m = layout_margins(problem.parameterization.to_positions(result.x), problem.structure)
    assert m.min_spacing_mm >= 40.0 - 1e-2 and m.min_altitude_mm >= 15.0 - 1e-2
    assert m.tolerance_margin == pytest.approx(result.score)
    assert result.n_evals <= SMALL_BUDGET.max_evals
    # the history is the best score so far: non-decreasing
    history = result.history[np.isfinite(result.history)]
    assert np.all(np.diff(history) >= 0) and history[-1] == pytest.approx(result.score)


def test_same_seed_same_result(problem, start):
    a = run_start(problem, start, 7, SMALL_BUDGET)
    b = run_start(problem, start, 7, SMALL_BUDGET)
    np.testing.assert_array_equal(a.x, b.x)
    assert a.score == b.score and a.n_evals == b.n_evals


def test_interrupt_keeps_best(problem, start):
    seen = []

    def callback(progress):
        seen.append(progress.best_margin_mm)
        if progress.n_evals >= 40:
            raise KeyboardInterrupt

    result = run_start(problem, start, 0, Budget(max_evals=1000), callback=callback)
    assert result.interrupted and result.stopped_by == "interrupt"
    assert result.n_evals == 40
    assert result.score == max(seen) and result.score > result.start_score
    v = evaluate_problem(problem, result.x, with_jacobian=False)
    assert v.score == result.score and v.violation_mm <= 1e-2


def test_time_limit(problem, start):
    result = run_start(problem, start, 0, Budget(max_evals=10 ** 6, time_limit_s=0.3, round_evals=50))
    assert result.stopped_by in ("time", "converged")
    assert result.elapsed_s < 5.0


def test_clock_limits_the_rows_a_round_passes(problem, start, monkeypatch):
    # SLSQP's step costs about rows**2 and cannot be stopped inside: with a clock, a round passes
    # only the rows one step can take in time (here the first round's cap, made tiny), and says so
    import layoutopt.optimize as optimize

    passed = []
    real = optimize.evaluate_problem

    def spy(problem, x, *, soft_rows=None, hard_rows=None, **kw):
        if soft_rows is not None:
            passed.append(len(soft_rows) + len(hard_rows))
        return real(problem, x, soft_rows=soft_rows, hard_rows=hard_rows, **kw)

    monkeypatch.setattr(optimize, "evaluate_problem", spy)
    free = run_start(problem, start, 0, SMALL_BUDGET)
    assert free.stopped_by != "time" and max(passed) > 3
    monkeypatch.setattr(optimize, "_FIRST_ROUND_ROWS", 3)
    passed.clear()
    cut = run_start(problem, start, 0, Budget(max_evals=5, round_evals=5, time_limit_s=1e4))
    assert cut.n_evals == 5 and max(passed) <= 3
    assert cut.stopped_by == "time"        # not reproducible as a budget's end would be


def test_a_clock_that_never_binds_changes_nothing(problem, start):
    free = run_start(problem, start, 0, SMALL_BUDGET)
    timed = run_start(problem, start, 0, replace(SMALL_BUDGET, time_limit_s=1e4))
    assert timed.stopped_by == free.stopped_by != "time"
    np.testing.assert_array_equal(timed.x, free.x)
    assert timed.n_evals == free.n_evals


def test_run_start_errors(problem, start):
    with pytest.raises(ValueError, match=r"algorithm: expected one of .*, got 'LD_BOGUS'"):
        run_start(problem, start, 0, algorithm="LD_BOGUS")
    expected = r"formulation: expected one of \['epigraph', 'softmin', 'hybrid'\], got 'max'"
    with pytest.raises(ValueError, match=expected):
        run_start(problem, start, 0, SMALL_BUDGET, formulation="max")
    with pytest.raises(LayoutStructureError, match=r"x0: expected shape \(22,\), got \(2,\)"):
        run_start(problem, np.zeros(2), 0)


# --------------------------------------------------------------------------- multi-start
def test_design_layout_reproducible_and_best_of_starts(problem):
    a = design_layout(problem, n_starts=3, budget=SMALL_BUDGET, seed=5)
    b = design_layout(problem, n_starts=3, budget=SMALL_BUDGET, seed=5)
    np.testing.assert_array_equal(a.x, b.x)
    assert len(a.starts) == 3 and a.stopped_by == "budget" and not a.interrupted
    assert a.score == max(s.score for s in a.starts)
    assert a.margins.tolerance_margin == pytest.approx(a.score)
    np.testing.assert_allclose(a.positions, problem.parameterization.to_positions(a.x))
    assert a.checkpoint.next_start == 3
    assert a.n_evals == sum(s.n_evals for s in a.starts)


def test_interrupted_design_resumes_to_the_same_result(problem, tmp_path):
    path = tmp_path / "design.npz"
    full = design_layout(problem, n_starts=3, budget=SMALL_BUDGET, seed=2)

    def stop_in_second_start(progress):
        if progress.start_index == 1 and progress.n_evals >= 20:
            raise KeyboardInterrupt

    cut = design_layout(problem, n_starts=3, budget=SMALL_BUDGET, seed=2,
                        callback=stop_in_second_start, checkpoint_path=path)
    assert cut.interrupted and cut.stopped_by == "interrupt"
    assert cut.score >= full.starts[0].score
    ck = load_checkpoint(path)
    assert ck.next_start == 1 and ck.seed == 2 and ck.best_score == full.starts[0].score
    resumed = design_layout(problem, n_starts=3, budget=SMALL_BUDGET, resume=path)
    np.testing.assert_array_equal(resumed.x, full.x)
    assert resumed.score == full.score and len(resumed.starts) == 2


def test_refinement_resumes_to_the_same_result(problem, tmp_path):
    path = tmp_path / "refine.npz"
    kwargs = dict(n_starts=1, n_refine=2, perturb=0.05, budget=SMALL_BUDGET, seed=4)
    full = design_layout(problem, **kwargs)
    assert len(full.starts) == 3 and full.score >= full.starts[0].score

    def stop_in_last(progress):
        if progress.start_index == 2 and progress.n_evals >= 10:
            raise KeyboardInterrupt

    cut = design_layout(problem, **kwargs, callback=stop_in_last, checkpoint_path=path)
    assert cut.interrupted and load_checkpoint(path).next_start == 2
    resumed = design_layout(problem, budget=SMALL_BUDGET, resume=path)
    np.testing.assert_array_equal(resumed.x, full.x)


def test_checkpoint_round_trip(tmp_path):
    ck = DesignCheckpoint(seed=3, starts=np.arange(6.0).reshape(2, 3), next_start=1,
                          best_x=np.array([0.5, 1.5, 2.5]), best_score=4.25, best_violation_mm=0.0,
                          rng_state='{"state": 1}', start_scores=np.array([4.25]), n_refine=2,
                          perturb=0.1)
    save_checkpoint(ck, tmp_path / "c.npz")
    back = load_checkpoint(tmp_path / "c.npz")
    for name in ("starts", "best_x", "start_scores"):
        np.testing.assert_array_equal(getattr(back, name), getattr(ck, name))
    assert (back.seed, back.next_start, back.best_score, back.rng_state, back.n_refine, back.perturb) \
        == (3, 1, 4.25, '{"state": 1}', 2, 0.1)


def test_checkpoint_errors(problem, tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_text("not a checkpoint")
    with pytest.raises(LayoutStructureError, match="bad.npz: expected a design checkpoint"):
        load_checkpoint(bad)
    ck = DesignCheckpoint(seed=0, starts=np.zeros((2, 5)), next_start=0, best_x=np.zeros(5),
                          best_score=0.0, best_violation_mm=0.0, rng_state="{}",
                          start_scores=np.zeros(0))
    with pytest.raises(LayoutStructureError, match=r"starts with 22 parameters, got shape \(2, 5\)"):
        design_layout(problem, resume=ck)


def test_design_time_limit(problem):
    result = design_layout(problem, n_starts=6, budget=Budget(max_evals=10 ** 6, round_evals=50),
                           seed=0, time_limit_s=1.0)
    assert result.stopped_by == "time"
    assert result.elapsed_s < 8.0 and len(result.starts) < 6
    assert result.violation_mm <= 1e-2


def test_design_time_limit_spent_on_starts_returns_a_start(problem):
    result = design_layout(problem, n_starts=2, budget=SMALL_BUDGET, seed=0, time_limit_s=1e-9)
    assert result.stopped_by == "time" and result.starts == ()
    # the starting layouts were cut by the clock too (no repairs): those of a deadline already past
    np.testing.assert_array_equal(result.x, initial_layouts(problem, 2, rng=0, deadline=0.0)[0])
    assert result.score == pytest.approx(result.margins.tolerance_margin)


def test_initial_layouts_keep_a_deadline(problem):
    # a deadline never met changes nothing; one already past gives n_starts layouts at once
    np.testing.assert_array_equal(initial_layouts(problem, 3, rng=4, deadline=time.perf_counter() + 1e6),
                                  initial_layouts(problem, 3, rng=4))
    t0 = time.perf_counter()
    late = initial_layouts(problem, 3, rng=4, deadline=0.0)
    assert late.shape == (3, problem.parameterization.n_params) and np.all(np.isfinite(late))
    assert time.perf_counter() - t0 < 5.0


def test_total_evaluation_budget(problem):
    a = design_layout(problem, n_starts=2, n_refine=5, budget=SMALL_BUDGET, max_total_evals=200, seed=1)
    b = design_layout(problem, n_starts=2, n_refine=5, budget=SMALL_BUDGET, max_total_evals=200, seed=1)
    assert a.n_evals <= 200 and a.stopped_by == "budget"
    np.testing.assert_array_equal(a.x, b.x)
