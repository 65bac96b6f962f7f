"""Validation of a layout by the labeler: simulate captures of the layout on the body, label them.

:func:`score_layout` places the layout's markers on the body, moves the body
(the synthetic motion library, one of its motions, or a BVH file), adds what
cameras deliver (noise, soft-tissue artifact, burst dropout, occlusion seen
from a ring of virtual cameras, ghost points, shuffling), labels every frame
with :class:`labeler.search.Labeler` (each motion of the library as a trial
of its own) and scores the labels against the truth
(:func:`labeler.metrics.score_labels`).

The labeler's marker model is learned the way a mocap system learns it: from
a simulated calibration trial of the same suit on the same subject (a range
of motion and the motion library once more, with other random draws; no
dropout or ghosts), fitted with
:func:`labeler.markerset.markerset_from_trajectories`, so the distance
tolerances reflect the simulated skin motion rather than a guess.

The calibration and the scored trial are one capture session: they are
simulated as one recording (calibration first) and split, so the subject's
soft-tissue artifact is the same function of pose in both, as a person's skin
slides the same way each time they raise an arm (Leardini et al. 2005 find
soft-tissue artifact repeatable within a subject and task). Drawing it anew
for the scored trial would give the subject a different skin between the
calibration and the capture it labels.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from body_models.bvh import load_bvh
from body_models.motion import SYNTHETIC_MOTIONS, Motion, synthetic_motion
from labeler.markerset import markerset_from_trajectories
from labeler.markerset_file import markerset_from_layout
from labeler.metrics import score_labels
from labeler.online import label_trial_online
from labeler.search import Labeler
from labeler.simulation import place_markers, simulate_observations
from layoutopt.errors import LayoutoptError
from layoutopt.layout_file import Layout, layout_body
from layoutopt.tasks import TaskRunner

__all__ = [
    "CONDITIONS",
    "FRAME_INDEPENDENT_KEYS",
    "LIBRARY",
    "MODES",
    "ScoringError",
    "SCORED_MODES",
    "ScoringTask",
    "ConditionsTask",
    "causal_mode_available",
    "mode_scores",
    "run_conditions_task",
    "run_scoring_task",
    "score_condition_tasks",
    "score_conditions",
    "score_tasks",
    "layout_markerset",
    "robustness_curves",
    "score_layout",
    "scoring_motion",
]

log = logging.getLogger(__name__)

#: ``motion="library"``: every synthetic motion, in turn, sharing the frames.
LIBRARY = "library"

#: Keys of ``score_layout(...)["frame_independent"]``: each frame's own answers scored.
FRAME_INDEPENDENT_KEYS = ("accuracy", "f1", "wrong_label_rate", "ambiguous_rate", "frames_fully_correct",
                          "ghost_rejection")

#: Duration of each part (range of motion, library) of the calibration trial, s.
_CALIBRATION_S = 4.0

#: Duration of one synthetic motion at its natural pace (``synthetic_motion``'s default), s.
_NATURAL_S = 4.0


class ScoringError(LayoutoptError):
    """A scoring request that cannot be carried out (bad motion name, bad counts)."""


def layout_markerset(layout: Layout):
    """The labeler's marker set of a layout (marker centres in the group frames).

    The distance spread of each group is the layout's tolerance over
    ``DEFAULT_TOLERANCE_SCALE`` (3: the labeler accepts 3 spreads), or 1 mm when
    the layout gives none: :func:`labeler.markerset_file.markerset_from_layout`,
    the rule a layout file read by the labeler follows too.
    """

    return markerset_from_layout(layout.names, layout.group_names, layout.group_parents, layout.marker_group,
                                 layout.positions, layout.group_tolerance_mm)


def _library_counts(frames: int) -> np.ndarray:
    """Frames of each motion of the library when ``frames`` are shared between them."""

    counts = np.full(len(SYNTHETIC_MOTIONS), int(frames) // len(SYNTHETIC_MOTIONS))
    counts[: int(frames) - counts.sum()] += 1
    return counts


def _trials(motion: str, frames: int) -> list:
    """Frame ranges of the separate trials of a scored motion: each motion of the library is a
    capture of its own (the body does not jump from a reach to the start of a range of motion)."""
    if motion != LIBRARY:
        return [(0, int(frames))]
    ends = np.cumsum(_library_counts(frames))
    return [(int(a), int(b)) for a, b in zip(np.r_[0, ends[:-1]], ends) if b > a]


def scoring_motion(body, motion: str = LIBRARY, *, frames: int = 1000, rate_hz: float = 120.0, rng=None):
    """The motion a layout is scored on: ``"library"``, a synthetic motion name, or a BVH file.

    ``"library"`` strings together every synthetic motion of
    :data:`body_models.motion.SYNTHETIC_MOTIONS` (walk, run, turn, squat, jump,
    arm raises, reaches, range of motion), ``frames`` shared between them:
    each motion at its natural pace (4 s long), its middle part when its
    share is shorter, and each passing through the middle of the capture
    volume (its middle frame's root over the origin).
    A BVH file is used whole when ``frames`` exceeds its length, otherwise its
    first ``frames`` frames.
    """

    if int(frames) != frames or frames < 1:
        raise ScoringError(f"frames: expected a positive integer, got {frames}")
    frames = int(frames)
    rng = np.random.default_rng(rng)
    if str(motion).lower().endswith(".bvh"):
        m = load_bvh(Path(motion), body.skeleton)
        return Motion(m.name, m.q[:frames], m.rate_hz, m.dof_names)
    if motion == LIBRARY:
        names = list(SYNTHETIC_MOTIONS)
        counts = _library_counts(frames)
        parts = []
        for name, n in zip(names, counts):
            if n == 0:
                continue
            # each motion at its natural pace (a squat, a jump or a reach takes its time), the middle of
            # it when fewer frames are asked for: squeezing a whole motion into its share of the frames
            # would make a jump take off at 12 m/s
            length = max(int(n), int(round(_NATURAL_S * rate_hz)))
            m = synthetic_motion(name, body.skeleton, duration_s=length / rate_hz, rate_hz=rate_hz, rng=rng)
            start = (m.n_frames - int(n)) // 2
            part = m.q[start : start + int(n)].copy()
            # performed through the middle of the capture volume: a run that starts at the centre ends
            # metres away, beside one camera and out of sight of the others
            mid = part[len(part) // 2]
            for axis in ("pelvis_tx", "pelvis_ty"):
                j = m.dof_names.index(axis)
                part[:, j] -= mid[j]
            parts.append(part)
        return Motion("library", np.concatenate(parts), rate_hz, m.dof_names)
    if motion not in SYNTHETIC_MOTIONS:
        raise ScoringError(f"motion: expected {LIBRARY!r}, one of {', '.join(SYNTHETIC_MOTIONS)} "
                           f"or a .bvh file, got {motion!r}")
    m = synthetic_motion(motion, body.skeleton, duration_s=frames / rate_hz, rate_hz=rate_hz, rng=rng)
    return Motion(m.name, m.q[:frames], m.rate_hz, m.dof_names)


def _calibration_motion(body, seed: int, rate_hz: float = 120.0):
    """The calibration trial's motion: a range of motion, then the library once more (another seed)."""

    n = int(round(_CALIBRATION_S * rate_hz))
    rom = synthetic_motion("rom", body.skeleton, duration_s=n / rate_hz, rate_hz=rate_hz, rng=seed)
    lib = scoring_motion(body, LIBRARY, frames=n, rate_hz=rate_hz, rng=seed + 1)
    return Motion("calibration", np.concatenate([rom.q[:n], lib.q]), rate_hz, rom.dof_names)


@dataclass(frozen=True, eq=False)
class _Scene:
    """A suit on a body in a capture session: its markers placed (the truth), the session's motion
    (calibration frames, then the scored motion), and the labeler's model learned from the calibration."""

    placed: object
    model: object
    session: object
    n_calibration: int


def _labeled_trajectories(obs, n_markers: int) -> np.ndarray:
    """(T, M, 3) observed marker positions put back in marker order (NaN where unseen)."""
    traj = np.full((obs.n_frames, n_markers, 3), np.nan)
    t, k = np.nonzero(obs.true_labels >= 0)
    traj[t, obs.true_labels[t, k]] = obs.points[t, k]
    return traj


def _scene(layout: Layout, body, moving, *, noise_mm, sta_mm, seed, skinning="rigid") -> _Scene:
    """Markers placed on the body, the session's motion, and the model learned from its calibration part."""

    truth = layout_markerset(layout)
    radius = float(np.median(layout.marker_diameter_mm)) / 2.0 if layout.marker_diameter_mm is not None else 7.0
    placed = place_markers(body, truth, marker_radius_mm=radius, skinning=skinning)
    calibration = _calibration_motion(body, seed + 7919, moving.rate_hz)
    n_cal = calibration.q.shape[0]
    session = Motion("session", np.concatenate([calibration.q, moving.q]), moving.rate_hz, moving.dof_names)
    # the same rng as the scored simulation: the same skin motion (soft-tissue artifact) in every frame
    obs = simulate_observations(body, placed, session, noise_mm=noise_mm, sta_mm=sta_mm,
                                cameras=0, ghosts=0, dropout=0.0, shuffle=False, rng=seed)
    groups = {g: [truth.names[i] for i in truth.group_members(g)] for g in truth.group_names}
    model = markerset_from_trajectories(_labeled_trajectories(obs, truth.n_markers)[:n_cal], truth.names, groups,
                                        parents=dict(zip(truth.group_names, truth.group_parents)))
    return _Scene(placed=placed, model=model, session=session, n_calibration=n_cal)


def score_layout(layout: Layout, body=None, *, motion: str = LIBRARY, frames: int = 1000,
                 dropout: float = 0.2, ghosts: float = 5.0, noise_mm: float = 1.0, sta_mm: float = 5.0,
                 cameras: int = 8, seed: int = 0, tracking: bool = False, trajectories: bool = True,
                 skinning: str = "rigid", scene=None, online: bool = False, lag: int = 0,
                 occluded=None) -> dict:
    """Label simulated captures of ``layout`` and score them as ``labeler evaluate`` does.

    Parameters
    ----------
    layout : Layout
    body : body_models.mesh.Body, optional
        Default: the embedded body at the layout's recorded height.
    motion : str
        ``"library"`` (default), a synthetic motion name, or a BVH file.
    frames : int
    dropout : float
        Random dropout rate (bursts of several frames), on top of occlusion.
    ghosts : float
        Mean ghost points per frame (inside the body and stray reflections).
    noise_mm, sta_mm : float, mm
        Gaussian noise per coordinate; soft-tissue artifact amplitude.
    cameras : int
        Virtual cameras in a ring for self-occlusion (0: none); a marker is
        seen when at least 2 see it.
    seed : int
    tracking : bool
        Label with the tracking mode (previous frame first).
    trajectories : bool
        Agree the labels along trajectories after the per-frame search, as
        ``labeler evaluate`` does (default); ``False``: each frame on its own.
    skinning : {"rigid", "surface"}
        ``"rigid"`` (default): each marker moves with its segment, and skin motion
        is the soft-tissue artifact model (calibrated on the literature, larger
        near joints and on the thigh). ``"surface"``: markers are skinned with the
        body's linear-blend weights at their skin point; the MakeHuman rig's
        weights are made for good-looking meshes, not for skin-on-bone motion,
        and deform the pelvis and the ends of the limbs by tens of mm in large
        poses, so this is the harsher test.
    online : bool
        Score the causal labeler (:class:`labeler.online.OnlineLabeler`, the
        frames pushed one at a time) instead of the trial pass.
    lag : int
        With ``online``: the answer for frame t comes with frame t + lag.
    occluded : (T, M) bool, optional
        The camera occlusion of the scored frames, from a run of the same layout, body,
        motion, frames, seed and cameras (:func:`score_conditions` shares it between
        conditions): the ray casting is skipped, the answers are the same.

    Returns
    -------
    dict
        The keys of ``labeler evaluate --json`` (``accuracy``, ``precision``,
        ``recall``, ``f1``, ``frames_fully_correct``, ``wrong_label_rate``,
        ``ambiguous_rate``, ``missing_error_mm_median``, ``median_ms_per_frame``,
        ``p99_ms_per_frame``, ...) plus ``n_frames``, ``missing_rate`` (the
        fraction of marker samples not seen) and ``settings``; with
        ``trajectories``, also ``frame_independent``: the
        :data:`FRAME_INDEPENDENT_KEYS` of each frame's own answers (the same
        run before the trajectory pass), which show a layout's asymmetry
        without the help of the trial; and ``online``: the same keys of the
        causal labeler at lag 0 over the same run (what a live system gets).
    """
    return _score_layout(layout, body, motion=motion, frames=frames, dropout=dropout, ghosts=ghosts,
                         noise_mm=noise_mm, sta_mm=sta_mm, cameras=cameras, seed=seed, tracking=tracking,
                         trajectories=trajectories, skinning=skinning, scene=scene, online=online, lag=lag,
                         occluded=occluded)[0]


def _score_layout(layout, body, *, motion, frames, dropout, ghosts, noise_mm, sta_mm, cameras, seed, tracking,
                  trajectories, skinning, scene, online, lag, occluded, moving=None):
    """:func:`score_layout`, and the camera occlusion of its scored frames ``(T, M)`` bool."""
    for name, value, lo, hi in (("dropout", dropout, 0.0, 0.95), ("ghosts", ghosts, 0.0, 10000.0),
                                ("noise_mm", noise_mm, 0.0, 100.0), ("sta_mm", sta_mm, 0.0, 100.0)):
        if not (np.isfinite(value) and lo <= value <= hi):
            raise ScoringError(f"{name}: expected a number in [{lo:g}, {hi:g}], got {value}")
    if int(cameras) != cameras or cameras < 0:
        raise ScoringError(f"cameras: expected a non-negative integer, got {cameras}")
    if body is None:
        body = layout_body(layout)
    if scene is None:
        if skinning not in ("rigid", "surface"):
            raise ScoringError(f"skinning: expected 'rigid' or 'surface', got {skinning!r}")
        if moving is None:
            moving = scoring_motion(body, motion, frames=frames, rng=int(seed))
        scene = _scene(layout, body, moving, noise_mm=noise_mm, sta_mm=sta_mm, seed=int(seed), skinning=skinning)
    # the session's skin motion runs through the calibration frames; the scored part is delivered
    obs = simulate_observations(body, scene.placed, scene.session, noise_mm=noise_mm, sta_mm=sta_mm,
                                dropout=dropout, cameras=int(cameras) or None, ghosts=ghosts,
                                deliver_from=scene.n_calibration, occluded=occluded, rng=int(seed))
    labeler = Labeler(scene.model, tracking=tracking)
    # each motion of the library is labeled as the separate trial it is: linking across the jump from
    # one motion's last pose to the next one's first would join different markers' trajectories
    own, parts, live = [], [], []
    for a, b in _trials(motion, obs.n_frames):
        labeler.reset()
        own.append(labeler.label_trial(obs.points[a:b], trajectories=False))
        # the causal labeler searches as a live system does (only for the groups its tracks have not
        # confirmed, labeler.subset_search), so its answers and push times are those of a live run
        live.append(label_trial_online(labeler, obs.points[a:b]))
        if online:
            parts.append(live[-1] if lag == 0 else label_trial_online(labeler, obs.points[a:b], lag=lag))
        else:
            parts.append(labeler.agree_trajectories(obs.points[a:b], own[-1]) if trajectories else own[-1])

    def scored(results):
        return score_labels(obs.true_labels, np.concatenate([r.labels for r in results]),
                            n_markers=scene.model.n_markers, point_mask=obs.point_mask,
                            status=np.concatenate([r.status for r in results]),
                            positions=np.concatenate([r.positions for r in results]),
                            true_positions=obs.true_positions,
                            frame_ms=np.concatenate([r.elapsed_ms for r in results])).as_json_dict()

    out = scored(parts)
    live_score = out if online and lag == 0 else scored(live)
    out["online"] = {k: live_score[k] for k in FRAME_INDEPENDENT_KEYS}
    if trajectories:  # what the frames said on their own: the layout's asymmetry without the trial's help
        alone = scored(own)
        out["frame_independent"] = {k: alone[k] for k in FRAME_INDEPENDENT_KEYS}
    out["n_frames"] = int(obs.n_frames)
    out["missing_rate"] = float(1.0 - obs.visible.mean())
    out["settings"] = {"motion": str(motion), "frames": int(frames), "dropout": float(dropout),
                       "ghosts": float(ghosts), "noise_mm": float(noise_mm), "sta_mm": float(sta_mm),
                       "cameras": int(cameras), "seed": int(seed), "tracking": bool(tracking),
                       "trajectories": bool(trajectories), "online": bool(online), "lag": int(lag),
                       "skinning": skinning}
    return out, obs.occluded


def score_conditions(layout: Layout, body=None, conditions: Mapping[str, Mapping] | None = None, *,
                     motion: str = LIBRARY, frames: int = 1000, seed: int = 0, cameras: int = 8,
                     skinning: str = "rigid") -> dict:
    """:func:`score_layout` of one layout and seed at several conditions, sharing what they have in common.

    The conditions (``{name: {"dropout", "ghosts", "noise_mm", "sta_mm", ...}}``, default
    :data:`CONDITIONS`) differ in what the cameras deliver, not in where the body goes: the
    scored motion is drawn once and the camera occlusion ray cast once (the first
    condition's), which is about a quarter of a run. Each score is the one
    :func:`score_layout` gives for that condition alone.

    Returns
    -------
    dict of str -> dict
        Each condition's :func:`score_layout` result.
    """
    conditions = dict(CONDITIONS if conditions is None else conditions)
    if body is None:
        body = layout_body(layout)
    if skinning not in ("rigid", "surface"):
        raise ScoringError(f"skinning: expected 'rigid' or 'surface', got {skinning!r}")
    if int(frames) != frames or frames < 1:
        raise ScoringError(f"frames: expected a positive integer, got {frames}")
    moving = scoring_motion(body, motion, frames=frames, rng=int(seed))
    out, occluded = {}, None
    for name, settings in conditions.items():
        settings = {"dropout": 0.2, "ghosts": 5.0, "noise_mm": 1.0, "sta_mm": 5.0, "tracking": False,
                    "trajectories": True, "online": False, "lag": 0, **dict(settings)}
        out[name], occluded = _score_layout(layout, body, motion=motion, frames=frames, cameras=cameras,
                                            seed=int(seed), skinning=skinning, scene=None, occluded=occluded,
                                            moving=moving, **settings)
    return out


#: Default axes of :func:`robustness_curves`.
DEFAULT_AXES = {
    "dropout": (0.0, 0.1, 0.2, 0.3, 0.4),
    "ghosts": (0, 5, 10, 20, 40),
    "sta_mm": (0.0, 2.5, 5.0, 10.0, 15.0),
}


def robustness_curves(layouts: Mapping[str, Layout], body=None, *, axes: Mapping[str, Sequence] | None = None,
                      frames: int = 300, motion: str = LIBRARY, base: Mapping | None = None,
                      seed: int = 0, trajectories: bool = True, mode: str | None = None,
                      runner=None) -> dict:
    """Accuracy and wrong-label rate against dropout, ghost count and soft-tissue amplitude.

    Parameters
    ----------
    layouts : mapping of str -> Layout
        Layouts to compare (e.g. the optimized one and the symmetric baseline).
    body : Body, optional
    axes : mapping, optional
        Values swept per axis (:data:`DEFAULT_AXES`), the others held at ``base``.
    frames : int
        Frames per point of a curve.
    base : mapping, optional
        Settings held while one axis is swept (default dropout 0.2, ghosts 5,
        noise 1 mm, soft tissue 5 mm, 8 cameras).
    trajectories : bool
        As :func:`score_layout`: labels agreed along trajectories (default), or
        ``False``, each frame's own labels, where a layout's asymmetry shows most.
    mode : str, optional
        One of :data:`MODES`; overrides ``trajectories`` (``"online"``: the causal labeler's block).
    runner : layoutopt.tasks.TaskRunner, optional
        Each point of a curve is an independent scoring run (default: in this process).

    Returns
    -------
    dict
        ``{layout_name: {axis: {"x": [...], "accuracy": [...], "wrong_label_rate": [...],
        "f1": [...], "ambiguous_rate": [...]}}}`` (the format of :mod:`layoutopt.plots`).
    """
    axes = dict(DEFAULT_AXES if axes is None else axes)
    base = {"dropout": 0.2, "ghosts": 5.0, "noise_mm": 1.0, "sta_mm": 5.0, "cameras": 8, **(base or {})}
    if mode is None:
        mode = "trial" if trajectories else "frame_independent"
    if mode not in MODES:
        raise ScoringError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
    for axis in axes:
        if axis not in ("dropout", "ghosts", "sta_mm", "noise_mm"):
            raise ScoringError(f"axes: expected dropout, ghosts, sta_mm or noise_mm, got {axis!r}")
    if body is None:
        body = layout_body(next(iter(layouts.values())))
    tasks = []
    for name, layout in layouts.items():
        for axis, values in axes.items():
            for value in values:
                settings = dict(base, **{axis: value}, motion=motion, trajectories=mode != "frame_independent")
                tasks.append(ScoringTask(layout=layout, seed=int(seed), frames=int(frames),
                                         settings=tuple(settings.items()), tag=(name, axis, float(value))))
    if runner is None or getattr(runner, "client", None) is None:
        # in this process: the dropout and ghost points of a layout share one capture session (the
        # calibration and its model), as score_layout would build it for each of them
        runs, scenes = [], {}
        for task in tasks:
            name, axis, _ = task.tag
            settings = dict(task.settings)
            scene = None
            if axis not in ("sta_mm", "noise_mm"):
                if name not in scenes:
                    moving = scoring_motion(body, motion, frames=frames, rng=int(seed))
                    scenes[name] = _scene(task.layout, body, moving, noise_mm=settings["noise_mm"],
                                          sta_mm=settings["sta_mm"], seed=int(seed))
                scene = scenes[name]
            runs.append(score_layout(task.layout, body, frames=task.frames, seed=task.seed, scene=scene,
                                     **settings))
    else:
        runs = score_tasks(tasks, body, runner=runner)
    curves = {name: {axis: {"x": [], "accuracy": [], "wrong_label_rate": [], "f1": [], "ambiguous_rate": []}
                     for axis in axes} for name in layouts}
    for task, run in zip(tasks, runs):
        name, axis, value = task.tag
        block = run if mode in ("trial", "frame_independent") else mode_scores(run, mode)  # each frame alone:
        # scored with trajectories=False, whose top level is each frame's own labels
        row = curves[name][axis]
        row["x"].append(value)
        for key in ("accuracy", "wrong_label_rate", "f1", "ambiguous_rate"):
            row[key].append(float(block[key]))
    return curves


#: Scoring modes: labels agreed over the whole trial, the causal (online) labeler of
#: ``labeler.online`` (issue 12; its block of :func:`score_layout`), and each frame alone.
MODES = ("trial", "online", "frame_independent")

#: The conditions of the benchmark and of the design's shortlist: std and hard.
CONDITIONS = {
    "std": {"dropout": 0.2, "ghosts": 5.0, "noise_mm": 1.0, "sta_mm": 5.0},
    "hard": {"dropout": 0.3, "ghosts": 10.0, "noise_mm": 1.0, "sta_mm": 10.0},
}


#: The modes :func:`score_layout` scores: every score has the causal labeler's ``online`` block
#: (lag 0, the same run); :func:`causal_mode_available` reads this.
SCORED_MODES = ("trial", "online", "frame_independent")


def causal_mode_available() -> bool:
    """Whether :func:`score_layout` scores the causal (online) labeler, so curves and shortlists can use it."""
    return "online" in SCORED_MODES


def mode_scores(score: dict, mode: str) -> dict:
    """The block of a :func:`score_layout` result that scores ``mode`` (one of :data:`MODES`).

    ``"trial"``: the top level (labels agreed along trajectories); ``"frame_independent"``:
    each frame's own labels; ``"online"``: the ``online`` block the causal labeler adds.

    Raises
    ------
    ScoringError
        The mode is unknown, or the result has no block for it (no causal labeler).
    """
    if mode not in MODES:
        raise ScoringError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
    if mode == "trial":
        return score
    block = score.get(mode)
    if not isinstance(block, dict):
        raise ScoringError(f"mode {mode!r}: expected a {mode!r} block in the score, got none "
                           + ("(the causal labeler, labeler.online, is not available)" if mode == "online" else
                              "(score with trajectories=True)"))
    return block


@dataclass(frozen=True)
class ScoringTask:
    """One independent scoring run: a layout, a seed, the simulation settings (see :func:`score_layout`)."""

    layout: Layout
    seed: int
    frames: int = 1000
    settings: tuple = ()
    tag: tuple = ()


def run_scoring_task(body, task: ScoringTask) -> dict:
    """:func:`score_layout` of one :class:`ScoringTask` on ``body`` (module level, so it pickles to workers)."""
    return score_layout(task.layout, body, frames=task.frames, seed=task.seed, **dict(task.settings))


def score_tasks(tasks: Sequence[ScoringTask], body, *, runner=None, on_done=None) -> list:
    """Run scoring tasks, serially or on a :class:`layoutopt.tasks.TaskRunner`; results in task order."""
    if runner is None:
        runner = TaskRunner(workers=0)
    return runner.map(run_scoring_task, list(tasks), shared=body, on_done=on_done)


@dataclass(frozen=True)
class ConditionsTask:
    """One independent scoring run of a layout and seed at several conditions (:func:`score_conditions`).

    ``conditions`` is ``((name, ((key, value), ...)), ...)``, hashable and in order.
    """

    layout: Layout
    seed: int
    frames: int = 1000
    conditions: tuple = ()
    tag: tuple = ()


def run_conditions_task(body, task: ConditionsTask) -> dict:
    """:func:`score_conditions` of one :class:`ConditionsTask` on ``body``: ``{condition: score}``."""
    return score_conditions(task.layout, body, {name: dict(s) for name, s in task.conditions},
                            frames=task.frames, seed=task.seed)


def score_condition_tasks(tasks: Sequence[ConditionsTask], body, *, runner=None, on_done=None) -> list:
    """Run :class:`ConditionsTask` runs, serially or on a :class:`layoutopt.tasks.TaskRunner`; in task order."""
    if runner is None:
        runner = TaskRunner(workers=0)
    return runner.map(run_conditions_task, list(tasks), shared=body, on_done=on_done)
