"""Tasks run serially or on dask.distributed workers give the same results in the same order."""
import numpy as np
import pytest

from layoutopt.margins import build_layout_structure
from layoutopt.objective import LayoutProblem, ObjectiveSettings
from layoutopt.optimize import Budget, CylinderParameterization, GroupShape, design_layout
from layoutopt.tasks import TaskError, TaskRunner


def _square(x):
    return x * x


def _offset(shared, x):
    return shared + x


def _problem():
    shapes = [GroupShape.limb(55.0, 380.0), GroupShape.limb(40.0, 300.0)]
    mg = np.repeat([0, 1], [5, 4])
    structure = build_layout_structure(["thigh", "shank"], mg)
    return LayoutProblem(structure, CylinderParameterization.from_shapes(shapes, mg),
                         ObjectiveSettings(min_spacing_mm=35.0, min_altitude_mm=10.0))


def test_serial_runner_keeps_order_and_reports_each_task():
    seen = []
    with TaskRunner(workers=0) as runner:
        assert runner.map(_offset, [1, 2, 3], shared=10, on_done=lambda k, r: seen.append((k, r))) == [11, 12, 13]
        assert runner.n_workers == 0
    assert seen == [(0, 11), (1, 12), (2, 13)]


def test_runner_rejects_bad_worker_counts():
    with pytest.raises(TaskError, match=r"workers: expected an integer >= 0 or None .*got -1"):
        TaskRunner(workers=-1)


def test_design_is_byte_identical_serially_on_one_and_on_two_workers():
    problem = _problem()
    kwargs = dict(n_starts=2, n_refine=2, refine_batch=2, budget=Budget(max_evals=80, round_evals=40), seed=3)
    serial = design_layout(problem, **kwargs)
    done = []
    with TaskRunner(workers=2) as two:
        assert two.map(_square, [3, 1, 2]) == [9, 1, 4]
        assert two.n_workers == 2
        parallel = design_layout(problem, runner=two, callback=done.append, **kwargs)
    with TaskRunner(workers=1) as one:
        single = design_layout(problem, runner=one, **kwargs)
    assert serial.x.tobytes() == parallel.x.tobytes() == single.x.tobytes()
    assert [s.score for s in serial.starts] == [s.score for s in parallel.starts]
    assert len(serial.starts) == 4 and serial.n_evals == parallel.n_evals
    # the progress counts finished tasks
    assert [p.n_tasks_done for p in done if p.n_tasks_done is not None] == [1, 2, 3, 4]


def test_starts_queued_on_a_cluster_share_the_time_limit():
    problem = _problem()
    with TaskRunner(workers=1) as one:
        result = design_layout(problem, n_starts=3, budget=Budget(max_evals=10 ** 6, round_evals=40), seed=0,
                               time_limit_s=2.0, runner=one)
    # three starts queued on one worker: each stops at the run's deadline, not 2 s after it began
    assert result.elapsed_s < 5.0 and len(result.starts) == 3
    assert sum(s.elapsed_s for s in result.starts) < 4.0
