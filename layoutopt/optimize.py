"""The max-min layout design solved with nlopt, multi-start, interruptible.

Each start is an independent, pure task: :func:`run_start` takes a
:class:`~layoutopt.objective.LayoutProblem`, a starting point, a seed and a
:class:`Budget` and returns a :class:`StartResult`, so starts can be mapped over
a cluster. :func:`design_layout` runs starts from well-spread initial layouts
(:func:`initial_layouts`), keeps the best, honours a time limit, survives
Ctrl-C with the best so far, and writes / resumes checkpoints.

Two formulations of the max-min (see :mod:`layoutopt.objective`):

- ``"epigraph"`` (the default), the exact max-min::

      maximize t  s.t.  soft_k(x) >= t * w_k,  hard_k(x) >= 0,  lower <= x <= upper

- ``"softmin"``: maximize the log-sum-exp soft minimum
  ``-log(sum_k exp(-beta * soft_k / w_k)) / beta`` subject to the hard rows.
  nlopt then sees only the hard rows as constraints, so an evaluation costs
  less (about 150 against 35 evaluations per second for 48 markers on analytic
  surfaces), but a start needs about ten times more evaluations; on the
  48-marker analytic body both reached similar exact margins in 60 s and 300 s.
  The epigraph form stays the default: it is the exact problem, has no
  sharpness to tune, and wins when evaluations are dear (a mesh surface);
- ``"hybrid"``: soft-min rounds, then epigraph rounds from the best layout.

Whatever the formulation, every evaluation computes all rows and the layout
kept is the best by the exact, complete max-min objective with the hard rows
met. The nlopt algorithm must take constraints: ``LD_SLSQP`` by default (the
fastest to a good layout here); ``LD_MMA`` and ``LD_CCSAQ`` (conservative,
globally convergent, but each evaluation pays a dual solve over all rows passed
to them) and ``LN_COBYLA`` (no gradients) are available. Parameters are
rescaled to [0, 1] and t to units of 10 mm. Each start is a sequence of rounds:
a round passes nlopt only the rows within ``Budget.screen_mm`` of binding (rows
once passed stay), lets t rise by at most half that width (epigraph), and keeps
x in a trust box about the round's start point (grown after progress, halved
without; the start ends when the box is tiny).
"""
from __future__ import annotations

import json
import logging
import math
import time
import zipfile
from dataclasses import dataclass, field, replace
from pathlib import Path

import nlopt
import numpy as np

from body_models.files import atomic_output
from layoutopt.margins import LayoutStructureError, layout_margins
from layoutopt.objective import LayoutProblem, Parameterization, constraint_terms, evaluate_problem, visibility_rows

__all__ = [
    "Budget",
    "CylinderParameterization",
    "DesignCheckpoint",
    "DesignResult",
    "GroupShape",
    "Parameterization",
    "Progress",
    "StartResult",
    "design_layout",
    "initial_layouts",
    "load_checkpoint",
    "random_layout",
    "run_start",
    "save_checkpoint",
]

log = logging.getLogger(__name__)

_ALGORITHMS = {"LD_MMA": nlopt.LD_MMA, "LD_CCSAQ": nlopt.LD_CCSAQ, "LD_SLSQP": nlopt.LD_SLSQP,
               "LN_COBYLA": nlopt.LN_COBYLA}
_FORMULATIONS = {"epigraph": ("epigraph",), "softmin": ("softmin",),
                 "hybrid": ("softmin", "epigraph")}
_T_SCALE_MM = 10.0
_FEASIBLE_TOL_MM = 1e-2
#: A round is not started with less time left than this many times a start's first evaluation.
_ROUND_COST_FACTOR = 4.0
#: Most soft rows passed to nlopt in one round (48-marker suits have a few thousand in all).
_MAX_ROUND_ROWS = 20000
#: Most rows (soft and hard) of a start's first round, before the cost of an nlopt step is measured.
_FIRST_ROUND_ROWS = 600
#: Share of the time left that one nlopt step (its subproblem and an evaluation) may be predicted to take.
_STEP_TIME_SHARE = 0.2
#: Fewest rows a round passes when the clock limits them.
_MIN_ROUND_ROWS = 50
#: Share of a design's time limit the starting layouts may take (:func:`initial_layouts`).
_INITIAL_TIME_SHARE = 0.25


def _rng(rng) -> np.random.Generator:
    return rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)


# --------------------------------------------------------------------------- parameterization
@dataclass(frozen=True)
class GroupShape:
    """An analytic surface in a group frame (mm, rad).

    ``kind="cylinder"``: ``(cx + a cos u, cy + b sin u, cz + v)`` with semi-axes
    ``(a, b)`` (equal for a circular cylinder), u the angle about the z axis and
    v the height. ``kind="sphere"``: ``centre + a (cos v cos u, cos v sin u, sin v)``,
    u the azimuth and v the elevation. ``u_range`` and ``v_range`` bound the two
    parameters (for limbs: v away from the joint ends).
    """

    kind: str
    semi_axes_mm: tuple
    u_range: tuple
    v_range: tuple
    centre_mm: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        if self.kind not in ("cylinder", "sphere"):
            raise LayoutStructureError(f"kind: expected 'cylinder' or 'sphere', got {self.kind!r}")
        for name in ("u_range", "v_range"):
            lo, hi = getattr(self, name)
            if not lo < hi:
                raise LayoutStructureError(f"{name}: expected lower < upper, got {(lo, hi)}")

    @classmethod
    def limb(cls, radius_mm, length_mm, *, band=(0.15, 0.85)):
        """A limb: circular cylinder along +z from 0 to ``length_mm``, markers in ``band``."""
        return cls("cylinder", (radius_mm, radius_mm), (-math.pi, math.pi),
                   (band[0] * length_mm, band[1] * length_mm))


@dataclass(frozen=True)
class CylinderParameterization:
    """Markers on analytic cylinders and spheres, two parameters ``(u, v)`` each.

    Usable as a fallback body and in tests. Build with :meth:`from_shapes`.

    Examples
    --------
    >>> shape = GroupShape.limb(50.0, 400.0)
    >>> param = CylinderParameterization.from_shapes([shape], [0, 0, 0])
    >>> param.to_positions(np.array([0.0, 100, np.pi / 2, 200, np.pi, 300])).round(6)
    array([[ 50.,   0., 100.],
           [  0.,  50., 200.],
           [-50.,   0., 300.]])
    """

    n_params: int
    bounds: tuple
    param_index: np.ndarray
    sphere: np.ndarray
    semi_axes_mm: np.ndarray
    centre_mm: np.ndarray

    @classmethod
    def from_shapes(cls, shapes, marker_group) -> "CylinderParameterization":
        """One :class:`GroupShape` per group; ``marker_group (M,)`` picks each marker's."""
        marker_group = np.asarray(marker_group, dtype=np.int64)
        if marker_group.size and (marker_group.min() < 0 or marker_group.max() >= len(shapes)):
            raise LayoutStructureError(
                f"marker_group: expected indices in [0, {len(shapes)}), got {marker_group.tolist()}")
        per = [shapes[g] for g in marker_group]
        lower = np.array([[s.u_range[0], s.v_range[0]] for s in per]).ravel()
        upper = np.array([[s.u_range[1], s.v_range[1]] for s in per]).ravel()
        return cls(n_params=2 * len(per), bounds=(lower, upper),
                   param_index=np.arange(2 * len(per)).reshape(-1, 2),
                   sphere=np.array([s.kind == "sphere" for s in per]),
                   semi_axes_mm=np.array([s.semi_axes_mm for s in per], dtype=float).reshape(-1, 2),
                   centre_mm=np.array([s.centre_mm for s in per], dtype=float).reshape(-1, 3))

    def _uv(self, x):
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n_params,):
            raise LayoutStructureError(f"x: expected shape ({self.n_params},), got {x.shape}")
        return x[0::2], x[1::2]

    def to_positions(self, x) -> np.ndarray:
        """Positions ``(M, 3)`` mm in the group frames."""
        u, v = self._uv(x)
        a, b = self.semi_axes_mm.T
        cyl = np.stack([a * np.cos(u), b * np.sin(u), v], axis=1)
        sph = a[:, None] * np.stack([np.cos(v) * np.cos(u), np.cos(v) * np.sin(u), np.sin(v)], axis=1)
        return self.centre_mm + np.where(self.sphere[:, None], sph, cyl)

    def jacobian(self, x) -> np.ndarray:
        """``(M, 3, 2)``: d position / d (u, v), mm / rad or mm / mm."""
        u, v = self._uv(x)
        a, b = self.semi_axes_mm.T
        zero, one = np.zeros_like(u), np.ones_like(u)
        cyl = np.stack([np.stack([-a * np.sin(u), zero], 1), np.stack([b * np.cos(u), zero], 1),
                        np.stack([zero, one], 1)], axis=1)
        sph = a[:, None, None] * np.stack([
            np.stack([-np.cos(v) * np.sin(u), -np.sin(v) * np.cos(u)], 1),
            np.stack([np.cos(v) * np.cos(u), -np.sin(v) * np.sin(u)], 1),
            np.stack([zero, np.cos(v)], 1)], axis=1)
        return np.where(self.sphere[:, None, None], sph, cyl)


# --------------------------------------------------------------------------- starts
def _hard_conflicts(problem: LayoutProblem, x) -> np.ndarray:
    """Markers that break a hard constraint (one per violating row, the later marker)."""
    terms = constraint_terms(problem.parameterization.to_positions(x), problem.structure,
                             problem.settings, soft=False)
    bad = ~terms.soft & (terms.values < 0)
    first = terms.markers[bad][:, :3]
    return np.unique(first.max(axis=1)) if first.size else np.zeros(0, np.int64)


def random_layout(problem: LayoutProblem, rng=None, *, repairs=100, deadline=None) -> np.ndarray:
    """A random ``x`` in bounds, re-drawing markers that break spacing, altitude or visibility.

    A parameterization with a ``random_params(rng)`` method (allowed regions)
    draws its markers, and redraws, only where they are allowed. ``deadline``
    (a ``time.perf_counter()`` value): no repair starts after it.
    """
    rng = _rng(rng)
    param = problem.parameterization
    lower, upper = (np.asarray(b, float) for b in param.bounds)
    draw = getattr(param, "random_params", None)
    x = draw(rng) if draw is not None else rng.uniform(lower, upper)
    index = np.asarray(param.param_index)
    for _ in range(repairs):
        if deadline is not None and time.perf_counter() > deadline:
            break
        bad = _hard_conflicts(problem, x)
        if getattr(problem, "visibility", None) is not None:   # and markers where the cameras do not look

            bad = np.union1d(bad, np.flatnonzero(visibility_rows(problem, x, with_jacobian=False)[0] < 0))
        if not bad.size:
            break
        cols = index[bad].ravel()
        x[cols] = draw(rng)[cols] if draw is not None else rng.uniform(lower[cols], upper[cols])
    return x


def initial_layouts(problem: LayoutProblem, n_starts, *, rng=None, pool_factor=4, deadline=None,
                    timings: dict | None = None) -> np.ndarray:
    """Well-spread starting layouts ``(n_starts, n_params)``.

    Draws ``pool_factor * n_starts`` random layouts (spacing repaired), keeps the
    better half by the exact objective and picks ``n_starts`` of them by
    farthest-point sampling in the bound-normalised parameter space, starting
    from the best. ``deadline`` (a ``time.perf_counter()`` value): past it, no
    repair, further draw or evaluation (but the first) starts and the layouts not yet scored
    rank last (large suits, whose every evaluation is slow, keep the time
    limit; a run that meets no deadline gives the same layouts as without one).
    ``timings`` (a dict, optional) receives ``eval_s``, the quickest evaluation
    (without Jacobian) it timed, s, and ``first``, the (score, violation_mm) of
    the first layout returned. The first layout drawn is always scored.
    """
    rng = _rng(rng)
    if n_starts < 1:
        raise ValueError(f"n_starts: expected >= 1, got {n_starts}")
    late = (lambda: False) if deadline is None else (lambda: time.perf_counter() > deadline)
    pool = []
    for _ in range(max(pool_factor, 1) * n_starts):
        if len(pool) >= n_starts and late():
            break
        pool.append(random_layout(problem, rng, deadline=deadline))
    pool = np.array(pool)
    scores, exact = [], []
    for x in pool:
        if late() and scores:   # the first is scored: it times an evaluation (and may be the result)
            scores.append(-math.inf)
            exact.append(None)
            continue
        t = time.perf_counter()
        v = evaluate_problem(problem, x, with_jacobian=False)
        if timings is not None:
            # the quickest: the first call may also load compiled code
            timings["eval_s"] = min(timings.get("eval_s", math.inf), time.perf_counter() - t)
        scores.append(v.score - 10.0 * v.violation_mm)
        exact.append((float(v.score), float(v.violation_mm)))
    order = np.argsort(scores, kind="stable")[::-1][:max(n_starts, len(pool) // 2)]
    pool = pool[order]
    if timings is not None and exact[order[0]] is not None:
        timings["first"] = exact[order[0]]   # (score, violation_mm) of the first layout returned
    lower, upper = (np.asarray(b, float) for b in problem.parameterization.bounds)
    unit = (pool - lower) / (upper - lower)
    chosen = [0]
    gap = np.linalg.norm(unit - unit[0], axis=1)
    while len(chosen) < n_starts:
        k = int(np.argmax(gap))
        chosen.append(k)
        gap = np.minimum(gap, np.linalg.norm(unit - unit[k], axis=1))
    return pool[chosen]


# --------------------------------------------------------------------------- one start
#: Objective evaluations per start of a design (each start is one nlopt run in rounds).
DEFAULT_EVALS_PER_START = 1500

#: Independent starts of a design (``layoutopt design --starts``).
DEFAULT_N_STARTS = 4

#: Objective evaluations of a whole design run: it ends by this budget well inside the time limit.
DEFAULT_TOTAL_EVALS = 6000


@dataclass(frozen=True)
class Budget:
    """Work allowed to one start.

    ``max_evals`` objective evaluations (deterministic), ``time_limit_s`` wall
    clock (a safety net: a run cut by the clock is not reproducible),
    ``round_evals`` evaluations per round, ``screen_mm`` how far above the
    current margin a row may be and still be passed to nlopt, ``trust_radius``
    the initial half-width of each round's box in bound-normalised parameters
    (halved after a round without progress, grown after one with; the start
    ends when it falls below ``min_trust_radius``).
    """

    max_evals: int = DEFAULT_EVALS_PER_START
    time_limit_s: float | None = None
    round_evals: int = 250
    screen_mm: float = 20.0
    trust_radius: float = 0.1
    min_trust_radius: float = 1e-3


@dataclass(frozen=True)
class Progress:
    """Passed to the callback after each evaluation (and, with ``n_tasks_done`` set, after each start)."""

    start_index: int
    n_evals: int
    best_margin_mm: float
    current_margin_mm: float
    elapsed_s: float
    n_tasks_done: int | None = None


@dataclass(frozen=True)
class StartResult:
    """Outcome of one start: the best feasible layout met (or the least infeasible)."""

    x: np.ndarray
    x0: np.ndarray
    score: float
    start_score: float
    violation_mm: float
    n_evals: int
    elapsed_s: float
    seed: int
    interrupted: bool
    stopped_by: str
    history: np.ndarray = field(repr=False)


class _Tracker:
    """Evaluation cache and best-so-far bookkeeping shared by nlopt callbacks."""

    def __init__(self, problem, lower, upper, budget, callback, start_index, max_evals):
        self.problem, self.lower, self.upper = problem, lower, upper
        self.span = upper - lower
        self.budget, self.callback, self.start_index = budget, callback, start_index
        self.max_evals = max_evals
        self.t0 = time.perf_counter()
        self.n_evals = 0
        self.key, self.values, self.with_jacobian = None, None, False
        self.best = (-math.inf, math.inf, None)   # (score, violation, x)
        self.history = []
        self.soft_mask = self.hard_mask = self.soft_rows = self.hard_rows = None
        self.radius = budget.trust_radius
        # cost of one nlopt step: seconds per (rows passed)**2 (SLSQP's subproblem, dense in the rows,
        # is solved in C between two evaluations, where no clock is looked at), the largest seen
        self.step_cost, self.round_rows, self.last_eval_t = None, 0, None
        self.time_cut = False   # a round passed fewer rows than the screen asked for, for the clock

    def rank(self, score, violation):
        return (0, score) if violation <= _FEASIBLE_TOL_MM else (-1, -violation)

    def evaluate(self, y, *, with_jacobian=True):
        key = y.tobytes()
        if key == self.key and with_jacobian and not self.with_jacobian:
            # the same point, its Jacobian now asked for (the rows of the round): not a new evaluation
            x = self.values[0]
            self.values = (x, evaluate_problem(self.problem, x, soft_rows=self.soft_rows,
                                               hard_rows=self.hard_rows))
            self.with_jacobian = True
        if key != self.key:
            x = self.lower + np.clip(y, 0, 1) * self.span
            # a start's first point needs its values only: the Jacobian of every row of a large suit
            # (millions of triangle pairs) is gigabytes
            values = evaluate_problem(self.problem, x, soft_rows=self.soft_rows,
                                      hard_rows=self.hard_rows, with_jacobian=with_jacobian)
            self.key, self.values, self.with_jacobian = key, (x, values), with_jacobian
            self.n_evals += 1
            now = time.perf_counter()
            if self.last_eval_t is not None and self.round_rows:
                cost = (now - self.last_eval_t) / self.round_rows ** 2
                self.step_cost = cost if self.step_cost is None else max(self.step_cost, cost)
            self.last_eval_t = now
            if self.rank(values.score, values.violation_mm) > self.rank(*self.best[:2]):
                self.best = (values.score, values.violation_mm, x.copy())
            self.history.append(self.best[0] if self.best[1] <= _FEASIBLE_TOL_MM else math.nan)
            if self.callback is not None:
                self.callback(Progress(self.start_index, self.n_evals, self.best[0], values.score,
                                       time.perf_counter() - self.t0))
        return self.values

    def elapsed(self):
        return time.perf_counter() - self.t0

    def row_limit(self, time_left):
        """Most rows (soft and hard) the next round may pass so that one nlopt step fits the clock."""
        if time_left is None:
            return math.inf
        if self.step_cost is None:
            return _FIRST_ROUND_ROWS
        return max(int(math.sqrt(_STEP_TIME_SHARE * time_left / self.step_cost)), _MIN_ROUND_ROWS)


def _round(tracker: _Tracker, x_start, algorithm, formulation, max_evals, time_left, softmin_beta):
    """One nlopt run on the rows near binding at ``x_start`` (and those kept from earlier rounds).

    Returns whether the set of rows grew.
    """
    problem, budget = tracker.problem, tracker.budget
    values = evaluate_problem(problem, x_start, with_jacobian=False)
    ratio = values.soft_values / values.soft_weights
    t_start = max(0.0, float(ratio.min()))
    soft_mask = ratio <= t_start + budget.screen_mm
    hard_mask = values.hard_values <= budget.screen_mm
    grew = True
    if tracker.soft_mask is not None:
        grew = bool(np.any(soft_mask & ~tracker.soft_mask) or np.any(hard_mask & ~tracker.hard_mask))
        soft_mask |= tracker.soft_mask
        hard_mask |= tracker.hard_mask
    if soft_mask.sum() > _MAX_ROUND_ROWS:
        # a large suit has millions of rows near binding at a random start: one SLSQP step on all of
        # them takes minutes (no clock is looked at inside it); the closest rows bind first
        keep = np.flatnonzero(soft_mask)
        keep = keep[np.argsort(ratio[keep], kind="stable")[:_MAX_ROUND_ROWS]]
        soft_mask = np.zeros_like(soft_mask)
        soft_mask[keep] = True
    limit = tracker.row_limit(time_left)
    if soft_mask.sum() + hard_mask.sum() > limit:
        # SLSQP's step costs about the square of the rows passed and cannot be stopped inside: with
        # the clock running, pass the rows closest to binding that fit (hard ones up to half)
        hard = np.flatnonzero(hard_mask)
        if hard.size > limit // 2:
            hard = hard[np.argsort(values.hard_values[hard], kind="stable")[:limit // 2]]
            hard_mask = np.zeros_like(hard_mask)
            hard_mask[hard] = True
        keep = np.flatnonzero(soft_mask)
        keep = keep[np.argsort(ratio[keep], kind="stable")[:max(limit - hard.size, 1)]]
        soft_mask = np.zeros_like(soft_mask)
        soft_mask[keep] = True
        tracker.time_cut = True
    tracker.soft_mask, tracker.hard_mask = soft_mask, hard_mask
    soft_rows, hard_rows = np.flatnonzero(soft_mask), np.flatnonzero(hard_mask)
    tracker.round_rows, tracker.last_eval_t = len(soft_rows) + len(hard_rows), None
    tracker.soft_rows, tracker.hard_rows, tracker.key = soft_rows, hard_rows, None
    n = problem.parameterization.n_params
    y0 = np.clip((x_start - tracker.lower) / tracker.span, 0, 1)
    y_lo, y_hi = np.maximum(y0 - tracker.radius, 0.0), np.minimum(y0 + tracker.radius, 1.0)
    span = tracker.span

    if formulation == "epigraph":
        opt = nlopt.opt(_ALGORITHMS[algorithm], n + 1)
        # t may rise by half the screening width per round, so rows left out stay slack
        z0 = np.append(y0, t_start / _T_SCALE_MM)
        opt.set_lower_bounds(np.append(y_lo, 0.0))
        opt.set_upper_bounds(np.append(y_hi, (t_start + budget.screen_mm / 2) / _T_SCALE_MM))

        def objective(z, grad):
            if grad.size:
                grad[:] = 0.0
                grad[-1] = -1.0
            return -float(z[-1])

        def constraints(result, z, grad):
            _, v = tracker.evaluate(z[:-1])
            w = v.soft_weights[soft_rows]
            t_mm = z[-1] * _T_SCALE_MM
            result[:len(soft_rows)] = (t_mm * w - v.soft_values[soft_rows]) / _T_SCALE_MM
            result[len(soft_rows):] = -v.hard_values[hard_rows] / _T_SCALE_MM
            if grad.size:
                grad[:len(soft_rows), :n] = -v.soft_jac * span / _T_SCALE_MM
                grad[:len(soft_rows), n] = w
                grad[len(soft_rows):, :n] = -v.hard_jac * span / _T_SCALE_MM
                grad[len(soft_rows):, n] = 0.0

        opt.set_min_objective(objective)
        m = len(soft_rows) + len(hard_rows)
        opt.add_inequality_mconstraint(constraints, np.full(m, 1e-6))
        opt.set_xtol_rel(1e-7)
    elif formulation == "softmin":
        opt = nlopt.opt(_ALGORITHMS[algorithm], n)
        z0 = y0
        opt.set_lower_bounds(y_lo)
        opt.set_upper_bounds(y_hi)

        def objective(z, grad):
            _, v = tracker.evaluate(z)
            r = v.soft_values[soft_rows] / v.soft_weights[soft_rows]
            low = r.min()
            e = np.exp(-softmin_beta * (r - low))
            value = low - np.log(e.sum()) / softmin_beta
            if grad.size:
                coef = e / e.sum() / v.soft_weights[soft_rows]
                grad[:] = -(coef @ v.soft_jac) * span / _T_SCALE_MM
            return -value / _T_SCALE_MM

        def constraints(result, z, grad):
            _, v = tracker.evaluate(z)
            result[:] = -v.hard_values[hard_rows] / _T_SCALE_MM
            if grad.size:
                grad[:] = -v.hard_jac * span / _T_SCALE_MM

        opt.set_min_objective(objective)
        if hard_rows.size:
            opt.add_inequality_mconstraint(constraints, np.full(len(hard_rows), 1e-6))
        opt.set_xtol_rel(1e-7)
    else:  # pragma: no cover - checked in run_start
        raise ValueError(f"formulation: expected 'epigraph' or 'softmin', got {formulation!r}")
    if algorithm in ("LD_MMA", "LD_CCSAQ"):
        # nlopt's default dual solve is very tight; with hundreds of rows it dominates the run
        opt.set_param("dual_ftol_rel", 1e-6)
        opt.set_param("dual_maxeval", 200)
    opt.set_maxeval(int(max_evals))
    if time_left is not None:
        # nlopt looks at its clock after each evaluation: the step begun last must end by the limit
        step_s = 0.0 if tracker.step_cost is None else tracker.step_cost * tracker.round_rows ** 2
        opt.set_maxtime(max(time_left - step_s, 1e-3))
    try:
        opt.optimize(z0)
    except (nlopt.RoundoffLimited, nlopt.runtime_error, RuntimeError) as exc:
        # nlopt gives up on a round (roundoff, bad step): the best point met is kept anyway
        log.debug("nlopt round stopped: %r", exc)
    return grew


def run_start(problem: LayoutProblem, x0, seed, budget: Budget = Budget(), *,
              algorithm="LD_SLSQP", formulation="epigraph", softmin_beta=0.5,
              callback=None, start_index=0) -> StartResult:
    """Optimize from ``x0`` within ``budget``: a pure, independent task.

    Parameters
    ----------
    problem : LayoutProblem
    x0 : (n_params,) float
        Starting parameters (clipped to the bounds).
    seed : int
        Seeds nlopt (``nlopt.srand``); the same seed and budget give the same result.
    budget : Budget
    algorithm : {"LD_MMA", "LD_CCSAQ", "LD_SLSQP", "LN_COBYLA"}
    formulation : {"epigraph", "softmin", "hybrid"}
        "hybrid" runs soft-min rounds until they stall, then epigraph rounds
        from the best layout met.
    softmin_beta : float, 1/mm
        Sharpness of the soft minimum (``formulation="softmin"``).
    callback : callable, optional
        Called with a :class:`Progress` after each evaluation; raising
        ``KeyboardInterrupt`` from it (or Ctrl-C) stops the start, keeping the best.
    start_index : int
        Reported in :class:`Progress`.

    Returns
    -------
    StartResult
        ``score`` is the exact objective (mm at the reference spread) of the best
        feasible layout met; ``stopped_by`` is "budget", "time", "converged" or
        "interrupt".
    """
    if algorithm not in _ALGORITHMS:
        raise ValueError(f"algorithm: expected one of {sorted(_ALGORITHMS)}, got {algorithm!r}")
    if formulation not in _FORMULATIONS:
        raise ValueError(f"formulation: expected one of {list(_FORMULATIONS)}, got {formulation!r}")
    phases = list(_FORMULATIONS[formulation])
    param = problem.parameterization
    lower, upper = (np.asarray(b, float) for b in param.bounds)
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (param.n_params,):
        raise LayoutStructureError(f"x0: expected shape ({param.n_params},), got {x0.shape}")
    x0 = np.clip(x0, lower, upper)
    nlopt.srand(int(seed))
    tracker = _Tracker(problem, lower, upper, budget, callback, start_index, budget.max_evals)
    start = tracker.evaluate((x0 - lower) / (upper - lower), with_jacobian=False)[1]
    # a round is a few evaluations, each with its Jacobian, and nlopt looks at the clock only between
    # them: none starts with less time left than a few times the first evaluation took (large suits)
    round_s = _ROUND_COST_FACTOR * tracker.elapsed()
    interrupted, stopped_by = False, "budget"
    x_round = x0
    try:
        while tracker.n_evals < budget.max_evals:
            time_left = None
            if budget.time_limit_s is not None:
                time_left = budget.time_limit_s - tracker.elapsed()
                if time_left <= round_s or (tracker.step_cost is not None and
                                            tracker.step_cost * _MIN_ROUND_ROWS ** 2 > time_left):
                    stopped_by = "time"
                    break
            before = tracker.best[:2]
            grew = _round(tracker, x_round, algorithm, phases[0],
                          min(budget.round_evals, budget.max_evals - tracker.n_evals), time_left,
                          softmin_beta)
            improved = tracker.rank(*tracker.best[:2]) > tracker.rank(before[0] + 1e-3, before[1])
            if improved:
                tracker.radius = min(2 * tracker.radius, 0.5)
            elif not grew:
                tracker.radius /= 2
            if tracker.radius < budget.min_trust_radius:
                if len(phases) == 1:
                    stopped_by = "converged"
                    break
                phases.pop(0)           # hybrid: polish the soft-min layout in epigraph form
                tracker.radius = budget.trust_radius
            x_round = tracker.best[2] if tracker.best[1] <= _FEASIBLE_TOL_MM else tracker.values[0]
    except KeyboardInterrupt:
        interrupted, stopped_by = True, "interrupt"
    if tracker.time_cut and stopped_by in ("budget", "converged"):
        stopped_by = "time"     # rows were left out for the clock: not the run the budget alone gives
    score, violation, x = tracker.best
    return StartResult(x=x, x0=x0, score=float(score), start_score=float(start.score),
                       violation_mm=float(violation), n_evals=tracker.n_evals,
                       elapsed_s=tracker.elapsed(), seed=int(seed), interrupted=interrupted,
                       stopped_by=stopped_by, history=np.array(tracker.history))


# --------------------------------------------------------------------------- multi-start
@dataclass(frozen=True)
class _StartTask:
    """One start of a wave, as sent to a worker."""

    x0: np.ndarray
    seed: int
    budget: Budget
    algorithm: str
    formulation: str
    start_index: int
    deadline: float | None = None
    eval_s: float | None = None


#: A start is not run with less time left than this many evaluations (its first, then a round's worth:
#: :data:`_ROUND_COST_FACTOR`): it would evaluate its starting layout and stop, past the limit.
_START_COST_EVALS = 1.0 + _ROUND_COST_FACTOR
#: With time left for fewer evaluations than this, a wave runs in this process, not on the workers.
_SERIAL_BELOW_EVALS = 20.0


def _too_late(time_left, eval_s) -> bool:
    """Whether a start with ``time_left`` s would only overrun (its evaluations take ``eval_s`` s)."""
    return time_left is not None and eval_s is not None and time_left < _START_COST_EVALS * eval_s


def _skipped_start(x0, seed, start_index) -> StartResult:
    """The result of a start not run for the clock: no layout met, stopped by 'time'."""
    x0 = np.asarray(x0, dtype=float)
    return StartResult(x=x0, x0=x0, score=-math.inf, start_score=-math.inf, violation_mm=math.inf, n_evals=0,
                       elapsed_s=0.0, seed=int(seed), interrupted=False, stopped_by="time", history=np.zeros(0))


def _run_start_task(problem: LayoutProblem, task: _StartTask) -> StartResult:
    """:func:`run_start` of one :class:`_StartTask` (a module-level function, so it pickles).

    ``deadline`` is a wall-clock time (``time.time()``): a task queued behind others gets what is
    left of the run's time limit when it starts, not the whole of it; with less than
    :data:`_START_COST_EVALS` evaluations (``eval_s`` each) left it does not run.
    """
    budget = task.budget
    if task.deadline is not None:
        left = task.deadline - time.time()
        if _too_late(left, task.eval_s):
            return _skipped_start(task.x0, task.seed, task.start_index)
        budget = replace(budget, time_limit_s=max(min(budget.time_limit_s or math.inf, left), 1e-3))
    return run_start(problem, task.x0, task.seed, budget, algorithm=task.algorithm,
                     formulation=task.formulation, start_index=task.start_index)


@dataclass(frozen=True)
class DesignCheckpoint:
    """State to resume a design: the starts, how far it got and the best so far.

    ``starts (S, n_params)``, ``next_start`` (index of the first start not
    finished), ``best_x (n_params,)`` (NaN before any start finished),
    ``best_score`` mm, ``seed``, ``rng_state`` (the numpy bit generator state as
    JSON, before the next start's refinement step), ``start_scores (next_start,)``,
    and the refinement settings ``n_refine`` (starts after ``starts``) and ``perturb``.
    """

    seed: int
    starts: np.ndarray
    next_start: int
    best_x: np.ndarray
    best_score: float
    best_violation_mm: float
    rng_state: str
    start_scores: np.ndarray
    n_refine: int = 0
    perturb: float = 0.05


def save_checkpoint(checkpoint: DesignCheckpoint, path) -> None:
    """Write ``checkpoint`` to ``path`` (npz), atomically (a temporary file, checked, then a rename)."""
    path = Path(path)
    with atomic_output(path, option="checkpoint") as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, seed=checkpoint.seed, starts=checkpoint.starts, next_start=checkpoint.next_start,
                     best_x=checkpoint.best_x, best_score=checkpoint.best_score,
                     best_violation_mm=checkpoint.best_violation_mm,
                     rng_state=np.array(checkpoint.rng_state), start_scores=checkpoint.start_scores,
                     n_refine=checkpoint.n_refine, perturb=checkpoint.perturb)


def load_checkpoint(path) -> DesignCheckpoint:
    """Read a checkpoint written by :func:`save_checkpoint`."""
    try:
        with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as data:
            return DesignCheckpoint(
                seed=int(data["seed"]), starts=data["starts"], next_start=int(data["next_start"]),
                best_x=data["best_x"], best_score=float(data["best_score"]),
                best_violation_mm=float(data["best_violation_mm"]),
                rng_state=str(data["rng_state"]), start_scores=data["start_scores"],
                n_refine=int(data["n_refine"]), perturb=float(data["perturb"]))
    except (OSError, KeyError, ValueError, TypeError, EOFError, zipfile.BadZipFile) as exc:
        raise LayoutStructureError(f"{path}: expected a design checkpoint (npz), got "
                                   f"{type(exc).__name__}: {exc} (a truncated or foreign file?)") from None


@dataclass(frozen=True)
class DesignResult:
    """Best layout of a multi-start design and how the run went."""

    x: np.ndarray
    positions: np.ndarray
    margins: object
    score: float
    violation_mm: float
    starts: tuple
    n_evals: int
    elapsed_s: float
    interrupted: bool
    stopped_by: str
    checkpoint: DesignCheckpoint


def design_layout(problem: LayoutProblem, *, n_starts=DEFAULT_N_STARTS, n_refine=0, perturb=0.05,
                  budget: Budget = Budget(), max_total_evals=None, seed=0, time_limit_s=None,
                  algorithm="LD_SLSQP",
                  formulation="epigraph", callback=None, checkpoint_path=None,
                  resume=None, runner=None, refine_batch=1) -> DesignResult:
    """Multi-start design: the best of independent :func:`run_start` runs.

    First ``n_starts`` starts from well-spread layouts (:func:`initial_layouts`),
    then ``n_refine`` starts from the best layout so far with every parameter
    moved by a normal step of ``perturb`` times its range (an iterated local
    search; the steps come from the seeded generator, whose state is in the
    checkpoint).

    Parameters
    ----------
    problem : LayoutProblem
    n_starts, n_refine : int
    perturb : float
        Refinement step, as a fraction of each parameter's range.
    budget : Budget
        Per start.
    max_total_evals : int, optional
        Evaluations for the whole run (counted from the resumed point on a
        resume): the last start gets what is left. A run that ends here is
        reproducible, unlike one cut by ``time_limit_s``; pick it from the
        machine's evaluations per second to finish inside the time limit.
    seed : int
        Seeds the starting layouts, the refinement steps and each start (start k
        uses ``seed * 1000 + k``). Reproducible when the run ends by its budget,
        not by the clock.
    time_limit_s : float, optional
        For the whole run; the running start is cut when it is reached.
    algorithm, formulation : str
        See :func:`run_start`.
    callback : callable, optional
        Receives :class:`Progress`, with ``best_margin_mm`` the best over all starts so far.
    checkpoint_path : path, optional
        Written after each start and at the end (also on interruption).
    resume : DesignCheckpoint or path, optional
        Continue a previous run from its checkpoint (its seed, starts, ``n_refine``,
        ``perturb`` and generator state are used; the interrupted start is rerun,
        so a resumed run ends as the uninterrupted one would).
    runner : layoutopt.tasks.TaskRunner, optional
        Runs the starts of a wave as independent tasks (default: one after the
        other in this process, with ``callback`` after each evaluation; on a
        cluster ``callback`` is called as each start finishes).
    refine_batch : int
        Refinement starts per wave. The starts run as one wave, then waves of
        ``refine_batch`` refinements, each perturbed from the best layout of the
        waves before: the layout depends on ``refine_batch`` but not on the
        number of workers, so the same seed gives the same layout serially, on
        1 worker or on 2.

    Returns
    -------
    DesignResult
        ``stopped_by`` is "budget", "time" or "interrupt".
    """
    t0 = time.perf_counter()
    n_params = problem.parameterization.n_params
    timings: dict = {}   # eval_s: how long an evaluation took (the starts are not run without time for a round)
    if resume is not None:
        ck = resume if isinstance(resume, DesignCheckpoint) else load_checkpoint(resume)
        if ck.starts.shape[1:] != (n_params,):
            raise LayoutStructureError(
                f"resume: expected starts with {n_params} parameters, got shape {ck.starts.shape}")
        seed, starts, n_refine, perturb = ck.seed, ck.starts, ck.n_refine, ck.perturb
        done = (ck.best_score, ck.best_violation_mm, ck.best_x)
        scores, first = list(ck.start_scores), ck.next_start
        rng = np.random.default_rng()
        rng.bit_generator.state = json.loads(ck.rng_state)
    else:
        rng = np.random.default_rng(seed)
        # the starting layouts may take a share of the time limit (a large suit's evaluations are slow)
        starts = initial_layouts(problem, n_starts, rng=rng, deadline=None if time_limit_s is None else
                                 t0 + _INITIAL_TIME_SHARE * float(time_limit_s), timings=timings)
        done, scores, first = (-math.inf, math.inf, np.full(n_params, np.nan)), [], 0
    best = done   # best of all starts, the interrupted one included; done: of finished starts
    lower, upper = (np.asarray(b, float) for b in problem.parameterization.bounds)
    results, interrupted, stopped_by, n_evals = [], False, "budget", 0
    rng_state = json.dumps(rng.bit_generator.state)

    def checkpoint(next_start):
        return DesignCheckpoint(seed=int(seed), starts=starts, next_start=next_start,
                                best_x=np.asarray(done[2], float), best_score=float(done[0]),
                                best_violation_mm=float(done[1]), rng_state=rng_state,
                                start_scores=np.array(scores, dtype=float),
                                n_refine=int(n_refine), perturb=float(perturb))

    def rank(score, violation):
        return (0, score) if violation <= _FEASIBLE_TOL_MM else (-1, -violation)

    def progress(p):
        if callback is not None:
            shown = max(best[0], p.best_margin_mm) if best[1] <= _FEASIBLE_TOL_MM else p.best_margin_mm
            callback(replace(p, best_margin_mm=shown, elapsed_s=time.perf_counter() - t0))

    n_tasks = len(starts) + n_refine
    k = first
    tasks_done = [0]
    try:
        while k < n_tasks:
            # one wave: the starts not yet run, or ``refine_batch`` refinements of the best so far;
            # each task's budget and start point are fixed before the wave runs, so the wave gives the
            # same results serially and on any number of workers
            wave_end = len(starts) if k < len(starts) else min(n_tasks, k + max(int(refine_batch), 1))
            if time_limit_s is not None:
                left = time_limit_s - (time.perf_counter() - t0)
                if left <= 0 or _too_late(left, timings.get("eval_s")):
                    stopped_by = "time"
                    break
            tasks = []
            left_evals = None if max_total_evals is None else int(max_total_evals) - n_evals
            for j in range(k, wave_end):
                start_budget = budget
                if left_evals is not None:
                    if left_evals <= 0:
                        break
                    start_budget = replace(budget, max_evals=min(budget.max_evals, left_evals))
                    left_evals -= start_budget.max_evals
                if time_limit_s is not None:
                    start_budget = replace(start_budget,
                                           time_limit_s=min(left, budget.time_limit_s or math.inf))
                if j < len(starts):
                    x0 = starts[j]
                else:
                    base = done[2] if np.all(np.isfinite(done[2])) else starts[0]
                    x0 = np.clip(base + rng.normal(size=n_params) * perturb * (upper - lower), lower, upper)
                deadline = None if time_limit_s is None else time.time() + left
                tasks.append(_StartTask(x0=x0, seed=seed * 1000 + j, budget=start_budget,
                                        algorithm=algorithm, formulation=formulation, start_index=j,
                                        deadline=deadline, eval_s=timings.get("eval_s")))
            if not tasks:
                break

            stop_requested = False
            # with time for only a few evaluations, the workers' start-up (the problem sent to each, their
            # first evaluation cold) would take it all: the wave runs here, the first start gets the time
            short = (time_limit_s is not None and timings.get("eval_s") is not None
                     and left < _SERIAL_BELOW_EVALS * timings["eval_s"])
            if runner is None or runner.client is None or short:
                wave = []
                for task in tasks:
                    task_budget = task.budget
                    if time_limit_s is not None:   # one after the other: each gets what is left
                        left = time_limit_s - (time.perf_counter() - t0)
                        if left <= 0 or _too_late(left, task.eval_s):
                            stopped_by = "time"
                            break
                        task_budget = replace(task_budget, time_limit_s=min(left, task_budget.time_limit_s))
                    wave.append(run_start(problem, task.x0, task.seed, task_budget, algorithm=algorithm,
                                          formulation=formulation, callback=progress,
                                          start_index=task.start_index))
                    tasks_done[0] += 1
                    if wave[-1].interrupted:
                        break
                    if wave[-1].stopped_by == "time":
                        # it had all the time left and judged it too short for a round: so would the next
                        stopped_by = "time"
                        break
                    try:
                        progress(Progress(task.start_index, wave[-1].n_evals, wave[-1].score,
                                          wave[-1].score, 0.0, n_tasks_done=tasks_done[0]))
                    except KeyboardInterrupt:      # the start is finished: keep it, stop after it
                        stop_requested = True
                        break
            else:
                def finished(index, result):
                    tasks_done[0] += 1
                    progress(Progress(tasks[index].start_index, result.n_evals, result.score,
                                      result.score, 0.0, n_tasks_done=tasks_done[0]))

                wave = runner.map(_run_start_task, tasks, shared=problem, on_done=finished)
            initial = k < len(starts)
            for result in wave:       # in start order: the same best whatever order tasks finished in
                results.append(result)
                n_evals += result.n_evals
                if rank(result.score, result.violation_mm) > rank(*best[:2]):
                    best = (result.score, result.violation_mm, result.x)
                if result.interrupted:
                    interrupted, stopped_by = True, "interrupt"
                    break
                scores.append(result.score)
                if result.stopped_by == "time":
                    stopped_by = "time"
                if initial:           # the starts do not depend on each other: resume after any of them
                    done = best
                    k += 1
                    if checkpoint_path is not None and stopped_by != "time":
                        save_checkpoint(checkpoint(k), checkpoint_path)
            complete = len(wave) == len(tasks)
            if interrupted or stop_requested or (not initial and not complete):
                if not initial:       # a refinement wave is rerun whole: its steps came from rng_state
                    del scores[len(scores) - len([r for r in wave if not r.interrupted]):]
                if stop_requested:
                    interrupted, stopped_by = True, "interrupt"
                break
            if not initial:
                done = best
                rng_state = json.dumps(rng.bit_generator.state)
                k += len(wave)
            if stopped_by == "time":
                break
            if checkpoint_path is not None and not initial:
                save_checkpoint(checkpoint(k), checkpoint_path)
    except KeyboardInterrupt:    # between starts (a start catches its own)
        interrupted, stopped_by = True, "interrupt"
    final = checkpoint(k)
    if checkpoint_path is not None:
        save_checkpoint(final, checkpoint_path)
    x = np.asarray(best[2], float)
    if not np.all(np.isfinite(x)):
        # no start ran (time limit spent on the starting layouts): the best starting layout
        x = starts[0]
        if "first" in timings and resume is None:   # scored by initial_layouts: not again
            best = (*timings["first"], x)
        else:
            v = evaluate_problem(problem, x, with_jacobian=False)
            best = (v.score, v.violation_mm, x)
    positions = problem.parameterization.to_positions(x)
    margins = layout_margins(positions, problem.structure,
                             tolerance_aware=problem.settings.tolerance_aware)
    return DesignResult(x=x, positions=positions, margins=margins, score=float(best[0]),
                        violation_mm=float(best[1]), starts=tuple(results), n_evals=n_evals,
                        elapsed_s=time.perf_counter() - t0, interrupted=interrupted,
                        stopped_by=stopped_by, checkpoint=final)
