"""Observation simulation: what the cameras deliver from markers on a moving body.

From a marker set placed on a :class:`body_models.mesh.Body` and a
:class:`body_models.motion.Motion` (or segment transforms), produce the
unlabelled points of every frame, with the ground truth kept:

1. :func:`place_markers` puts each marker on the rest mesh and gives it skin
   weights, so markers near joints move the way skin does.
2. :func:`simulate_observations` poses the markers and applies the
   observation model of :mod:`labeler.observations` (the one model, also used
   by ``labeler evaluate`` on recorded trials), each effect from its own random
   stream (switching one effect off leaves the others unchanged for the same
   seed):

   - a soft-tissue artifact (``sta_mm``), smooth and pose dependent;
   - dropout (``dropout``): bursts from a two-state Markov chain per marker;
   - self-occlusion seen from a ring of virtual cameras (``cameras``,
     :mod:`labeler.cameras`);
   - Gaussian measurement noise (``noise_mm``);
   - ghost points (``ghosts``, Poisson per frame): inside the body, as SOMA
     simulates them (this module's sampler, from the posed mesh), and stray
     reflections in the capture volume and on the floor;
   - the points of each frame shuffled.

Design decisions
----------------
- ``true_positions`` are where the markers physically are: skinned and
  displaced by the soft-tissue artifact, without measurement noise, for
  every marker in every frame (seen or not).
- ``dropout`` is the stationary rate of the random (burst) dropout alone;
  occlusion hides markers on top of it, so the total missing rate is higher
  (see ``Observations.occluded``).
- Soft-tissue artifact model. For each marker, a random linear map of the
  rotations of the joints near it (weights ``exp(-d / 120 mm)`` over
  joint-centre distances ``d``), plus a random
  component low-pass filtered at 0.5 Hz. A joint's rotation R relative to
  rest enters as the 9 entries of ``R - I``: for small rotations the skew
  matrix of the rotation vector (so the map is in mm per rad), and smooth and bounded over
  all rotations, so the skin neither jumps (a rotation vector flips by 2 pi
  when a shoulder passes 180 degrees) nor slides without end in large
  poses. Displacements are in the marker's
  segment frame, so they move with it. Half of the variance is common to
  the markers of a segment (the skin envelope moving as a whole, the larger,
  "rigid" part of STA), half is each marker's own (cluster deformation).
  The amplitude of a marker is
  ``STA_SEGMENT_SCALE[segment] * (1 + exp(-(d_near / 100 mm)^2))``, larger
  on the thigh and near joints (Cappozzo et al. 1996; Leardini et al. 2005:
  thigh skin markers move 10-30 mm, cluster deformation 4-16 mm; shank and
  bony landmarks less; the head almost not). The whole field is finally
  scaled so that the median over markers of the per-marker RMS displacement
  ``sqrt(mean_t |d_t|^2)`` over the simulated frames is ``sta_mm``.
  The rest pose has no pose-dependent displacement. With ``sta_mm=5`` on the
  default body walking, thigh markers move about 9 mm RMS and thigh marker
  distances change by up to about 15 mm; head markers about 1 mm.
- Ghosts inside the body are points on the rest skin pushed inward by
  10..60 mm (at most 45 % of the local thickness along the inward normal),
  skinned with the surface point's weights. Stray reflections are uniform in
  the box the body sweeps, widened by 1 m, from the floor to 2.5 m (half of
  them), or within 20 mm of the floor (the other half).
- Padding rows of ``points`` (frames with fewer than K points) are NaN with
  ``true_labels`` -1, and come after the frame's real points.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import trimesh

from body_models.meshqueries import body_mesh, cast_rays, closest_points, surface_normals
from body_models.skeleton import forward_kinematics
from body_models.skinning import skin_points, surface_skin_weights
from labeler.cameras import CameraRing, SimulationError, _fail
from labeler.observations import (
    BURST_FRAMES,
    GHOSTS_INSIDE_FRACTION,
    STA_SEGMENT_SCALE,
    Observations,
    observation_streams,
    observe,
    occlusion_mask,
    soft_tissue,
)

__all__ = [
    "CameraRing",
    "Observations",
    "PlacedMarkers",
    "STA_SEGMENT_SCALE",
    "SimulationError",
    "place_markers",
    "simulate_from_transforms",
    "simulate_observations",
]

_log = logging.getLogger(__name__)

_GHOST_DEPTH_MM = (10.0, 60.0)
_GHOST_MAX_THICKNESS_FRACTION = 0.45
_STRAY_MARGIN_MM = 1000.0


@dataclass(frozen=True, eq=False)
class PlacedMarkers:
    """A marker set placed on a body in its rest pose.

    Parameters
    ----------
    names : (M,) tuple of str
        Marker names (of the marker set).
    segment_index : (M,) int64
        Skeleton segment of each marker's group.
    rest_positions : (M, 3) float64, mm
        Marker centres in the world, rest pose.
    normals : (M, 3) float64
        Unit outward skin normal at the closest skin point, rest pose.
    skin_index : (M, 4) int64
        Skeleton segments influencing each marker, largest weight first; -1
        in unused slots.
    skin_weight : (M, 4) float64
        Their weights (rows sum to 1; 0 in unused slots).
    """

    names: tuple
    segment_index: np.ndarray
    rest_positions: np.ndarray
    normals: np.ndarray
    skin_index: np.ndarray
    skin_weight: np.ndarray

    @property
    def n_markers(self) -> int:
        """Number of markers M."""
        return len(self.names)

    @property
    def segment_weight(self) -> np.ndarray:
        """(M,) float64: each marker's skin weight on its own group's segment.

        1 for a marker that moves rigidly with its group; less where the skin
        also follows a neighbouring segment (such markers deform their group
        even without soft-tissue artifact).
        """
        own = np.asarray(self.skin_index) == np.asarray(self.segment_index)[:, None]
        return np.sum(np.where(own, self.skin_weight, 0.0), axis=1)


def _number(name: str, value, lo: float = 0.0, hi: float = np.inf) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        x = np.nan
    if not (np.isfinite(x) and lo <= x <= hi):
        _fail(name, f"a finite number in [{lo}, {hi}]", repr(value))
    return x


def place_markers(body, markerset, *, marker_radius_mm: float = 7.0, skinning: str = "surface") -> PlacedMarkers:
    """Place a marker set on a body in its rest pose.

    Each marker's group-frame position is mapped to the world through the
    rest transform of its group's skeleton segment (``body.group_segment``,
    else the segment named like the group). A marker
    whose position lies on the skin or inside the body (less than half a
    radius outside it) is taken as a point on the skin: its centre is put
    ``marker_radius_mm`` off the closest skin point along the skin normal, as
    a sphere of that radius resting on the skin. A marker farther out is taken
    as a marker centre and kept where it is.

    Parameters
    ----------
    body : body_models.mesh.Body
        Uses ``vertices``, ``faces``, ``skin_index``, ``skin_weight``,
        ``group_names``, ``group_segment`` and ``skeleton``
        (``segment_names``, ``rest_transforms``).
    markerset : labeler.markerset.MarkerSet
        Group names must be body groups or skeleton segment names; positions
        (mm) in the group frames (a layout), all finite. A marker set fitted
        from a trial has its own fitted group frames and cannot be placed.
    marker_radius_mm : float, mm
        Marker sphere radius.
    skinning : {"surface", "rigid"}
        "surface": skin weights interpolated at the closest skin point
        (markers near joints move like skin); "rigid": each marker moves
        with its group's segment only.

    Returns
    -------
    PlacedMarkers

    Examples
    --------
    >>> from body_models.mesh import load_default_body
    >>> from labeler.markerset import markerset_from_positions
    >>> body = load_default_body()
    >>> ms = markerset_from_positions(["a", "b", "c"], {"head": ["a", "b", "c"]},
    ...                               [[0, -80, 100], [60, -40, 100], [-60, -40, 150]])
    >>> placed = place_markers(body, ms)
    >>> placed.rest_positions.shape, bool(placed.rest_positions[0, 2] > 1400)
    ((3, 3), True)
    """
    radius = _number("place_markers(marker_radius_mm)", marker_radius_mm)
    if skinning not in ("surface", "rigid"):
        _fail("place_markers(skinning)", "'surface' or 'rigid'", repr(skinning))
    skeleton = body.skeleton
    segment_names = tuple(str(s) for s in skeleton.segment_names)
    rest = np.asarray(skeleton.rest_transforms, dtype=np.float64)
    body_groups = tuple(str(g) for g in getattr(body, "group_names", ()))
    body_group_segment = getattr(body, "group_segment", None)
    group_segment = []
    for g in markerset.group_names:
        if g in body_groups and body_group_segment is not None:
            group_segment.append(int(body_group_segment[body_groups.index(g)]))
        elif g in segment_names:
            group_segment.append(segment_names.index(g))
        else:
            _fail(
                "place_markers(markerset) group",
                f"a group of the body or a skeleton segment, one of {sorted(set(body_groups) | set(segment_names))}",
                repr(g),
            )
    segment = np.asarray(group_segment, dtype=np.int64)[np.asarray(markerset.marker_group)]
    local = np.asarray(markerset.positions, dtype=np.float64)
    if not np.all(np.isfinite(local)):
        i = int(np.flatnonzero(~np.all(np.isfinite(local), axis=1))[0])
        _fail(f"place_markers(markerset) position of {markerset.names[i]!r}", "finite group-frame coordinates", local[i])
    world = np.einsum("mij,mj->mi", rest[segment, :3, :3], local) + rest[segment, :3, 3]
    mesh = body_mesh(body)
    closest, _, face_index = closest_points(mesh, world)
    face_index = np.asarray(face_index, dtype=np.int64)
    bary = trimesh.triangles.points_to_barycentric(mesh.triangles[face_index], closest)
    bary = np.clip(bary, 0.0, None)
    bary /= bary.sum(axis=1, keepdims=True)
    normals = surface_normals(mesh, face_index, bary)
    height = np.einsum("mj,mj->m", world - closest, normals)
    on_skin = height < 0.5 * radius
    centre = np.where(on_skin[:, None], closest + radius * normals, world)
    if skinning == "surface":
        skin_index, skin_weight = surface_skin_weights(body.skin_index, body.skin_weight, body.faces, face_index, bary)
        skin_index = np.asarray(skin_index, dtype=np.int64)
        skin_weight = np.asarray(skin_weight, dtype=np.float64)
    else:
        skin_index = np.full((len(segment), 4), -1, dtype=np.int64)
        skin_index[:, 0] = segment
        skin_weight = np.zeros((len(segment), 4))
        skin_weight[:, 0] = 1.0
    far = np.linalg.norm(world - closest, axis=1) > 50.0
    if np.any(far & ~on_skin):
        _log.warning("%d marker(s) lie more than 50 mm off the body surface", int(np.sum(far & ~on_skin)))
    return PlacedMarkers(
        names=tuple(str(n) for n in markerset.names),
        segment_index=segment,
        rest_positions=centre,
        normals=normals,
        skin_index=skin_index,
        skin_weight=skin_weight,
    )


def _check_placed(placed: PlacedMarkers, n_segments: int) -> None:
    m = placed.n_markers
    for name, shape in (("rest_positions", (m, 3)), ("normals", (m, 3)), ("skin_index", (m, 4)), ("skin_weight", (m, 4))):
        arr = np.asarray(getattr(placed, name))
        if arr.shape != shape:
            _fail(f"PlacedMarkers.{name}", f"shape {shape}", f"shape {arr.shape}")
    idx = np.asarray(placed.skin_index)
    if idx.size and (idx.min() < -1 or idx.max() >= n_segments):
        _fail("PlacedMarkers.skin_index", f"segment indices in 0..{n_segments - 1} or -1", f"range {idx.min()}..{idx.max()}")


def _skin(transforms, rest, points, skin_index, skin_weight) -> np.ndarray:
    return np.asarray(skin_points(transforms, rest, points, skin_index, skin_weight), dtype=np.float64)


def _ghosts_inside(body, transforms, rest, frame_index, rng) -> np.ndarray:
    """Points inside the posed body, one per entry of ``frame_index``: (P, 3) mm."""
    p = len(frame_index)
    if p == 0:
        return np.zeros((0, 3))
    mesh = body_mesh(body)
    area = mesh.area_faces
    face = rng.choice(len(area), size=p, p=area / area.sum())
    r1, r2 = rng.random(p), rng.random(p)
    s = np.sqrt(r1)
    bary = np.column_stack([1 - s, s * (1 - r2), s * r2])
    surface = np.einsum("pk,pkj->pj", bary, mesh.triangles[face])
    normal = surface_normals(mesh, face, bary)
    depth = rng.uniform(*_GHOST_DEPTH_MM, size=p)
    origin = surface - 0.01 * normal
    loc, ray, _ = cast_rays(mesh, origin, -normal, multiple_hits=False, scale_to_box=False)
    thickness = np.zeros(p)
    thickness[ray] = np.linalg.norm(loc - origin[ray], axis=1)
    depth = np.minimum(depth, _GHOST_MAX_THICKNESS_FRACTION * thickness)
    inside_rest = surface - depth[:, None] * normal
    skin_index, skin_weight = surface_skin_weights(body.skin_index, body.skin_weight, body.faces, face, bary)
    skin_index = np.asarray(skin_index, dtype=np.int64)
    out = np.empty((p, 3))
    for t in np.unique(frame_index):
        sel = np.flatnonzero(frame_index == t)
        out[sel] = _skin(transforms[t : t + 1], rest, inside_rest[sel], skin_index[sel], skin_weight[sel])[0]
    return out


def simulate_from_transforms(
    body,
    placed: PlacedMarkers,
    transforms,
    *,
    rate_hz: float,
    noise_mm: float = 0.0,
    sta_mm: float = 0.0,
    dropout: float = 0.0,
    burst_frames=BURST_FRAMES,
    cameras=8,
    min_cameras: int = 2,
    occlusion_every: int = 1,
    occluder_cell_mm: float = 30.0,
    ghosts: float = 0.0,
    ghosts_inside_fraction: float = GHOSTS_INSIDE_FRACTION,
    shuffle: bool = True,
    deliver_from: int = 0,
    occluded=None,
    rng=None,
) -> Observations:
    """Simulate camera output from segment transforms (see :func:`simulate_observations`).

    Parameters
    ----------
    body : body_models.mesh.Body
    placed : PlacedMarkers
    transforms : (T, S, 4, 4) float, mm
        World-from-segment transforms of every frame.
    rate_hz : float, Hz
    **kwargs
        As :func:`simulate_observations`.

    Returns
    -------
    Observations
    """
    streams = observation_streams(rng)
    rest = np.asarray(body.skeleton.rest_transforms, dtype=np.float64)
    parents = np.asarray(body.skeleton.segment_parents, dtype=np.int64)
    segment_names = tuple(str(s) for s in body.skeleton.segment_names)
    x = np.asarray(transforms, dtype=np.float64)
    n_seg = rest.shape[0]
    if x.ndim != 4 or x.shape[1:] != (n_seg, 4, 4) or x.shape[0] < 1:
        _fail("transforms", f"shape (T, {n_seg}, 4, 4) with T >= 1", f"shape {x.shape}")
    if not np.all(np.isfinite(x)):
        _fail("transforms", "finite values", "NaN or inf")
    _check_placed(placed, n_seg)
    rate = _number("rate_hz", rate_hz, 1e-9)
    noise = _number("noise_mm", noise_mm)
    sta = _number("sta_mm", sta_mm)
    drop = _number("dropout", dropout, 0.0, 1.0)
    n_ghosts = _number("ghosts", ghosts)
    inside_fraction = _number("ghosts_inside_fraction", ghosts_inside_fraction, 0.0, 1.0)
    bf = np.asarray(burst_frames, dtype=np.float64)
    if bf.shape != (2,) or not np.all(np.isfinite(bf)) or not 1 <= bf[0] <= bf[1]:
        _fail("burst_frames", "(low, high) mean burst lengths with 1 <= low <= high", burst_frames)
    if isinstance(cameras, CameraRing):
        ring = cameras
    elif cameras is None or (isinstance(cameras, (int, np.integer)) and not isinstance(cameras, bool) and cameras == 0):
        ring = None
    elif isinstance(cameras, (int, np.integer)) and not isinstance(cameras, bool) and cameras > 0:
        ring = CameraRing(n=int(cameras))
    else:
        _fail("cameras", "a CameraRing, a camera count >= 0 or None", repr(cameras))
    for name, value, lo in (("min_cameras", min_cameras, 1), ("occlusion_every", occlusion_every, 1)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo:
            _fail(name, f"an int >= {lo}", repr(value))
    if ring is not None and min_cameras > ring.n:
        _fail("min_cameras", f"at most the number of cameras ({ring.n})", min_cameras)

    if isinstance(deliver_from, bool) or not isinstance(deliver_from, (int, np.integer)) \
            or not 0 <= deliver_from < x.shape[0]:
        _fail("deliver_from", f"a frame index in 0..{x.shape[0] - 1}", repr(deliver_from))

    m = placed.n_markers
    rest_pos = np.asarray(placed.rest_positions, dtype=np.float64)
    skin_index = np.asarray(placed.skin_index, dtype=np.int64)
    skin_weight = np.asarray(placed.skin_weight, dtype=np.float64)
    skinned = _skin(x, rest, rest_pos, skin_index, skin_weight)
    joint_centres = getattr(body, "joint_centres", None) or {}
    wrists = [joint_centres[k] for k in ("wrist_l", "wrist_r") if k in joint_centres]
    true_positions = skinned + soft_tissue(x, rest, parents, segment_names, wrists, placed, sta, rate,
                                           rng=streams.soft_tissue)
    # the skin moves through the whole recording; only the later frames are delivered
    start = int(deliver_from)
    x, skinned, true_positions = x[start:], skinned[start:], true_positions[start:]
    n_frames = x.shape[0]

    if occluded is not None:
        occluded = np.asarray(occluded)
        if occluded.dtype != bool or occluded.shape != (n_frames, m):
            _fail("occluded", f"a bool array of shape {(n_frames, m)} (delivered frames, markers)",
                  f"{occluded.dtype} shape {occluded.shape}")
    elif ring is not None and m:
        tip = _skin(x, rest, rest_pos + np.asarray(placed.normals), skin_index, skin_weight)
        centre_xy = x[:, int(np.flatnonzero(parents < 0)[0]) if np.any(parents < 0) else 0, :2, 3].mean(axis=0)
        occluded = occlusion_mask(body, x, rest, skinned, tip - skinned, ring, centre_xy, min_cameras,
                                  int(occlusion_every), occluder_cell_mm)
    else:
        occluded = np.zeros((n_frames, m), dtype=bool)
    # stray ghosts: the area the body sweeps, widened by 1 m
    verts = np.asarray(body.vertices, dtype=np.float64)
    root_xy = x[:, :, :2, 3]
    low = np.minimum(verts[:, :2].min(axis=0), root_xy.min(axis=(0, 1))) - _STRAY_MARGIN_MM
    high = np.maximum(verts[:, :2].max(axis=0), root_xy.max(axis=(0, 1))) + _STRAY_MARGIN_MM
    return observe(
        true_positions,
        occluded=occluded,
        dropout=drop,
        burst_frames=tuple(bf),
        noise_mm=noise,
        ghosts=n_ghosts,
        ghosts_inside_fraction=inside_fraction,
        inside_ghosts=lambda frame_index, gen: _ghosts_inside(body, x, rest, frame_index, gen),
        stray_xy=(low, high),
        shuffle=shuffle,
        rate_hz=rate,
        rng=streams,
    )


def simulate_observations(
    body,
    placed: PlacedMarkers,
    motion,
    *,
    noise_mm: float = 0.0,
    sta_mm: float = 0.0,
    dropout: float = 0.0,
    burst_frames=BURST_FRAMES,
    cameras=8,
    min_cameras: int = 2,
    occlusion_every: int = 1,
    occluder_cell_mm: float = 30.0,
    ghosts: float = 0.0,
    ghosts_inside_fraction: float = GHOSTS_INSIDE_FRACTION,
    shuffle: bool = True,
    frames=None,
    deliver_from: int = 0,
    occluded=None,
    rng=None,
) -> Observations:
    """Simulate what the cameras deliver from markers placed on a moving body.

    Parameters
    ----------
    body : body_models.mesh.Body
    placed : PlacedMarkers
        From :func:`place_markers` on the same body.
    motion : body_models.motion.Motion
        ``q`` (T, 34) and ``rate_hz``; posed with
        ``body_models.skeleton.forward_kinematics``.
    noise_mm : float, mm
        Standard deviation of the Gaussian noise of each coordinate.
    sta_mm : float, mm
        Soft-tissue artifact: median over markers of the RMS displacement
        (module docstring).
    dropout : float in [0, 1]
        Stationary rate of the random burst dropout (before occlusion).
    burst_frames : (2,) float, frames
        Range of the mean burst length of each marker (uniform).
    cameras : CameraRing, int or None
        The virtual cameras: a ring, a number of cameras for
        ``CameraRing(n=cameras)``, or 0 / None for no occlusion.
    min_cameras : int
        A marker is delivered only when at least this many cameras see it.
    occlusion_every : int, frames
        Ray-cast every n-th frame only (and the last one), and interpolate
        the number of cameras seeing each marker in between.
    occluder_cell_mm : float, mm
        Vertex-clustering cell of the mesh used for ray casting
        (:func:`labeler.cameras.cluster_mesh`); 0 uses the full mesh.
    ghosts : float
        Mean number of ghost points per frame (Poisson).
    ghosts_inside_fraction : float in [0, 1]
        Share of ghosts inside the body; the rest are stray reflections.
    shuffle : bool
        Shuffle the points of every frame (the truth permuted alike).
        Otherwise visible markers come in index order, then ghosts.
    frames : int, (T,) int array or None
        The first ``frames`` frames of the motion, the given frame indices,
        or all of them.
    deliver_from : int
        Deliver only the frames from this one on (of those ``frames``
        picks). The earlier ones are still part of the recording: the
        soft-tissue artifact runs through them and is scaled over all frames,
        so a calibration simulated at the start of a session sees the same
        skin motion as the trial after it (same ``rng``).
    occluded : (T, M) bool, optional
        The camera occlusion of the delivered frames, reused instead of ray
        casting (``Observations.occluded`` of a run of the same motion, frames,
        placed markers, cameras, ``min_cameras``, ``occlusion_every`` and
        ``occluder_cell_mm``: it depends on nothing else, so the answers are the
        same as with the ray casting). ``cameras`` is then not used for occlusion.
    rng : numpy.random.Generator, int or None

    Returns
    -------
    Observations

    Examples
    --------
    >>> from body_models.mesh import load_default_body
    >>> from body_models.motion import synthetic_motion
    >>> from labeler.markerset import markerset_from_positions
    >>> body = load_default_body()
    >>> ms = markerset_from_positions(["a", "b", "c"], {"head": ["a", "b", "c"]},
    ...                               [[0, -80, 100], [60, -40, 100], [-60, -40, 150]])
    >>> placed = place_markers(body, ms)
    >>> motion = synthetic_motion("walk", body.skeleton, duration_s=0.5, rate_hz=60, rng=0)
    >>> obs = simulate_observations(body, placed, motion, noise_mm=1, ghosts=2, rng=0)
    >>> obs.points.shape[0], obs.true_positions.shape
    (30, (30, 3, 3))
    """
    q = np.asarray(motion.q, dtype=np.float64)
    if q.ndim != 2 or q.shape[0] < 1:
        _fail("motion.q", "shape (T, D) with T >= 1", f"shape {q.shape}")
    if frames is not None:
        if isinstance(frames, (int, np.integer)) and not isinstance(frames, bool):
            if not 1 <= frames <= q.shape[0]:
                _fail("frames", f"a frame count in 1..{q.shape[0]} (the motion's length)", frames)
            q = q[: int(frames)]
        else:
            index = np.asarray(frames)
            if index.ndim != 1 or index.size == 0 or not np.issubdtype(index.dtype, np.integer):
                _fail("frames", "an int, a 1-D int array of frame indices or None", f"{index.dtype} shape {index.shape}")
            if index.min() < -q.shape[0] or index.max() >= q.shape[0]:
                _fail("frames", f"frame indices in 0..{q.shape[0] - 1}", f"range {index.min()}..{index.max()}")
            q = q[index]
    transforms = forward_kinematics(body.skeleton, q)
    return simulate_from_transforms(
        body,
        placed,
        transforms,
        rate_hz=motion.rate_hz,
        noise_mm=noise_mm,
        sta_mm=sta_mm,
        dropout=dropout,
        burst_frames=burst_frames,
        cameras=cameras,
        min_cameras=min_cameras,
        occlusion_every=occlusion_every,
        occluder_cell_mm=occluder_cell_mm,
        ghosts=ghosts,
        ghosts_inside_fraction=ghosts_inside_fraction,
        shuffle=shuffle,
        deliver_from=deliver_from,
        occluded=occluded,
        rng=rng,
    )
