"""A layout designed on a body: the problem, the multi-start run and the layout file.

This is the glue between the stages: :mod:`layoutopt.surface` (where a marker
may sit on its group's skin), :mod:`layoutopt.regions` (which part of it is
allowed), :mod:`layoutopt.objective` (the asymmetry margins),
:mod:`layoutopt.optimize` (nlopt, multi-start) and :mod:`layoutopt.layout_file`
(the YAML for suit-making).

Examples
--------
>>> split_marker_count(48)["thigh_l"], sum(split_marker_count(48).values())
(5, 48)
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from body_models.skeleton import forward_kinematics
from body_models.yamlfiles import load_yaml_file
from layoutopt.errors import LayoutoptError
from layoutopt.layout_file import Layout, build_layout
from layoutopt.margins import build_layout_structure, layout_margins
from layoutopt.objective import LayoutProblem, ObjectiveSettings, VisibilityRows
from layoutopt.optimize import (
    DEFAULT_EVALS_PER_START,
    DEFAULT_N_STARTS,
    DEFAULT_TOTAL_EVALS,
    Budget,
    DesignResult,
    design_layout,
)
from layoutopt.regions import load_regions
from layoutopt.scoring import CONDITIONS, ConditionsTask, mode_scores, score_condition_tasks
from layoutopt.spreads import pair_distance_spreads
from layoutopt.surface import SurfaceParameterization, SurfaceProjection, place_markers
from layoutopt.visibility import VisibilityField, load_visibility

__all__ = [
    "DEFAULT_PER_GROUP",
    "DEFAULT_SPREAD_MM",
    "DesignError",
    "DesignOutcome",
    "DesignSetup",
    "body_joint_centres",
    "build_design_problem",
    "choose_marker_counts",
    "design_layout_on_body",
    "group_show_probability",
    "measured_group_spreads",
    "meets_margin_floors",
    "layout_from_params",
    "neighbour_group_pairs",
    "read_per_group_file",
    "shortlist_choice",
    "shortlist_runs",
    "split_marker_count",
]

log = logging.getLogger(__name__)

#: Markers per group of the default 48-marker layout (the paper's count).
DEFAULT_PER_GROUP = {
    "head": 4, "thorax": 5, "pelvis": 5,
    "upperarm_l": 4, "upperarm_r": 4, "forearm_l": 4, "forearm_r": 4,
    "thigh_l": 5, "thigh_r": 5, "shank_l": 4, "shank_r": 4,
}

#: Expected spread (standard deviation, mm) of within-group marker distances caused by
#: soft tissue. Skin over the skull barely moves; the thigh deforms most (cluster
#: deformation 4 to 16 mm in Cappozzo et al. 1996 and Leardini et al. 2005), the shank and
#: forearm less, the upper arm in between. The tolerance-aware margins are divided by
#: these, so thigh triangles get larger margins than head triangles.
DEFAULT_SPREAD_MM = {
    "head": 1.0, "thorax": 3.0, "pelvis": 3.0,
    "upperarm_l": 4.0, "upperarm_r": 4.0, "forearm_l": 3.0, "forearm_r": 3.0,
    "thigh_l": 4.5, "thigh_r": 4.5, "shank_l": 3.5, "shank_r": 3.5,
}

#: The nlopt algorithm of the design (the epigraph max-min with analytic gradients).
ALGORITHM = "LD_SLSQP"

#: Slack (mm) on the hard limits for the final projection of the markers onto the mesh.
_PLACEMENT_SLACK_MM = 2.0

#: Reference spread (mm): a tolerance-aware margin is reported in mm at this spread.
_REFERENCE_SPREAD_MM = 3.0

#: Poses in which neighbouring segments fold onto each other (fraction of each joint's upper
#: limit, both sides): markers of adjacent groups keep ``DEFAULT_POSED_SPACING_MM`` apart in
#: them, so that a marker of one segment never stands where a hidden marker of the next is
#: expected (the labeler would take it for that marker).
FOLD_POSES = (
    {"knee_{s}_flexion": 0.9, "hip_{s}_flexion": 0.6},
    {"hip_{s}_flexion": 0.9, "knee_{s}_flexion": 0.6},
    {"elbow_{s}_flexion": 0.9, "shoulder_{s}_flexion": 0.3},
    {"shoulder_{s}_flexion": 0.8, "elbow_{s}_flexion": 0.5},
    {"shoulder_{s}_abduction": 0.8},
)
#: Least distance between markers of adjacent groups in the :data:`FOLD_POSES`, mm.
DEFAULT_POSED_SPACING_MM = 25.0

#: Least fraction of library frames in which the scoring cameras must see each marker.
DEFAULT_MIN_VISIBILITY = 0.85

#: Candidate layouts of the multi-start scored by simulated labeling.
DEFAULT_SHORTLIST = 6

#: Seeds and frames of the shortlist's simulated labeling (at :data:`DEFAULT_SHORTLIST_CONDITION`): other
#: seeds than a benchmark's (0, 1, ...), so that the pick is not made on the draws it is judged by.
DEFAULT_SHORTLIST_SEEDS = (100, 101, 102)
DEFAULT_SHORTLIST_FRAMES = 300

#: Share of a design's time limit left to the shortlist's simulated labeling (the starts get the rest).
SHORTLIST_TIME_SHARE = 0.25   # 75 s of 300: SHORTLIST_MAX_RUNS runs of about 12 s on 2 idle workers

#: Share of a design's time limit kept for the end: markers put on the skin, margins, the file
#: written and checked; plus :data:`FINISH_S_PER_MARKER` (the command's check of a 120-marker
#: layout took 5.5 s on the shared 2-core machine), at most :data:`FINISH_MAX_SHARE` in all.
FINISH_TIME_SHARE = 0.1
FINISH_S_PER_MARKER = 0.05
FINISH_MAX_SHARE = 0.3
#: ... and at least this many times what the setup took: on a loaded machine the end slows down as the
#: setup did (120 markers, load 15-20 on 2 cores: imports and setup 19-26 s, the end 14-15 s; the
#: fixed shares kept 12 s).
FINISH_SETUP_RATIO = 0.7

#: The scoring mode of the shortlist: the causal labeler (what a live system gets).
DEFAULT_SHORTLIST_MODE = "online"

#: The condition of the shortlist's simulated labeling (:data:`layoutopt.scoring.CONDITIONS`): "hard", where
#: layouts differ (at "std" the causal labeler gets nearly every label of any layout right).
DEFAULT_SHORTLIST_CONDITION = "hard"

#: The condition that guards the choice: a candidate is written only if its simulated labeling there
#: (accuracy - :data:`SHORTLIST_WRONG_WEIGHT` x wrong-label rate) is within :data:`SHORTLIST_GUARD_SLACK`
#: of the best candidate's, so that the layout that labels best at hard is not one that labels worse at std
#: (seed 0: the hard pick of an earlier rule passed the live hard check and missed the std one). The slack is
#: about one standard error of a candidate's std key over 2 seeds of 300 frames (the per-seed std accuracy of
#: one layout ranges 0.989-0.996 there). On the default body, seed 0, the 5 candidates' std keys span 0.9893 to
#: 0.9953 and the hard pick (0.9944) is within the slack, so the rule writes the same layout as the hard-only one.
SHORTLIST_GUARD_CONDITION = "std"
SHORTLIST_GUARD_SLACK = 0.002

#: Conditions each shortlist run scores (one task per candidate and seed: they share the ray casting).
SHORTLIST_CONDITIONS = (DEFAULT_SHORTLIST_CONDITION, SHORTLIST_GUARD_CONDITION)


class DesignError(LayoutoptError):
    """A design request that cannot be carried out (bad counts, unknown groups)."""


def split_marker_count(n_markers: int, groups=tuple(DEFAULT_PER_GROUP)) -> dict[str, int]:
    """Share ``n_markers`` over ``groups`` in proportion to the default 48-marker layout.

    Every group keeps at least 3 markers (a rigid body needs 3 points); left and
    right groups get the same count so the suit is balanced.

    Parameters
    ----------
    n_markers : int
    groups : sequence of str

    Returns
    -------
    dict of str -> int
    """
    groups = tuple(groups)
    if int(n_markers) != n_markers or n_markers < 3 * len(groups):
        raise DesignError(f"--markers: expected an integer of at least {3 * len(groups)} "
                          f"(3 per group for {len(groups)} groups), got {n_markers}")
    base = np.array([DEFAULT_PER_GROUP.get(g, 4) for g in groups], dtype=float)
    share = np.maximum(3, np.floor(base * n_markers / base.sum())).astype(int)
    # hand out the rest to the most under-served groups, in left/right pairs where possible
    order = np.argsort(-(base * n_markers / base.sum() - share), kind="stable")
    left = int(n_markers) - int(share.sum())
    index = {g: k for k, g in enumerate(groups)}
    while left > 0:
        for k in order:
            g = groups[k]
            twin = index.get(g[:-2] + ("_r" if g.endswith("_l") else "_l")) if g[-2:] in ("_l", "_r") else None
            if twin is not None and left >= 2 and share[k] == share[twin]:
                share[k] += 1
                share[twin] += 1
                left -= 2
            elif twin is None or left == 1:
                share[k] += 1
                left -= 1
            if left == 0:
                break
    while left < 0:  # floor of 3 per group overshot: take from the largest groups
        k = int(np.argmax(share))
        share[k] -= 1
        left += 1
    return {g: int(c) for g, c in zip(groups, share)}


def read_per_group_file(path) -> dict[str, int]:
    """Read a per-group marker count file: YAML ``{group: count}`` (or ``per_group: {...}``)."""
    path = Path(path)
    data, _ = load_yaml_file(path, error=DesignError, what="YAML file of marker counts",
                             syntax_message="{source} line {line}: expected YAML `group: count`, got a syntax error "
                                            "({problem})")
    if isinstance(data, dict) and set(data) == {"per_group"}:
        data = data["per_group"]
    if not isinstance(data, dict) or not data:
        raise DesignError(f"{path}: expected a mapping `group: count`, got {type(data).__name__}")
    counts = {}
    for group, count in data.items():
        if isinstance(count, bool) or not isinstance(count, int) or count < 3:
            raise DesignError(f"{path}: {group}: expected an integer count of at least 3, got {count!r}")
        counts[str(group)] = count
    return counts


def fold_transforms(body, group_names) -> np.ndarray:
    """World-from-group transforms ``(P, G, 4, 4)`` of the :data:`FOLD_POSES`.

    Examples
    --------
    >>> from body_models.mesh import load_default_body
    >>> fold_transforms(load_default_body(), ["thigh_l", "shank_l"]).shape
    (5, 2, 4, 4)
    """

    sk = body.skeleton
    dofs = list(sk.dof_names)
    q = np.zeros((len(FOLD_POSES), len(dofs)))
    for k, pose in enumerate(FOLD_POSES):
        for pattern, fraction in pose.items():
            for side in ("l", "r"):
                name = pattern.format(s=side)
                if name in dofs:
                    i = dofs.index(name)
                    q[k, i] = fraction * float(sk.dof_limits[i, 1])
    x = forward_kinematics(sk, q)
    segment = list(sk.segment_names)
    return np.stack([x[:, segment.index(g)] for g in group_names], axis=1)


def body_joint_centres(body) -> np.ndarray:
    """Rest-pose joint centres ``(J, 3)`` mm near which the simulated skin moves more.

    The proximal joint of every segment with a parent, and the wrists: the joints the
    soft-tissue model of :mod:`labeler.simulation` boosts the amplitude near.
    """
    rest = np.asarray(body.skeleton.rest_transforms, dtype=float)
    parents = np.asarray(body.skeleton.segment_parents)
    centres = [rest[k, :3, 3] for k in range(len(parents)) if parents[k] >= 0]
    extra = getattr(body, "joint_centres", None) or {}
    centres += [np.asarray(extra[k], float) for k in ("wrist_l", "wrist_r") if k in extra]
    return np.array(centres, dtype=float).reshape(-1, 3)


def neighbour_group_pairs(body, groups) -> tuple[tuple[str, str], ...]:
    """Pairs of adjacent groups (parent and child segments of the skeleton) among ``groups``.

    Markers of adjacent groups sit close to each other around a joint, so the
    spacing rule applies across them too (in the rest pose).
    """
    names = list(body.skeleton.segment_names)
    parents = np.asarray(body.skeleton.segment_parents)
    groups = set(groups)
    pairs = []
    for k, name in enumerate(names):
        p = int(parents[k])
        if name in groups and p >= 0 and names[p] in groups:
            pairs.append((names[p], name))
    return tuple(pairs)


@dataclass(frozen=True, eq=False)
class DesignSetup:
    """Everything a design needs, built once: the problem and its surface parameterization."""

    body: object
    group_names: tuple
    marker_group: np.ndarray
    problem: LayoutProblem
    parameterization: SurfaceParameterization
    neighbour_pairs: tuple
    marker_diameter_mm: float
    spread_mm: np.ndarray


def build_design_problem(body, per_group: Mapping[str, int] | None = None, *,
                         min_spacing_mm: float = 40.0, marker_diameter_mm: float = 14.0,
                         regions=None, spread_mm: Mapping[str, float] | None = None,
                         settings: ObjectiveSettings | None = None, visibility=None,
                         min_visibility: float = DEFAULT_MIN_VISIBILITY) -> DesignSetup:
    """The design problem of a layout on ``body``.

    Parameters
    ----------
    body : body_models.mesh.Body
    per_group : mapping of str -> int, optional
        Markers per group (default :data:`DEFAULT_PER_GROUP`); groups not named get none.
    min_spacing_mm : float, mm
        Least centre-to-centre distance within a group and to adjacent groups.
    marker_diameter_mm : float, mm
        Marker centres sit this much over the skin, halved.
    regions : layoutopt.regions.Regions or path, optional
        Where markers may go (default: the package's regions file).
    spread_mm : mapping, optional
        Expected within-group distance spread per group (default :data:`DEFAULT_SPREAD_MM`).
    settings : ObjectiveSettings, optional
        Default: ``ObjectiveSettings(min_spacing_mm=min_spacing_mm)``.
    visibility : layoutopt.visibility.VisibilityMap or True, optional
        Keep every marker where the scoring cameras see it in at least
        ``min_visibility`` of the library frames (hard rows); True: the body's
        map from :func:`layoutopt.visibility.load_visibility` (cached).

    Returns
    -------
    DesignSetup
    """
    per_group = dict(DEFAULT_PER_GROUP if per_group is None else per_group)
    known = [str(g) for g in body.group_names]
    unknown = sorted(set(per_group) - set(known))
    if unknown:
        raise DesignError(f"per-group counts: unknown groups {unknown}, expected names among {known}")
    if not np.isfinite(min_spacing_mm) or min_spacing_mm <= 0:
        raise DesignError(f"min_spacing_mm: expected a positive distance in mm, got {min_spacing_mm}")
    group_names = tuple(g for g in known if per_group.get(g, 0) > 0)
    marker_group = np.repeat(np.arange(len(group_names)), [per_group[g] for g in group_names])
    if regions is None or isinstance(regions, (str, Path)):
        regions = load_regions(regions)
    spread = dict(DEFAULT_SPREAD_MM, **(spread_mm or {}))
    # weights relative to the reference spread, never below it: a group whose skin barely moves
    # (the head) still needs the full margin, since noise and marker size do not shrink with it
    spread_arr = np.maximum([spread.get(g, _REFERENCE_SPREAD_MM) for g in group_names],
                            _REFERENCE_SPREAD_MM) / _REFERENCE_SPREAD_MM
    neighbours = neighbour_group_pairs(body, group_names)
    segment = list(body.skeleton.segment_names)
    rest = np.asarray(body.skeleton.rest_transforms, dtype=float)
    group_to_world = np.stack([rest[segment.index(g)] for g in group_names])
    structure = build_layout_structure(group_names, marker_group, neighbour_pairs=neighbours,
                                       spread_mm=spread_arr, group_to_world=group_to_world,
                                       pose_to_world=fold_transforms(body, group_names),
                                       joint_centres=body_joint_centres(body))
    param = SurfaceParameterization(body, marker_group, regions=regions, group_names=group_names,
                                    offset_mm=0.5 * marker_diameter_mm)
    if settings is None:
        # p = 16: the smooth congruence row is at most 3**(1/16) = 1.07 times the exact one
        # The optimizer's chart points are put on the mesh afterwards (place_markers), which
        # moves them by up to ~1.5 mm: the hard limits get that much slack, so the placed layout
        # keeps the spacing and altitude asked for.
        settings = ObjectiveSettings(min_spacing_mm=float(min_spacing_mm) + _PLACEMENT_SLACK_MM,
                                     min_altitude_mm=15.0 + _PLACEMENT_SLACK_MM, p_norm=16.0,
                                     min_posed_spacing_mm=DEFAULT_POSED_SPACING_MM + _PLACEMENT_SLACK_MM)
    vis_rows = None
    if visibility is not None and visibility is not False:
        vmap = load_visibility(body, param.charts) if visibility is True else visibility
        vis_rows = VisibilityRows(field=VisibilityField(vmap),
                                  group_of_marker=tuple(group_names[g] for g in marker_group),
                                  min_fraction=float(min_visibility))
    problem = LayoutProblem(structure=structure, parameterization=param, settings=settings,
                            visibility=vis_rows)
    return DesignSetup(body=body, group_names=group_names, marker_group=marker_group, problem=problem,
                       parameterization=param, neighbour_pairs=neighbours,
                       marker_diameter_mm=float(marker_diameter_mm),
                       spread_mm=spread_arr * _REFERENCE_SPREAD_MM)


def layout_from_params(setup: DesignSetup, x, *, settings: Mapping | None = None,
                       body_name: str = "default", body_scale: Mapping | None = None) -> Layout:
    """The layout of parameters ``x``: markers put on the skin, margins measured, described.

    Parameters
    ----------
    setup : DesignSetup
    x : (n_params,) float
    settings : mapping, optional
        Recorded in the file (seed, time limit, algorithm...).

    Returns
    -------
    Layout
    """

    placed = place_markers(setup.body, setup.parameterization, x)
    margins = layout_margins(placed.positions, setup.problem.structure)
    surface = SurfaceProjection(placed.surface_face, placed.surface_barycentric,
                                placed.surface_normal, placed.surface_point)
    recorded = {k: float(v) for k, v in margins.as_dict().items()
                if isinstance(v, (int, float)) and not isinstance(v, bool)}
    return build_layout(
        setup.body, setup.group_names, setup.marker_group, placed.positions, surface=surface,
        marker_diameter_mm=setup.marker_diameter_mm,
        group_tolerance_mm=3.0 * setup.spread_mm, neighbour_pairs=setup.neighbour_pairs,
        settings=dict(settings or {}), margins=recorded, body_name=body_name,
        body_scale=body_scale, created=None)


@dataclass(frozen=True, eq=False)
class DesignOutcome:
    """A finished (or interrupted) design: the layout and how the run went."""

    layout: Layout
    result: DesignResult
    interrupted: bool


def design_layout_on_body(body, *, per_group: Mapping[str, int] | None = None,
                          min_spacing_mm: float = 40.0, marker_diameter_mm: float = 14.0,
                          seed: int = 0, time_limit_s: float | None = 300.0,
                          n_starts: int | None = None, max_evals_per_start: int | None = None,
                          n_refine: int | None = None, max_total_evals: int | None = None,
                          regions=None, callback: Callable | None = None,
                          checkpoint_path=None, resume=None, setup: DesignSetup | None = None,
                          body_name: str = "default", body_scale: Mapping | None = None,
                          runner=None, refine_batch: int = 2, shortlist: int = DEFAULT_SHORTLIST,
                          shortlist_seeds=DEFAULT_SHORTLIST_SEEDS,
                          shortlist_frames: int = DEFAULT_SHORTLIST_FRAMES,
                          score_mode: str = DEFAULT_SHORTLIST_MODE,
                          on_task_done: Callable | None = None, counts_from: str | None = None,
                          spread_from: str | None = None, started: float | None = None,
                          shortlist_floors: Mapping | None = None) -> DesignOutcome:
    """Design an asymmetric layout on ``body`` with nlopt, multi-start, within a time limit.

    Parameters
    ----------
    body : body_models.mesh.Body
    per_group : mapping, optional
        Markers per group (default 48 over the 11 groups).
    min_spacing_mm, marker_diameter_mm : float, mm
    seed : int
        The same seed gives the same layout when the run ends by its evaluation
        budget rather than by the clock.
    time_limit_s : float or None
        Wall-clock limit of the whole run: the starts stop at ``1 - SHORTLIST_TIME_SHARE``
        of it when a shortlist is scored (each start, on any worker, by a wall-clock deadline).
    n_starts : int, optional
        Independent starts from well-spread layouts (default 4: one wave, run in parallel).
    max_evals_per_start : int, optional
        Default :data:`DEFAULT_EVALS_PER_START`.
    n_refine : int, optional
        Further starts from the best layout so far, slightly perturbed (an iterated
        local search; default 200, cut by the evaluation budget or the clock).
    max_total_evals : int, optional
        Evaluations of the whole run (default 6000, which ends well inside 5
        minutes on a 2-core machine, so that a run ends by its budget and the same
        seed gives the same layout).
    callback : callable, optional
        Receives :class:`layoutopt.optimize.Progress` after each evaluation.
    checkpoint_path : path, optional
        Written after each start and on interruption; ``resume`` continues from it.
    resume : path or DesignCheckpoint, optional
    setup : DesignSetup, optional
        A prebuilt problem (from :func:`build_design_problem`).
    runner : layoutopt.tasks.TaskRunner, optional
        Runs the starts and the shortlist's scoring runs as independent tasks
        (default: in this process). The layout does not depend on it.
    refine_batch : int
        Refinement starts per wave (:func:`layoutopt.optimize.design_layout`).
    shortlist : int
        Up to this many distinct feasible layouts of the multi-start, those meeting the margin floors
        (:data:`SHORTLIST_FLOORS_MM`; all when none does), scored by simulated labeling (the
        :data:`DEFAULT_SHORTLIST_CONDITION`, ``shortlist_seeds`` x ``shortlist_frames`` library frames,
        ``score_mode`` of :data:`layoutopt.scoring.MODES`, at most :data:`SHORTLIST_MAX_RUNS` runs);
        the best by accuracy - :data:`SHORTLIST_WRONG_WEIGHT` x wrong-label rate is written, and the
        file's settings record every score. 0 or 1: the best margin is written.
    on_task_done : callable, optional
        Called with no argument as each shortlist scoring run finishes.
    shortlist_floors : mapping, optional
        ``{margin key: least mm}`` a shortlisted layout must meet (default :data:`SHORTLIST_FLOORS_MM`,
        10 mm shape margins and 40 mm spacing; ``{}``: every distinct feasible start is scored).
    started : float, optional
        ``time.perf_counter()`` when the run's clock started (a command's start, before it built
        ``setup``); ``time_limit_s`` counts from there. Default: when this is called.

    Returns
    -------
    DesignOutcome
    """
    started = time.perf_counter() if started is None else float(started)
    if setup is None:
        setup = build_design_problem(body, per_group, min_spacing_mm=min_spacing_mm,
                                     marker_diameter_mm=marker_diameter_mm, regions=regions)
    n_starts = DEFAULT_N_STARTS if n_starts is None else int(n_starts)
    max_evals_per_start = DEFAULT_EVALS_PER_START if max_evals_per_start is None else int(max_evals_per_start)
    n_refine = 200 if n_refine is None else int(n_refine)
    max_total_evals = DEFAULT_TOTAL_EVALS if max_total_evals is None else int(max_total_evals)
    budget = Budget(max_evals=int(max_evals_per_start))
    starts_limit_s = time_limit_s
    if time_limit_s is not None:
        # the shortlist's simulated labeling and the final layout are part of the run: the starts
        # leave them a share of the time, and what the setup took is spent
        setup_s = time.perf_counter() - started
        finish_s = min(max(FINISH_TIME_SHARE * float(time_limit_s) + FINISH_S_PER_MARKER * len(setup.marker_group),
                           FINISH_SETUP_RATIO * setup_s), FINISH_MAX_SHARE * float(time_limit_s))
        share = 1.0 - (SHORTLIST_TIME_SHARE if shortlist and shortlist > 1 else 0.0)
        starts_limit_s = max(share * float(time_limit_s) - finish_s - (time.perf_counter() - started), 1e-3)
    result = design_layout(setup.problem, n_starts=n_starts, n_refine=n_refine, budget=budget,
                           max_total_evals=max_total_evals, seed=int(seed), time_limit_s=starts_limit_s,
                           algorithm=ALGORITHM, callback=callback, checkpoint_path=checkpoint_path,
                           resume=resume, runner=runner, refine_batch=refine_batch)
    settings = {"seed": int(seed), "time_limit_s": time_limit_s, "n_starts": n_starts,
                "max_evals_per_start": int(max_evals_per_start),
                "min_spacing_mm": float(setup.problem.settings.min_spacing_mm) - _PLACEMENT_SLACK_MM,
                "fold_spacing_mm": (None if setup.problem.settings.min_posed_spacing_mm is None else
                                    float(setup.problem.settings.min_posed_spacing_mm) - _PLACEMENT_SLACK_MM),
                "n_refine": n_refine, "max_total_evals": max_total_evals,
                "algorithm": f"nlopt {ALGORITHM}, epigraph form", "stopped_by": result.stopped_by,
                "n_evals": int(result.n_evals)}
    settings["refine_batch"] = int(refine_batch)
    if counts_from is not None:
        settings["per_group_from"] = str(counts_from)
    if spread_from is not None:
        settings["spread_from"] = str(spread_from)
    if setup.problem.visibility is not None:
        settings["min_visibility"] = float(setup.problem.visibility.min_fraction)
    x = result.x
    left_s = None if time_limit_s is None else float(time_limit_s) - (time.perf_counter() - started)
    if shortlist and shortlist > 1 and left_s is not None and left_s - finish_s < 0.5 * SHORTLIST_TIME_SHARE * time_limit_s:
        # the starts overran their share (a large suit's evaluations are slow): scoring would break the limit
        settings["shortlist_skipped"] = f"time: {max(left_s, 0.0):.0f} s left of {float(time_limit_s):g}"
        log.info("shortlist skipped: %s", settings["shortlist_skipped"])
    elif shortlist and shortlist > 1 and not result.interrupted:
        x, recorded = _pick_from_shortlist(setup, result, int(shortlist), body_name=body_name,
                                           body_scale=body_scale, seeds=tuple(shortlist_seeds),
                                           frames=int(shortlist_frames), mode=score_mode, runner=runner,
                                           on_task_done=on_task_done,
                                           floors=SHORTLIST_FLOORS_MM if shortlist_floors is None else shortlist_floors)
        settings.update(recorded)
    log.info("design: starts done at %.1f s", time.perf_counter() - started)
    layout = layout_from_params(setup, x, settings=settings, body_name=body_name, body_scale=body_scale)
    log.info("design: layout placed at %.1f s", time.perf_counter() - started)
    return DesignOutcome(layout=layout, result=result, interrupted=bool(result.interrupted))


#: Margin floors, mm (``layout.margins`` keys): a shortlisted layout must meet them all. They are the
#: design card's floors (every shape margin 10 mm, spacing 40 mm: what ``layoutopt check`` calls a sound
#: layout), not the 12 mm congruence and polyhedron target of issue 15: on the default body the starts
#: that reach 12 mm label worse at the hard condition than those at 11 mm (seed 0: the 12.77 mm start
#: 0.931 / 0.0126 causal against 0.950 / 0.0071 for an 11.21 mm one, 3 seeds of 500 frames), so a 12 mm
#: floor leaves a pool of one and the simulation nothing to choose. When no start meets the floors, the
#: simulation chooses among all (the floors are short either way); when one does, it is written.
SHORTLIST_FLOORS_MM = {"congruence_margin_mm": 10.0, "polyhedron_margin_mm": 10.0, "mirror_margin_mm": 10.0,
                       "isosceles_margin_mm": 10.0, "min_spacing_mm": 40.0}

#: Weight of the wrong-label rate in the shortlist's choice: the candidate with the largest
#: accuracy - SHORTLIST_WRONG_WEIGHT * wrong-label rate (means over the seeds) is written. A wrong label
#: costs more than a missing one (a live system acts on it), and the targets ask wrong labels halved.
SHORTLIST_WRONG_WEIGHT = 3.0

#: Most scoring runs of a shortlist (candidates x seeds, each run both conditions): the seeds are cut to 2
#: first, then the candidates beyond it (worst margin first) are left out. A run of 300 frames at hard and
#: std is about 1.6 times a hard-only run (7.5 s on the idle 2-core machine): 8 such runs cost what the
#: 12 hard-only runs of the earlier shortlist did (about 45 s on 2 workers). With 12 a design on the loaded
#: machine (load 7-14) took 383 s. Fixed, not per worker: the same seed gives the same layout on any number
#: of workers.
SHORTLIST_MAX_RUNS = 8


def _shortlist_params(result: DesignResult, n: int) -> list:
    """The ``n`` best feasible distinct layouts met by the starts, best margin first: [(start, x, score)]."""
    feasible = [(k, s) for k, s in enumerate(result.starts)
                if s.x is not None and s.violation_mm <= 1e-2 and np.all(np.isfinite(s.x))]
    feasible.sort(key=lambda ks: -ks[1].score)
    out = []
    for k, s in feasible:
        if all(np.max(np.abs(s.x - x)) > 1e-6 for _, x, _ in out):
            out.append((k, s.x, float(s.score)))
        if len(out) == n:
            break
    return out


def meets_margin_floors(margins: Mapping, floors: Mapping = SHORTLIST_FLOORS_MM) -> bool:
    """Whether a layout's margins (``layout.margins``, mm) meet every floor of ``floors``."""
    return all(margins.get(k) is not None and float(margins[k]) >= float(v) for k, v in floors.items())


def shortlist_runs(n_candidates: int, seeds, max_runs: int = SHORTLIST_MAX_RUNS) -> tuple[int, tuple]:
    """How many candidates (best margin first) and which seeds a shortlist scores within ``max_runs`` runs."""
    seeds = tuple(int(s) for s in seeds)
    n = int(n_candidates)
    while len(seeds) > 2 and n * len(seeds) > max_runs:
        seeds = seeds[:-1]
    return max(min(n, max_runs // max(len(seeds), 1)), 1 if n else 0), seeds


def _pick_from_shortlist(setup: DesignSetup, result: DesignResult, n: int, *, body_name, body_scale,
                         seeds, frames, mode, runner, on_task_done, floors=SHORTLIST_FLOORS_MM):
    """Score the shortlist by simulated labeling; the best parameters and the settings to record."""

    pool = _shortlist_params(result, n)
    layouts = [layout_from_params(setup, x, body_name=body_name, body_scale=body_scale) for _, x, _ in pool]
    meets = [meets_margin_floors(lay.margins, floors) for lay in layouts]
    recorded = {"shortlist_pool": len(pool), "shortlist_meeting_floors": int(sum(meets)),
                "shortlist_floors": ", ".join(f"{k.replace('_margin_mm', '').replace('_mm', '')} >= {v:g} mm"
                                              for k, v in floors.items()) or "none"}
    if any(meets):
        keep = [c for c, ok in enumerate(meets) if ok]
        pool, layouts = [pool[c] for c in keep], [layouts[c] for c in keep]
    n_scored, seeds = shortlist_runs(len(pool), seeds)
    pool, layouts = pool[:n_scored], layouts[:n_scored]
    if len(pool) < 2:   # nothing to choose between: the best margin, and the file says so
        recorded.update({"shortlist_size": len(pool), "shortlist_mode": mode})
        return (pool[0][1] if pool else result.x), recorded
    conditions = tuple((name, tuple(CONDITIONS[name].items())) for name in SHORTLIST_CONDITIONS)
    tasks = [ConditionsTask(layout=lay, seed=int(seed), frames=frames, conditions=conditions, tag=(c, int(seed)))
             for c, lay in enumerate(layouts) for seed in seeds]
    runs = score_condition_tasks(tasks, setup.body, runner=runner,
                                 on_done=None if on_task_done is None else (lambda k, r: on_task_done()))
    recorded.update({"shortlist_mode": mode, "shortlist_condition": DEFAULT_SHORTLIST_CONDITION,
                     "shortlist_guard_condition": SHORTLIST_GUARD_CONDITION,
                     "shortlist_guard_slack": SHORTLIST_GUARD_SLACK,
                     "shortlist_seeds": ",".join(str(int(s)) for s in seeds), "shortlist_frames": frames,
                     "shortlist_size": len(pool), "shortlist_wrong_weight": SHORTLIST_WRONG_WEIGHT})
    means = {}
    for c, (start, _, margin) in enumerate(pool):
        recorded.update({f"shortlist_{c + 1}_start": int(start), f"shortlist_{c + 1}_margin_mm": margin})
        for name, _ in conditions:
            blocks = [mode_scores(r[name], mode) for r, t in zip(runs, tasks) if t.tag[0] == c]
            acc = float(np.mean([b["accuracy"] for b in blocks]))
            wrong = float(np.mean([b["wrong_label_rate"] for b in blocks]))
            means[(c, name)] = (acc, wrong)
            prefix = f"shortlist_{c + 1}" + ("" if name == DEFAULT_SHORTLIST_CONDITION else f"_{name}")
            recorded.update({f"{prefix}_accuracy": acc, f"{prefix}_wrong_label_rate": wrong})
    best = shortlist_choice([means[(c, DEFAULT_SHORTLIST_CONDITION)] for c in range(len(pool))],
                            [means[(c, SHORTLIST_GUARD_CONDITION)] for c in range(len(pool))])
    recorded["shortlist_selected"] = best + 1
    recorded["selected_start"] = int(pool[best][0])
    log.info("shortlist: %s, selected %d", means, best + 1)
    return pool[best][1], recorded


def shortlist_choice(scores, guard, *, wrong_weight: float | None = None, slack: float | None = None) -> int:
    """Index of the shortlisted layout to write, from its simulated labeling at two conditions.

    Parameters
    ----------
    scores : sequence of (accuracy, wrong_label_rate)
        Each candidate at :data:`DEFAULT_SHORTLIST_CONDITION` (hard: where layouts differ), means over seeds.
    guard : sequence of (accuracy, wrong_label_rate)
        The same candidates at :data:`SHORTLIST_GUARD_CONDITION` (std: what most captures are).
    wrong_weight : float, optional
        Default :data:`SHORTLIST_WRONG_WEIGHT`: each key is accuracy - wrong_weight x wrong-label rate.
    slack : float, optional
        Default :data:`SHORTLIST_GUARD_SLACK`.

    Returns
    -------
    int
        The candidate with the best key in ``scores`` among those whose key in ``guard`` is within
        ``slack`` of the best guard key; ties go to the earlier (larger-margin) candidate.

    Examples
    --------
    >>> shortlist_choice([(0.95, 0.01), (0.97, 0.002), (0.98, 0.001)],
    ...                  [(0.998, 0.0), (0.997, 0.0001), (0.990, 0.001)])
    1
    """
    w = SHORTLIST_WRONG_WEIGHT if wrong_weight is None else float(wrong_weight)
    slack = SHORTLIST_GUARD_SLACK if slack is None else float(slack)
    key = np.array([a - w * e for a, e in scores], dtype=float)
    guard_key = np.array([a - w * e for a, e in guard], dtype=float)
    if key.shape != guard_key.shape or not len(key):
        raise DesignError(f"shortlist_choice: expected as many guard scores as scores (at least 1), "
                          f"got {len(guard_key)} and {len(key)}")
    ok = guard_key >= np.max(guard_key) - slack
    return int(np.argmax(np.where(ok, key, -np.inf)))


def measured_group_spreads(body, per_group: Mapping[str, int] | None = None, *, sta_mm: float = 5.0,
                           seed: int = 0, regions=None) -> dict[str, float]:
    """Each group's distance spread (mm) under the soft-tissue model ``layoutopt score`` simulates.

    A random allowed layout of ``per_group`` markers is placed on ``body`` and moved
    through the motion library with the soft-tissue artifact
    (:func:`layoutopt.spreads.pair_distance_spreads`); a group's spread is the median
    of its within-group distance spreads. These replace :data:`DEFAULT_SPREAD_MM`
    (guesses from the literature) as the design's tolerance weights.

    Returns
    -------
    dict of str -> float, mm
    """

    setup = build_design_problem(body, per_group, regions=regions)
    x = setup.parameterization.random_params(seed)
    layout = layout_from_params(setup, x)
    spread = pair_distance_spreads(layout, body, sta_mm=sta_mm, seeds=(int(seed), int(seed) + 1))
    out = {}
    for g, name in enumerate(setup.group_names):
        m = np.flatnonzero(setup.marker_group == g)
        out[name] = float(np.median(spread[np.ix_(m, m)][np.triu_indices(len(m), 1)]))
    for name in list(out):   # one draw per side: a left and right limb share their twin's mean
        twin = name[:-2] + "_r" if name.endswith("_l") else None
        if twin in out:
            out[name] = out[twin] = 0.5 * (out[name] + out[twin])
    return out


def group_show_probability(vmap, group: str, n: int, *, min_fraction: float = DEFAULT_MIN_VISIBILITY,
                           draws: int = 40, rng=None, min_markers: int = 3) -> float:
    """Fraction of library frames in which a group of ``n`` markers shows ``min_markers`` or more.

    The markers are put at ``n`` random grid places among those the cameras see in at
    least ``min_fraction`` of the frames (the design's visibility rows); the mean over
    ``draws`` such placements. Frames are kept together, so places hidden together
    (the inner side of an arm behind the trunk) count as such.
    """
    rng = np.random.default_rng(rng)
    k = vmap.group_names.index(group)
    seen = vmap.seen[k].reshape(-1, vmap.n_frames)
    good = np.flatnonzero(seen.mean(axis=1) >= min_fraction)
    if len(good) < n:
        good = np.argsort(-seen.mean(axis=1), kind="stable")[:max(n, len(good))]
    shows = [(seen[rng.choice(good, size=n, replace=False)].sum(axis=0) >= min_markers).mean()
             for _ in range(int(draws))]
    return float(np.mean(shows))


def choose_marker_counts(vmap, n_markers: int, groups=tuple(DEFAULT_PER_GROUP), *,
                         min_fraction: float = DEFAULT_MIN_VISIBILITY, max_per_group: int | None = None,
                         min_gain: float = 0.01, rng=0) -> dict[str, int]:
    """Markers per group chosen so that every group shows 3 or more markers as often as possible.

    Starts from :func:`split_marker_count` (the paper's proportions) and moves
    markers between groups (two at once for a left/right pair, so the suit stays
    balanced) while a move raises ``sum over groups of log P(group shows >= 3)``
    by more than ``min_gain``, P from :func:`group_show_probability`. Every group
    keeps 3 to ``max_per_group`` markers (default: 5, or two more than the mean
    count per group for large suits): more markers make more triangles to tell
    apart, so a marker moves only where the cameras' view asks for it.

    Returns
    -------
    dict of str -> int
        Summing to ``n_markers``.
    """
    groups = tuple(groups)
    if max_per_group is None and int(n_markers) == n_markers and len(groups):
        max_per_group = max(5, -(-int(n_markers) // len(groups)) + 2)
    max_per_group = 5 if max_per_group is None else int(max_per_group)
    if int(n_markers) != n_markers or not 3 * len(groups) <= n_markers <= max_per_group * len(groups):
        raise DesignError(f"--markers: expected an integer in [{3 * len(groups)}, {max_per_group * len(groups)}] "
                          f"(3 to {max_per_group} per group for {len(groups)} groups), got {n_markers}")
    counts = split_marker_count(n_markers, groups)
    if any(g not in vmap.group_names for g in groups):
        return counts
    while max(counts.values()) > max_per_group:      # the split may give a large group more than the cap
        big = max(counts, key=counts.get)
        small = min(counts, key=counts.get)
        counts[big] -= 1
        counts[small] += 1
    gen = np.random.default_rng(rng)
    prob = {(g, n): max(group_show_probability(vmap, g, n, min_fraction=min_fraction, rng=gen), 1e-6)
            for g in groups for n in range(3, max_per_group + 1)}

    def unit(g):
        if g[-2:] in ("_l", "_r"):
            t = g[:-2] + ("_r" if g.endswith("_l") else "_l")
            if t in counts:
                return tuple(sorted((g, t)))
        return (g,)

    units = list(dict.fromkeys(unit(g) for g in groups))

    def value(c):
        return sum(np.log(prob[(g, c[g])]) for g in groups)

    for _ in range(4 * len(groups)):
        best, current = None, value(counts)
        for give in units:
            for take in units:
                if give == take or len(give) != len(take):
                    continue
                if any(counts[g] >= max_per_group for g in give) or any(counts[g] <= 3 for g in take):
                    continue
                trial = dict(counts)
                for g in give:
                    trial[g] += 1
                for g in take:
                    trial[g] -= 1
                gain = value(trial) - current
                if gain > min_gain and (best is None or gain > best[0]):
                    best = (gain, trial)
        if best is None:
            break
        counts = best[1]
    return counts
