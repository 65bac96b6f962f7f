"""The observation model: what a capture system delivers from the true marker positions.

One model, used by the body simulation (:func:`labeler.simulation.simulate_observations`,
what ``layoutopt score`` labels) and by the corruption of a recorded, labeled trial
(:func:`labeler.evaluate.corrupt_points`, what ``labeler evaluate`` labels). Its effects,
each drawn from its own random stream (:func:`observation_streams`: switching one effect
off leaves the others unchanged for the same seed):

- **soft-tissue artifact** (:func:`soft_tissue`, ``sta_mm``): smooth and pose dependent,
  from the joint rotations of a posed skeleton (the simulation only: a recorded trial
  carries its own);
- **burst dropout** (:func:`burst_dropout`, ``dropout``): a two-state Markov chain per
  marker; the stationary share of dropped samples is ``dropout``, each marker's bursts are
  geometric with a mean length drawn uniform in ``burst_frames`` (default
  :data:`BURST_FRAMES`);
- **occlusion** (:func:`occlusion_mask`): a marker is hidden when fewer than
  ``min_cameras`` cameras of a :class:`labeler.cameras.CameraRing` see it past the posed
  body (the simulation only: a recorded trial's gaps are its own occlusion);
- **Gaussian noise** (``noise_mm``) on every coordinate of every delivered point;
- **ghosts** (``ghosts``): a Poisson number per frame of mean ``ghosts``; a share
  ``ghosts_inside_fraction`` (default :data:`GHOSTS_INSIDE_FRACTION`) near the body,
  the rest stray reflections, half uniform in the capture volume (the area the subject
  sweeps, widened by 1 m on every side, from the floor to 2.5 m) and half within 20 mm of
  the floor. Near the body means inside the posed body (10..60 mm under the skin, as SOMA
  simulates them) when a body is known (the simulation passes its sampler,
  ``inside_ghosts``), and uniform in the bounding box of the frame's points for a recorded
  trial;
- **shuffling** of each frame's points (their truth permuted alike).

:func:`observe` applies dropout, occlusion, noise, ghosts and shuffling to true positions
and returns :class:`Observations`, the one record of simulated camera output with its
ground truth.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np
from scipy.ndimage import gaussian_filter1d

from body_models.skinning import skin_points
from labeler.cameras import SimulationError, cluster_mesh, count_seeing_cameras

__all__ = [
    "BURST_FRAMES",
    "GHOSTS_INSIDE_FRACTION",
    "STA_SEGMENT_SCALE",
    "ObservationStreams",
    "Observations",
    "burst_dropout",
    "ghost_counts",
    "ghosts_in_boxes",
    "ghosts_stray",
    "observation_streams",
    "observe",
    "occlusion_mask",
    "soft_tissue",
]

_log = logging.getLogger(__name__)

BURST_FRAMES = (3.0, 15.0)
"""Default range (frames) of each marker's mean dropout-burst length (drawn uniform in it)."""

GHOSTS_INSIDE_FRACTION = 0.5
"""Default share of the ghosts near (inside) the body; the rest are stray reflections."""

STA_SEGMENT_SCALE = {
    "head": 0.3,
    "thorax": 0.8,
    "pelvis": 0.8,
    "upperarm_l": 1.0,
    "upperarm_r": 1.0,
    "forearm_l": 0.8,
    "forearm_r": 0.8,
    "thigh_l": 2.5,
    "thigh_r": 2.5,
    "shank_l": 0.8,
    "shank_r": 0.8,
    "foot_l": 0.8,
    "foot_r": 0.8,
}
"""Relative soft-tissue artifact amplitude of each segment (1.0 for others)."""

_STA_JOINT_SCALE_MM = 120.0  # decay of a joint's influence on a marker's STA
_STA_NEAR_JOINT_MM = 100.0  # width of the amplitude boost near a joint centre
_STA_CUTOFF_HZ = 0.5  # low-pass cut-off of the random STA component
_STA_POSE_SHARE = 0.8  # amplitude share of the pose-dependent component
_STA_SHARED_VARIANCE = 0.5  # variance share common to the markers of a segment
_STRAY_MARGIN_MM = 1000.0
_STRAY_TOP_MM = 2500.0
_FLOOR_BAND_MM = 20.0


def _fail(what: str, expected: str, got) -> None:
    raise SimulationError(f"{what}: expected {expected}, got {got}")


@dataclass(frozen=True, eq=False)
class Observations:
    """Camera output (simulated or corrupted) with its ground truth.

    Parameters
    ----------
    points : (T, K, 3) float64, mm
        Observed points of each frame, in random order when shuffled; rows
        after a frame's last point are NaN.
    true_labels : (T, K) int64
        Marker index of each point; -1 for a ghost, a point of no marker or a
        NaN padding row.
    true_positions : (T, M, 3) float64, mm
        Where the markers physically are (no measurement noise), seen or not;
        NaN where not known (a gap of a recorded trial).
    visible : (T, M) bool
        Marker delivered in the frame (known, not dropped, not occluded).
    occluded : (T, M) bool
        Marker hidden from the cameras by the body (fewer than
        ``min_cameras`` see it); all False for a recorded trial.
    rate_hz : float, Hz
        Frame rate (NaN when not known).
    """

    points: np.ndarray
    true_labels: np.ndarray
    true_positions: np.ndarray
    visible: np.ndarray
    occluded: np.ndarray
    rate_hz: float

    @property
    def n_frames(self) -> int:
        """Number of frames T."""
        return self.points.shape[0]

    @property
    def n_markers(self) -> int:
        """Number of markers M."""
        return self.true_positions.shape[1]

    @property
    def point_mask(self) -> np.ndarray:
        """(T, K) bool: which rows of ``points`` hold a point (not NaN padding)."""
        return ~np.isnan(self.points[..., 0])


class ObservationStreams(NamedTuple):
    """The independent random streams of the model's effects (:func:`observation_streams`)."""

    soft_tissue: np.random.Generator
    dropout: np.random.Generator
    noise: np.random.Generator
    ghosts: np.random.Generator
    shuffle: np.random.Generator


def observation_streams(rng=None) -> ObservationStreams:
    """Spawn the five streams of the model from ``rng``.

    Parameters
    ----------
    rng : numpy.random.Generator, int, None or ObservationStreams
        An :class:`ObservationStreams` is returned as it is.

    Examples
    --------
    >>> a, b = observation_streams(0), observation_streams(0)
    >>> float(a.dropout.random()) == float(b.dropout.random())
    True
    """
    if isinstance(rng, ObservationStreams):
        return rng
    if rng is None or isinstance(rng, (np.random.Generator, int, np.integer)) and not isinstance(rng, bool):
        return ObservationStreams(*np.random.default_rng(rng).spawn(5))
    _fail("rng", "a numpy Generator, an int seed or None", type(rng).__name__)


def _number(name: str, value, lo: float = 0.0, hi: float = np.inf) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        x = np.nan
    if not (np.isfinite(x) and lo <= x <= hi):
        _fail(name, f"a finite number in [{lo}, {hi}]", repr(value))
    return x


def _burst_range(burst_frames) -> tuple[float, float]:
    bf = np.asarray(burst_frames, dtype=np.float64)
    if bf.shape != (2,) or not np.all(np.isfinite(bf)) or not 1 <= bf[0] <= bf[1]:
        _fail("burst_frames", "(low, high) mean burst lengths with 1 <= low <= high", burst_frames)
    return float(bf[0]), float(bf[1])


def burst_dropout(n_frames: int, n_markers: int, rate: float, burst_frames=BURST_FRAMES, *, rng=None) -> np.ndarray:
    """Dropped mask (T, M), True = dropped: a two-state Markov chain per marker.

    Each marker's mean burst length ``b`` is drawn uniform in ``burst_frames``;
    a burst ends with probability ``1 / b`` per frame (geometric lengths of
    mean ``b``) and one starts with probability ``rate / (1 - rate) / b``, so
    the stationary share of dropped samples is ``rate``. The first frame is
    drawn from the stationary law. Where ``rate`` is too high for bursts that
    short (a start probability above 1), a burst starts in every seen frame and
    the bursts are lengthened to keep the rate (mean ``rate / (1 - rate)``).

    Parameters
    ----------
    n_frames, n_markers : int
    rate : float in [0, 1]
    burst_frames : (2,) float, frames
        Range of the markers' mean burst lengths, ``1 <= low <= high``.
    rng : numpy.random.Generator, int or None

    Returns
    -------
    (T, M) bool

    Examples
    --------
    >>> drop = burst_dropout(20000, 4, 0.2, (5, 5), rng=0)
    >>> drop.shape, bool(abs(drop.mean() - 0.2) < 0.02)
    ((20000, 4), True)
    """
    gen = np.random.default_rng(rng)
    rate = _number("dropout", rate, 0.0, 1.0)
    lo, hi = _burst_range(burst_frames)
    n_frames, m = int(n_frames), int(n_markers)
    if rate == 0 or m == 0 or n_frames == 0:
        return np.zeros((n_frames, m), dtype=bool)
    if rate == 1:
        return np.ones((n_frames, m), dtype=bool)
    mean_burst = gen.uniform(lo, hi, size=m)
    p_end = 1.0 / mean_burst
    p_start = rate / (1.0 - rate) * p_end
    over = p_start > 1
    if np.any(over):  # bursts too short for this rate: lengthen them
        p_start[over] = 1.0
        p_end[over] = (1.0 - rate) / rate
    u = gen.random((n_frames, m))
    missing = np.empty((n_frames, m), dtype=bool)
    state = gen.random(m) < rate
    for t in range(n_frames):
        state = np.where(state, u[t] >= p_end, u[t] < p_start)
        missing[t] = state
    return missing


def ghost_counts(n_frames: int, mean: float, inside_fraction: float = GHOSTS_INSIDE_FRACTION, *,
                 rng=None) -> tuple[np.ndarray, np.ndarray]:
    """Ghosts of each frame: Poisson of mean ``mean``, each near the body with probability ``inside_fraction``.

    Returns
    -------
    count : (T,) int64
        Ghost points in each frame.
    inside : (T,) int64
        How many of them are near (inside) the body; ``count - inside`` are stray.

    Examples
    --------
    >>> count, inside = ghost_counts(50000, 3.0, 0.5, rng=0)
    >>> bool(abs(count.mean() - 3) < 0.05 and abs(count.var() - 3) < 0.1), bool(abs(inside.sum() / count.sum() - 0.5) < 0.01)
    (True, True)
    """
    gen = np.random.default_rng(rng)
    mean = _number("ghosts", mean)
    share = _number("ghosts_inside_fraction", inside_fraction, 0.0, 1.0)
    if mean == 0:
        zero = np.zeros(int(n_frames), dtype=np.int64)
        return zero, zero.copy()
    count = gen.poisson(mean, size=int(n_frames)).astype(np.int64)
    return count, gen.binomial(count, share).astype(np.int64)


def ghosts_stray(low, high, n: int, *, rng=None) -> np.ndarray:
    """Stray reflections: half uniform in the capture volume (floor to 2.5 m), half near the floor: (n, 3) mm.

    Parameters
    ----------
    low, high : (2,) float, mm
        The horizontal extent of the capture volume.
    n : int
    rng : numpy.random.Generator, int or None
    """
    gen = np.random.default_rng(rng)
    xy = gen.uniform(low, high, size=(int(n), 2))
    floor = gen.random(int(n)) < 0.5
    z = np.where(floor, gen.uniform(0, _FLOOR_BAND_MM, size=int(n)), gen.uniform(0, _STRAY_TOP_MM, size=int(n)))
    return np.column_stack([xy, z])


def ghosts_in_boxes(points, frame_index, *, rng=None) -> np.ndarray:
    """Ghosts near the body of a recorded trial: uniform in the bounding box of their frame's points.

    Parameters
    ----------
    points : (T, N, 3) float, mm
        The frames' points (NaN rows ignored); a frame without any takes the
        box of the whole trial (or a 1 m cube at the origin when it has none).
    frame_index : (P,) int
        The frame of each ghost.
    rng : numpy.random.Generator, int or None

    Returns
    -------
    (P, 3) float64, mm
    """
    gen = np.random.default_rng(rng)
    x = np.asarray(points, dtype=np.float64)
    frame_index = np.asarray(frame_index, dtype=np.int64)
    finite = np.all(np.isfinite(x), axis=2)
    if np.any(finite):
        all_lo, all_hi = x[finite].min(axis=0), x[finite].max(axis=0)
    else:
        all_lo, all_hi = np.zeros(3), np.full(3, 1000.0)
    if x.shape[1]:
        lo = np.min(np.where(finite[..., None], x, np.inf), axis=1)
        hi = np.max(np.where(finite[..., None], x, -np.inf), axis=1)
    else:
        lo = hi = np.zeros((x.shape[0], 3))
    empty = ~np.any(finite, axis=1)
    lo, hi = np.where(empty[:, None], all_lo, lo), np.where(empty[:, None], all_hi, hi)
    lo_g, hi_g = lo[frame_index], hi[frame_index]
    return lo_g + gen.random((len(frame_index), 3)) * (hi_g - lo_g)


def _skin(transforms, rest, points, skin_index, skin_weight) -> np.ndarray:
    return np.asarray(skin_points(transforms, rest, points, skin_index, skin_weight), dtype=np.float64)


def _joint_rotations(transforms: np.ndarray, rest: np.ndarray, parents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``R - I`` of every non-root joint's rotation R relative to rest: (T, J, 9), and the child segments (J,).

    For small rotations it is the skew matrix of the rotation vector (rad); unlike the rotation
    vector it is smooth and bounded over all rotations (a rotation vector flips by 2 pi when a
    shoulder passes 180 degrees, and would make the skin jump).
    """
    child = np.flatnonzero(parents >= 0)
    if child.size == 0:
        return np.zeros((transforms.shape[0], 0, 9)), child
    par = parents[child]
    rel = np.einsum("tjki,tjkl->tjil", transforms[:, par, :3, :3], transforms[:, child, :3, :3])
    rel0 = np.einsum("jki,jkl->jil", rest[par, :3, :3], rest[child, :3, :3])
    delta = np.einsum("jki,tjkl->tjil", rel0, rel)
    t, j = delta.shape[:2]
    return (delta - np.eye(3)).reshape(t, j, 9), child


def soft_tissue(transforms, rest, parents, segment_names, extra_joints, placed, sta_mm, rate_hz, *, rng=None) -> np.ndarray:
    """Soft-tissue displacement of every marker, world frame: (T, M, 3) mm.

    The model is described in :mod:`labeler.simulation` (a random linear map of the
    rotations of the joints near each marker, plus a slow random component; half of the
    variance shared by the markers of a segment), scaled so that the median over markers
    of the RMS displacement is ``sta_mm``. ``transforms`` (T, S, 4, 4) and ``rest``
    (S, 4, 4) are world-from-segment (mm), ``parents`` (S,) the segment tree, ``placed`` a
    :class:`labeler.simulation.PlacedMarkers`.

    ``extra_joints`` (E, 3) mm: joint centres with no skeleton segment of
    their own (the wrists), used only for the amplitude near joints.
    """
    rng = np.random.default_rng(rng)
    n_frames, m = transforms.shape[0], placed.n_markers
    if sta_mm == 0 or m == 0:
        return np.zeros((n_frames, m, 3))
    angles, child = _joint_rotations(transforms, rest, parents)  # (T, J, 9)
    joint_centres = rest[child, :3, 3]  # proximal joint centre of each child segment
    pos = np.asarray(placed.rest_positions)
    dist = np.linalg.norm(pos[:, None, :] - joint_centres[None], axis=2)  # (M, J)
    weight = np.exp(-dist / _STA_JOINT_SCALE_MM)
    weight /= np.maximum(weight.sum(axis=1, keepdims=True), 1e-300)
    all_joints = np.concatenate([joint_centres, np.asarray(extra_joints, dtype=np.float64).reshape(-1, 3)])
    near = np.linalg.norm(pos[:, None, :] - all_joints[None], axis=2).min(axis=1) if len(all_joints) else np.full(m, np.inf)
    seg = np.asarray(placed.segment_index)
    n_seg = transforms.shape[1]
    sigma = rate_hz / (2 * np.pi * _STA_CUTOFF_HZ)
    pad = int(np.ceil(4 * sigma))

    def field(maps, white):
        """Unit-RMS mix of a pose-dependent and a slow random field for every marker: (T, M, 3)."""
        pose = np.einsum("mj,mjab,tjb->tma", weight, maps, angles)
        scale = np.median(np.sqrt(np.mean(np.sum(pose**2, axis=2), axis=0)))
        pose = pose / scale if scale > 0 else np.zeros_like(pose)
        slow = gaussian_filter1d(white, sigma, axis=0, mode="wrap")[pad : pad + n_frames]
        slow /= np.maximum(np.median(np.sqrt(np.mean(np.sum(slow**2, axis=2), axis=0))), 1e-300)
        share = _STA_POSE_SHARE if scale > 0 else 0.0
        return share * pose + np.sqrt(1 - share**2) * slow

    # mm per unit of R - I (mm per rad for small rotations) and white noise: per marker (deformation)
    # and per segment (shared)
    own = field(rng.standard_normal((m, child.size, 3, 9)), rng.standard_normal((n_frames + 2 * pad, m, 3)))
    shared = field(
        rng.standard_normal((n_seg, child.size, 3, 9))[seg], rng.standard_normal((n_frames + 2 * pad, n_seg, 3))[:, seg]
    )
    local = np.sqrt(_STA_SHARED_VARIANCE) * shared + np.sqrt(1 - _STA_SHARED_VARIANCE) * own
    seg_scale = np.array([STA_SEGMENT_SCALE.get(segment_names[s], 1.0) for s in placed.segment_index])
    amplitude = seg_scale * (1.0 + np.exp(-((near / _STA_NEAR_JOINT_MM) ** 2)))
    local *= amplitude[None, :, None]
    world = np.einsum("tmij,tmj->tmi", transforms[:, placed.segment_index, :3, :3], local)
    rms = np.sqrt(np.mean(np.sum(world**2, axis=2), axis=0))
    return world * (sta_mm / np.median(rms))


def occlusion_mask(body, transforms, rest, positions, normals, ring, centre_xy, min_cameras: int = 2, every: int = 1,
                   cell_mm: float = 30.0) -> np.ndarray:
    """Occluded mask (T, M): fewer than ``min_cameras`` cameras of ``ring`` see the marker.

    ``positions`` (T, M, 3) mm and ``normals`` (T, M, 3) are the markers and their outward
    skin normals; the body (``vertices``, ``faces``, skin weights) is posed by ``transforms``
    (T, S, 4, 4) from ``rest`` (S, 4, 4), clustered to ``cell_mm`` cells
    (:func:`labeler.cameras.cluster_mesh`), and ray cast every ``every``-th frame (and the
    last one), the camera counts interpolated in between. ``centre_xy`` (2,) mm centres the ring.
    """
    n_frames, m = positions.shape[:2]
    skin_index = np.asarray(body.skin_index)
    skin_weight = np.asarray(body.skin_weight)
    dominant = skin_index[np.arange(len(skin_index)), np.argmax(skin_weight, axis=1)]
    occ = cluster_mesh(body.vertices, body.faces, dominant, cell_mm=cell_mm)
    rest_v = np.asarray(body.vertices, dtype=np.float64)[occ.vertex_index]
    cams = ring.positions_mm(centre_xy)
    keys = np.arange(0, n_frames, every)
    if keys[-1] != n_frames - 1:
        keys = np.append(keys, n_frames - 1)
    counts = np.zeros((len(keys), m))
    chunk = 100
    started = time.perf_counter()
    for c0 in range(0, len(keys), chunk):
        kk = keys[c0 : c0 + chunk]
        posed = _skin(transforms[kk], rest, rest_v, skin_index[occ.vertex_index], skin_weight[occ.vertex_index])
        for i, t in enumerate(kk):
            counts[c0 + i] = count_seeing_cameras(
                posed[i], occ.faces, positions[t], normals[t], cams, max_view_angle_deg=ring.max_view_angle_deg
            )
    _log.debug("occlusion: %d key frames, %d faces, %.2f s", len(keys), occ.n_faces, time.perf_counter() - started)
    if len(keys) == n_frames:
        full = counts
    else:
        frames = np.arange(n_frames)
        full = np.stack([np.interp(frames, keys, counts[:, j]) for j in range(m)], axis=1)
    return full < min_cameras - 0.5




def observe(
    true_positions,
    *,
    occluded=None,
    extra_points=None,
    dropout: float = 0.0,
    burst_frames=BURST_FRAMES,
    noise_mm: float = 0.0,
    ghosts: float = 0.0,
    ghosts_inside_fraction: float = GHOSTS_INSIDE_FRACTION,
    inside_ghosts: Callable | None = None,
    stray_xy=None,
    shuffle: bool = True,
    rate_hz: float = np.nan,
    rng=None,
) -> Observations:
    """What the cameras deliver from true marker positions: dropout, occlusion, noise, ghosts, shuffling.

    Parameters
    ----------
    true_positions : (T, M, 3) float, mm
        Where the markers are in every frame; NaN where not known (a gap of a
        recorded trial: never delivered).
    occluded : (T, M) bool, optional
        Markers hidden from the cameras (:func:`occlusion_mask`); default none.
    extra_points : (T, E, 3) float, mm, optional
        Points delivered as they are (with noise, never dropped) that are no
        marker (truth -1): the points of a recorded trial outside every group.
    dropout : float in [0, 1]
        Stationary share of the marker samples dropped in bursts
        (:func:`burst_dropout`), on top of occlusion and gaps.
    burst_frames : (2,) float, frames
        Range of the markers' mean burst lengths.
    noise_mm : float, mm
        Standard deviation of the Gaussian noise of each delivered coordinate.
    ghosts : float
        Mean ghost points per frame (Poisson, :func:`ghost_counts`).
    ghosts_inside_fraction : float in [0, 1]
        Share of the ghosts near the body; the rest are stray reflections
        (:func:`ghosts_stray`).
    inside_ghosts : callable, optional
        ``inside_ghosts(frame_index (P,), rng) -> (P, 3)``: ghosts inside the
        posed body. Default (no body): :func:`ghosts_in_boxes` over the frame's
        delivered points.
    stray_xy : ((2,), (2,)) float, mm, optional
        Horizontal extent of the capture volume of the stray ghosts; default
        the extent of the true positions (and extra points), widened by 1 m.
    shuffle : bool
        Shuffle each frame's points (the truth permuted alike); otherwise the
        visible markers in index order, then the extra points, then the ghosts.
    rate_hz : float, Hz
        Recorded in the result.
    rng : numpy.random.Generator, int, None or ObservationStreams
        The streams are spawned as :func:`observation_streams` does.

    Returns
    -------
    Observations

    Examples
    --------
    >>> x = np.zeros((100, 4, 3)) + np.arange(4)[:, None] * 100.0
    >>> obs = observe(x, dropout=0.25, ghosts=2.0, noise_mm=0.5, rng=0)
    >>> obs.points.shape[0], obs.true_positions.shape, obs.visible.shape
    (100, (100, 4, 3), (100, 4))
    """
    streams = observation_streams(rng)
    x = np.asarray(true_positions, dtype=np.float64)
    if x.ndim != 3 or x.shape[2] != 3:
        _fail("true_positions", "shape (T, M, 3)", f"shape {x.shape}")
    n_frames, m = x.shape[:2]
    noise = _number("noise_mm", noise_mm)
    drop = _number("dropout", dropout, 0.0, 1.0)
    _burst_range(burst_frames)
    if occluded is None:
        occ = np.zeros((n_frames, m), dtype=bool)
    else:
        occ = np.asarray(occluded, dtype=bool)
        if occ.shape != (n_frames, m):
            _fail("occluded", f"shape {(n_frames, m)}", f"shape {occ.shape}")
    if extra_points is None:
        extra = np.zeros((n_frames, 0, 3))
    else:
        extra = np.asarray(extra_points, dtype=np.float64)
        if extra.ndim != 3 or extra.shape[0] != n_frames or extra.shape[2] != 3:
            _fail("extra_points", f"shape ({n_frames}, E, 3)", f"shape {extra.shape}")
    known = np.all(np.isfinite(x), axis=2)
    extra_seen = np.all(np.isfinite(extra), axis=2)
    visible = known & ~occ & ~burst_dropout(n_frames, m, drop, burst_frames, rng=streams.dropout)
    noisy = x + noise * streams.noise.standard_normal(x.shape)

    # ghosts: count per frame, then positions
    count, inside = ghost_counts(n_frames, ghosts, ghosts_inside_fraction, rng=streams.ghosts)
    frame_in = np.repeat(np.arange(n_frames), inside)
    frame_out = np.repeat(np.arange(n_frames), count - inside)
    if inside_ghosts is not None:
        ghost_in = np.asarray(inside_ghosts(frame_in, streams.ghosts), dtype=np.float64).reshape(-1, 3)
    else:
        delivered = np.concatenate([np.where(visible[..., None], x, np.nan), extra], axis=1)
        ghost_in = ghosts_in_boxes(delivered, frame_in, rng=streams.ghosts)
    if stray_xy is None:
        both = np.concatenate([x[known], extra[extra_seen]])
        centre_lo, centre_hi = (both[:, :2].min(axis=0), both[:, :2].max(axis=0)) if len(both) else (np.zeros(2),) * 2
        low, high = centre_lo - _STRAY_MARGIN_MM, centre_hi + _STRAY_MARGIN_MM
    else:
        low, high = (np.asarray(v, dtype=np.float64).reshape(2) for v in stray_xy)
    ghost_out = ghosts_stray(low, high, len(frame_out), rng=streams.ghosts)
    ghost_pts = np.concatenate([ghost_in, ghost_out]) + noise * streams.noise.standard_normal((len(frame_in) + len(frame_out), 3))
    if extra.shape[1]:
        extra = extra + noise * streams.noise.standard_normal(extra.shape)
    ghost_frame = np.concatenate([frame_in, frame_out])
    order = np.argsort(ghost_frame, kind="stable")
    ghost_pts, ghost_frame = ghost_pts[order], ghost_frame[order]
    ghost_start = np.searchsorted(ghost_frame, np.arange(n_frames + 1))

    n_points = visible.sum(axis=1) + extra_seen.sum(axis=1) + count
    k = int(n_points.max()) if n_frames else 0
    points = np.full((n_frames, k, 3), np.nan)
    labels = np.full((n_frames, k), -1, dtype=np.int64)
    for t in range(n_frames):
        idx = np.flatnonzero(visible[t])
        frame_pts = np.concatenate([noisy[t, idx], extra[t, extra_seen[t]], ghost_pts[ghost_start[t] : ghost_start[t + 1]]])
        frame_lab = np.concatenate([idx, np.full(len(frame_pts) - len(idx), -1, dtype=np.int64)])
        if shuffle:
            perm = streams.shuffle.permutation(len(frame_lab))
            frame_pts, frame_lab = frame_pts[perm], frame_lab[perm]
        points[t, : len(frame_lab)] = frame_pts
        labels[t, : len(frame_lab)] = frame_lab
    return Observations(points=points, true_labels=labels, true_positions=x, visible=visible, occluded=occ,
                        rate_hz=float(rate_hz))
