"""Marker sets: names, rigid groups, group-frame positions and learned distance ranges.

A :class:`MarkerSet` is what the polyhedron search needs to know about the
markers it looks for:

- ``names`` (M,) and the group of each marker, ``marker_group`` (M,);
- ``group_names`` (G,) and ``group_parents`` (G,) (a parent group name or None);
- ``positions`` (M, 3) mm, each marker in its group's frame;
- ``distance_mean``, ``distance_std``, ``distance_min``, ``distance_max``
  (M, M) mm: the distance of every pair of markers as learned from a trial
  (or given by a layout). NaN where unknown. Pairs within a group are always
  known; pairs across groups are known when a trial showed them, and are what
  finds a parent-linked group of fewer than 3 markers, and what tells a
  self-symmetric group from its mirror.

Design decisions
----------------
- A group of fewer than 3 markers must name a parent group. Its group frame
  cannot be recovered from its own markers, so its ``positions`` may be NaN
  (they are never used by the search); every group of 3 or more markers has
  finite positions.
- Positions fitted from trajectories are in a *fitted* group frame: origin at
  the mean shape's centroid, axes along its principal axes (right-handed).
  Any rigid frame serves the search, because the search only uses positions
  through frame-invariant coordinates (distances and (s, t, u)).
- ``markerset_from_positions`` knows only within-group distances (from the
  positions); ``distance_min == distance_max == distance_mean`` there and
  ``distance_std`` is the given spread.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from labeler.errors import LabelerError
from labeler.rigid import rigid_align, rigid_poses

__all__ = [
    "MarkerSet",
    "MarkerSetError",
    "markerset_from_positions",
    "markerset_from_trajectories",
    "concatenate_markersets",
    "rigid_align",
]

_log = logging.getLogger(__name__)

DEFAULT_TOLERANCE_SCALE = 3.0
"""Default number of standard deviations in :meth:`MarkerSet.tolerance_mm`."""
DEFAULT_TOLERANCE_FLOOR_MM = 3.0
"""Default smallest tolerance (mm) in :meth:`MarkerSet.tolerance_mm`."""


MAX_COORDINATE_MM = 50_000.0
"""A fitted trial's coordinates must lie within this distance of the lab origin (50 m)."""
MIN_MARKER_DISTANCE_MM = 1.0
"""Two markers of a group closer than this on average are one marker seen twice, or a fault."""
MAX_GROUP_DISTANCE_MM = 2500.0
"""Two markers of one body segment further apart than this are not on a person (units, labels)."""


class MarkerSetError(LabelerError):
    """A marker set, or the arguments building one, are inconsistent."""


def _fail(what: str, expected: str, got) -> None:
    raise MarkerSetError(f"{what}: expected {expected}, got {got}")


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.flags.writeable = False
    return a


def _check_markerset(ms: "MarkerSet") -> dict:
    """Coerce and validate every field of a marker set; return the coerced fields.

    The single validation helper: every shape or consistency error of a
    marker set reads the same way.
    """
    names = tuple(str(n) for n in ms.names)
    m = len(names)
    if m == 0:
        _fail("MarkerSet.names", "at least one marker", "none")
    seen = set()
    for n in names:
        if n in seen:
            _fail("MarkerSet.names", "unique marker names", f"duplicate {n!r}")
        seen.add(n)
    group_names = tuple(str(n) for n in ms.group_names)
    g = len(group_names)
    if len(set(group_names)) != g:
        dup = sorted({n for n in group_names if group_names.count(n) > 1})
        _fail("MarkerSet.group_names", "unique group names", f"duplicates {dup}")
    parents = tuple(None if p is None else str(p) for p in ms.group_parents)
    if len(parents) != g:
        _fail("MarkerSet.group_parents", f"{g} entries (one per group)", len(parents))
    for gi, p in enumerate(parents):
        if p is not None and p not in group_names:
            _fail(f"MarkerSet.group_parents[{group_names[gi]!r}]", f"one of {list(group_names)} or None", repr(p))
        if p == group_names[gi]:
            _fail(f"MarkerSet.group_parents[{group_names[gi]!r}]", "a group other than itself", repr(p))
    # parent cycles
    for gi in range(g):
        cur, steps = gi, 0
        while parents[cur] is not None:
            cur = group_names.index(parents[cur])
            steps += 1
            if steps > g:
                _fail("MarkerSet.group_parents", "a tree (no cycles)", f"a cycle through {group_names[gi]!r}")
    mg = np.asarray(ms.marker_group)
    if mg.shape != (m,) or not (np.issubdtype(mg.dtype, np.integer) or mg.size == 0):
        _fail("MarkerSet.marker_group", f"shape ({m},) int", f"shape {mg.shape} dtype {mg.dtype}")
    mg = mg.astype(np.int64)
    if m and (mg.min() < 0 or mg.max() >= g):
        bad = int(mg[(mg < 0) | (mg >= g)][0])
        _fail("MarkerSet.marker_group", f"group indices in 0..{g - 1}", bad)
    counts = np.bincount(mg, minlength=g)
    for gi in range(g):
        if counts[gi] == 0:
            _fail(f"group {group_names[gi]!r}", "at least one marker", "none")
        if counts[gi] < 3 and parents[gi] is None:
            _fail(
                f"group {group_names[gi]!r}",
                "3 or more markers, or a parent group",
                f"{counts[gi]} marker(s) and no parent",
            )
    pos = np.asarray(ms.positions, dtype=np.float64)
    if pos.shape != (m, 3):
        _fail("MarkerSet.positions", f"shape ({m}, 3)", f"shape {pos.shape}")
    big = counts[mg] >= 3
    if not np.all(np.isfinite(pos[big])):
        i = int(np.flatnonzero(big & ~np.all(np.isfinite(pos), axis=1))[0])
        _fail(f"MarkerSet.positions[{names[i]!r}]", "finite values for a group of 3 or more markers", pos[i])
    out = {"names": names, "group_names": group_names, "group_parents": parents, "marker_group": mg, "positions": pos}
    same = mg[:, None] == mg[None, :]
    for field in ("distance_mean", "distance_std", "distance_min", "distance_max"):
        d = np.asarray(getattr(ms, field), dtype=np.float64)
        if d.shape != (m, m):
            _fail(f"MarkerSet.{field}", f"shape ({m}, {m})", f"shape {d.shape}")
        sym = np.isnan(d) == np.isnan(d.T)
        sym &= np.where(np.isnan(d), True, np.abs(d - d.T) <= 1e-6 * (1 + np.abs(d)))
        if not sym.all():
            i, j = np.argwhere(~sym)[0]
            _fail(f"MarkerSet.{field}", "a symmetric matrix", f"[{i},{j}]={d[i, j]} vs [{j},{i}]={d[j, i]}")
        if not np.all(np.isfinite(d[same])):
            i, j = np.argwhere(same & ~np.isfinite(d))[0]
            _fail(f"MarkerSet.{field}[{names[i]!r}, {names[j]!r}]", "a finite value within a group", d[i, j])
        if np.any(d[np.isfinite(d)] < 0):
            _fail(f"MarkerSet.{field}", "non-negative values", float(np.nanmin(d)))
        out[field] = d
    lo, mu, hi = out["distance_min"], out["distance_mean"], out["distance_max"]
    known = np.isfinite(lo) & np.isfinite(mu) & np.isfinite(hi)
    if not np.array_equal(known, np.isfinite(mu)) or not np.array_equal(np.isfinite(out["distance_std"]), np.isfinite(mu)):
        _fail("MarkerSet distances", "mean, std, min and max known (finite) for the same pairs", "different NaN patterns")
    slack = 1e-6 * (1 + np.abs(mu))
    if np.any((lo[known] > mu[known] + slack[known]) | (mu[known] > hi[known] + slack[known])):
        i, j = np.argwhere(known & ((lo > mu + slack) | (mu > hi + slack)))[0]
        _fail(
            f"MarkerSet distances [{names[i]!r}, {names[j]!r}]",
            "distance_min <= distance_mean <= distance_max",
            f"{lo[i, j]:.3f}, {mu[i, j]:.3f}, {hi[i, j]:.3f}",
        )
    for field, shape in (("joint_in_parent", (g, 3)), ("joint_in_group", (g, 3)), ("joint_spread_mm", (g,))):
        v = getattr(ms, field)
        v = np.full(shape, np.nan) if v is None else np.asarray(v, dtype=np.float64)
        if v.shape != shape:
            _fail(f"MarkerSet.{field}", f"shape {shape} (one per group)", f"shape {v.shape}")
        out[field] = v
    known = np.isfinite(out["joint_spread_mm"])
    for gi in np.flatnonzero(known):
        name = group_names[gi]
        if parents[gi] is None or counts[gi] < 3 or counts[group_names.index(parents[gi])] < 3:
            _fail(f"MarkerSet joint of group {name!r}", "a joint only between a group of 3 or more markers "
                  "and its parent of 3 or more", f"parent {parents[gi]!r}")
        if not (np.all(np.isfinite(out["joint_in_parent"][gi])) and np.all(np.isfinite(out["joint_in_group"][gi]))
                and out["joint_spread_mm"][gi] >= 0):
            _fail(f"MarkerSet joint of group {name!r}", "finite centres and a non-negative spread",
                  f"{out['joint_in_parent'][gi]}, {out['joint_in_group'][gi]}, {out['joint_spread_mm'][gi]}")
    return out


@dataclass(frozen=True, eq=False)
class MarkerSet:
    """Markers, their rigid groups, group-frame positions and learned pair distances.

    Parameters
    ----------
    names : (M,) sequence of str
        Unique marker names.
    group_names : (G,) sequence of str
        Unique group names.
    group_parents : (G,) sequence of str or None
        Parent group name of each group, or None. A group of fewer than 3
        markers must have a parent.
    marker_group : (M,) int64
        Group index of each marker.
    positions : (M, 3) float64, mm
        Each marker in its group's frame. NaN allowed only in groups of fewer
        than 3 markers (their frame is unknown).
    distance_mean, distance_std, distance_min, distance_max : (M, M) float64, mm
        Learned distance of every marker pair; symmetric; NaN where unknown;
        always finite within a group.
    joint_in_parent, joint_in_group : (G, 3) float64, mm, optional
        The centre of the joint between each group and its parent, in the
        parent's frame and in the group's own frame (learned by
        :func:`markerset_from_trajectories`, the functional method); NaN
        where unknown (default).
    joint_spread_mm : (G,) float64, mm, optional
        RMS distance between the two estimates of each joint centre over the
        fitting frames (soft tissue moves them apart); NaN where unknown.

    Examples
    --------
    >>> ms = markerset_from_positions(["a", "b", "c"], {"g": ["a", "b", "c"]},
    ...                               [[0, 0, 0], [100, 0, 0], [0, 50, 0]])
    >>> ms.n_markers, ms.group_members(0).tolist()
    (3, [0, 1, 2])
    >>> float(ms.distance_mean[1, 2].round(2))
    111.8
    """

    names: tuple
    group_names: tuple
    group_parents: tuple
    marker_group: np.ndarray
    positions: np.ndarray
    distance_mean: np.ndarray
    distance_std: np.ndarray
    distance_min: np.ndarray
    distance_max: np.ndarray
    joint_in_parent: np.ndarray | None = None
    joint_in_group: np.ndarray | None = None
    joint_spread_mm: np.ndarray | None = None

    def __post_init__(self):
        fields = _check_markerset(self)
        for k, v in fields.items():
            object.__setattr__(self, k, _readonly(v) if isinstance(v, np.ndarray) else v)

    @property
    def n_markers(self) -> int:
        """Number of markers M."""
        return len(self.names)

    @property
    def n_groups(self) -> int:
        """Number of groups G."""
        return len(self.group_names)

    def group_index(self, group: str | int) -> int:
        """Index of a group given by name or index."""
        if isinstance(group, (int, np.integer)):
            if not 0 <= int(group) < self.n_groups:
                _fail("group", f"an index in 0..{self.n_groups - 1}", group)
            return int(group)
        try:
            return self.group_names.index(group)
        except ValueError:
            _fail("group", f"one of {list(self.group_names)}", repr(group))

    def group_members(self, group: str | int) -> np.ndarray:
        """Marker indices (ascending) of a group.

        Returns
        -------
        (n,) int64
        """
        return np.flatnonzero(self.marker_group == self.group_index(group)).astype(np.int64)

    def parent_index(self, group: str | int) -> int:
        """Index of a group's parent group, -1 when it has none."""
        p = self.group_parents[self.group_index(group)]
        return -1 if p is None else self.group_names.index(p)

    def marker_index(self, name: str) -> int:
        """Index of a marker given by name."""
        try:
            return self.names.index(name)
        except ValueError:
            _fail("marker name", "a marker of this set", repr(name))

    def tolerance_mm(
        self, *, scale: float = DEFAULT_TOLERANCE_SCALE, floor_mm: float = DEFAULT_TOLERANCE_FLOOR_MM
    ) -> np.ndarray:
        """Distance tolerance of every pair: ``max(floor_mm, scale * distance_std)``.

        Returns
        -------
        (M, M) float64, mm
            NaN where the pair's distance is unknown.

        Examples
        --------
        >>> ms = markerset_from_positions(["a", "b", "c"], {"g": ["a", "b", "c"]},
        ...                               [[0, 0, 0], [100, 0, 0], [0, 50, 0]], spread_mm=2.0)
        >>> float(ms.tolerance_mm(scale=3, floor_mm=1)[0, 1])
        6.0
        """
        if not (np.isfinite(scale) and scale >= 0 and np.isfinite(floor_mm) and floor_mm >= 0):
            _fail("tolerance_mm(scale, floor_mm)", "finite non-negative numbers", (scale, floor_mm))
        return np.maximum(floor_mm, scale * self.distance_std)


def _pairwise(x: np.ndarray) -> np.ndarray:
    """Euclidean distances of the last-but-one axis: (..., n, 3) -> (..., n, n)."""
    d = x[..., :, None, :] - x[..., None, :, :]
    return np.sqrt(np.einsum("...k,...k->...", d, d))


def _groups_to_index(names: Sequence[str], groups, parents) -> tuple[tuple, np.ndarray, tuple]:
    names = tuple(str(n) for n in names)
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        _fail("names", "unique marker names", f"duplicates {dup}")
    if isinstance(groups, Mapping):
        group_names = tuple(str(k) for k in groups)
        index = {n: i for i, n in enumerate(names)}
        mg = np.full(len(names), -1, dtype=np.int64)
        for gi, (gname, members) in enumerate(groups.items()):
            if isinstance(members, str):
                _fail(f"groups[{gname!r}]", "a list of marker names", repr(members))
            for n in members:
                if n not in index:
                    _fail(f"groups[{gname!r}]", "names of markers in `names`", f"unknown marker {n!r}")
                if mg[index[n]] >= 0:
                    _fail(
                        f"groups[{gname!r}]",
                        "each marker in one group",
                        f"{n!r} already in {group_names[mg[index[n]]]!r}",
                    )
                mg[index[n]] = gi
        if np.any(mg < 0):
            _fail("groups", "every marker in a group", f"{names[int(np.flatnonzero(mg < 0)[0])]!r} in none")
    else:
        mg = np.asarray(groups)
        if mg.shape != (len(names),) or not np.issubdtype(mg.dtype, np.integer):
            _fail("groups", f"a dict of name lists or ({len(names)},) int marker_group", f"shape {mg.shape}")
        mg = mg.astype(np.int64)
        group_names = tuple(f"group{i}" for i in range(int(mg.max()) + 1)) if mg.size else ()
    if parents is None:
        par = (None,) * len(group_names)
    elif isinstance(parents, Mapping):
        unknown = set(parents) - set(group_names)
        if unknown:
            _fail("parents", f"keys among {list(group_names)}", sorted(unknown))
        par = tuple(parents.get(g) for g in group_names)
    else:
        par = tuple(parents)
    return group_names, mg, par


def markerset_from_positions(
    names: Sequence[str],
    groups,
    positions,
    *,
    parents=None,
    spread_mm=1.0,
) -> MarkerSet:
    """Marker set from group-frame positions (a layout); within-group distances only.

    Parameters
    ----------
    names : (M,) sequence of str
    groups : dict of str -> list of str, or (M,) int
        Group name -> member marker names (in order of groups), or the group
        index of each marker (groups then named ``group0``, ``group1``, ...).
    positions : (M, 3) float, mm
        Markers in their group frames.
    parents : dict of str -> str, or (G,) sequence of str or None, optional
        Parent group of each group.
    spread_mm : float or dict of str -> float or (G,) float
        Standard deviation of the distances (skin motion, noise), per group or
        one for all.

    Returns
    -------
    MarkerSet
        ``distance_min == distance_max == distance_mean`` within groups, NaN across.
    """
    group_names, mg, par = _groups_to_index(names, groups, parents)
    pos = np.asarray(positions, dtype=np.float64)
    if pos.shape != (len(mg), 3):
        _fail("positions", f"shape ({len(mg)}, 3)", f"shape {pos.shape}")
    g = len(group_names)
    if isinstance(spread_mm, Mapping):
        spread = np.array([float(spread_mm.get(n, np.nan)) for n in group_names])
    else:
        spread = np.broadcast_to(np.asarray(spread_mm, dtype=np.float64), (g,)).copy() if g else np.zeros(0)
    if spread.shape != (g,) or not np.all(np.isfinite(spread) & (spread >= 0)):
        _fail("spread_mm", f"a non-negative number, or one per group ({g})", spread_mm)
    m = len(mg)
    dist = _pairwise(pos)
    same = mg[:, None] == mg[None, :]
    mean = np.where(same, dist, np.nan)
    # groups of <3 markers may have NaN positions: their internal distance stays unknown
    # unless finite; a 1-marker group has only its zero diagonal.
    if np.any(same & ~np.isfinite(mean)):
        _fail("positions", "finite positions for every marker (needed for within-group distances)", "NaN")
    std = np.where(same, spread[mg][:, None] * np.ones(m), np.nan)
    np.fill_diagonal(std, 0.0)
    return MarkerSet(names, group_names, par, mg, pos, mean, std, mean.copy(), mean.copy())


def _mean_shape(traj: np.ndarray, n_iter: int = 3) -> np.ndarray:
    """Generalised Procrustes mean of one group's markers, NaN-aware.

    traj : (T, n, 3) with NaN for unseen markers. Returns (n, 3), NaN for a
    marker never seen in a frame with 2 other markers of the group.
    """
    seen = np.all(np.isfinite(traj), axis=2)
    usable = seen.sum(axis=1) >= 3
    if not usable.any():
        return np.full(traj.shape[1:], np.nan)
    frames = traj[usable]
    fseen = seen[usable]
    ref = frames[int(np.argmax(fseen.sum(axis=1)))].copy()
    for _ in range(n_iter):
        acc = np.zeros_like(ref)
        cnt = np.zeros(len(ref))
        known = np.all(np.isfinite(ref), axis=1)
        for f, s in zip(frames, fseen):
            common = s & known
            if common.sum() < 3:
                continue
            r, t = rigid_align(f[common], ref[common])
            aligned = f @ r.T + t
            acc[s] += aligned[s]
            cnt[s] += 1
        with np.errstate(invalid="ignore", divide="ignore"):
            new = acc / cnt[:, None]
        new[cnt == 0] = np.nan
        ref = new
    return ref


def _principal_frame(shape: np.ndarray) -> np.ndarray:
    """Express a shape (n, 3) in its centroid / principal-axes frame (right-handed)."""
    c = shape.mean(axis=0)
    x = shape - c
    _, _, vt = np.linalg.svd(x, full_matrices=True)
    axes = vt.copy()
    # deterministic signs: the marker farthest along axes 0 and 1 has a positive coordinate
    for k in range(2):
        proj = x @ axes[k]
        ref = proj[np.argmax(np.abs(proj))]
        if ref < 0:
            axes[k] = -axes[k]
    axes[2] = np.cross(axes[0], axes[1])
    return x @ axes.T


def markerset_from_trajectories(
    trajectories,
    names: Sequence[str],
    groups,
    *,
    parents=None,
    chunk_frames: int = 2048,
) -> MarkerSet:
    """Fit a marker set from a labeled trial, as Qualisys AIM learns its model.

    Every pair distance (within and across groups) gets its mean, standard
    deviation, minimum and maximum over the frames where both markers are seen.
    Group-frame positions are the group's generalised-Procrustes mean shape
    (frames Kabsch-aligned to a reference, averaged, 3 passes) in its
    centroid / principal-axes frame. Groups of fewer than 3 markers get NaN
    positions (their frame is unknown) and are found by the labeler through
    their parent and the learned cross-group ranges.

    Parameters
    ----------
    trajectories : (T, M, 3) float, mm
        Labeled marker trajectories, NaN where unseen.
    names, groups, parents
        As in :func:`markerset_from_positions`.
    chunk_frames : int
        Frames processed at once for the (T, M, M) statistics (memory bound).

    Returns
    -------
    MarkerSet

    Raises
    ------
    MarkerSetError
        Shapes disagree, or a group of 3 or more markers never shows 3 of them
        together, or a within-group pair is never seen together.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> shape = rng.normal(size=(4, 3)) * 50
    >>> traj = np.stack([shape + rng.normal(size=3) for _ in range(10)])
    >>> ms = markerset_from_trajectories(traj, list("abcd"), {"g": list("abcd")})
    >>> bool(np.allclose(ms.distance_mean, ms.distance_min))
    True
    """
    group_names, mg, par = _groups_to_index(names, groups, parents)
    x = np.asarray(trajectories, dtype=np.float64)
    m = len(mg)
    if x.ndim != 3 or x.shape[1:] != (m, 3):
        _fail("trajectories", f"shape (T, {m}, 3)", f"shape {x.shape}")
    if x.shape[0] == 0:
        _fail("trajectories", "at least one frame", "0 frames")
    x = np.where(np.all(np.isfinite(x), axis=2, keepdims=True), x, np.nan)
    _check_coordinates_plausible(x, names)
    cnt = np.zeros((m, m))
    s1 = np.zeros((m, m))
    s2 = np.zeros((m, m))
    lo = np.full((m, m), np.inf)
    hi = np.full((m, m), -np.inf)
    for a in range(0, x.shape[0], max(1, int(chunk_frames))):
        d = _pairwise(x[a : a + chunk_frames])
        ok = np.isfinite(d)
        d0 = np.where(ok, d, 0.0)
        cnt += ok.sum(axis=0)
        s1 += d0.sum(axis=0)
        s2 += (d0 * d0).sum(axis=0)
        lo = np.minimum(lo, np.where(ok, d, np.inf).min(axis=0))
        hi = np.maximum(hi, np.where(ok, d, -np.inf).max(axis=0))
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = s1 / cnt
        var = np.maximum(s2 / cnt - mean * mean, 0.0)
    std = np.sqrt(var)
    unknown = cnt == 0
    for a in (mean, std, lo, hi):
        a[unknown] = np.nan
    np.fill_diagonal(mean, 0.0)
    np.fill_diagonal(std, 0.0)
    np.fill_diagonal(lo, 0.0)
    np.fill_diagonal(hi, 0.0)
    lo = np.minimum(lo, mean)
    hi = np.maximum(hi, mean)
    pos = np.full((m, 3), np.nan)
    for gi, gname in enumerate(group_names):
        members = np.flatnonzero(mg == gi)
        if len(members) < 3:
            continue
        shape = _mean_shape(x[:, members])
        if not np.all(np.isfinite(shape)):
            bad = [names[members[k]] for k in np.flatnonzero(~np.all(np.isfinite(shape), axis=1))]
            _fail(
                f"trajectories of group {gname!r}",
                "each marker seen in some frame together with 2 others of its group",
                f"never for {bad}",
            )
        pos[members] = _principal_frame(shape)
    same = mg[:, None] == mg[None, :]
    if np.any(same & unknown):
        i, j = np.argwhere(same & unknown)[0]
        _fail(
            f"trajectories of group {group_names[mg[i]]!r}",
            "every within-group pair seen together in some frame",
            f"never for ({names[i]!r}, {names[j]!r})",
        )
    _check_distances_plausible(mean, same, names, group_names, mg)
    joints = _fit_joints(x, mg, group_names, par, pos)
    return MarkerSet(tuple(names), group_names, par, mg, pos, mean, std, lo, hi, *joints)


def _check_coordinates_plausible(x: np.ndarray, names) -> None:
    """Refuse coordinates no human capture holds (a corrupt sample poisons every mean)."""
    far = np.abs(np.nan_to_num(x, nan=0.0))
    if far.size and far.max() > MAX_COORDINATE_MM:
        f, i, _ = np.unravel_index(np.argmax(far), far.shape)
        _fail(f"trajectories: marker {names[i]!r} in frame {f + 1}",
              f"coordinates within {MAX_COORDINATE_MM / 1000:g} m of the lab origin (a human capture, mm)",
              f"{x[f, i].tolist()}")


def _check_distances_plausible(mean: np.ndarray, same: np.ndarray, names, group_names, mg) -> None:
    """Refuse within-group distances no marker set on a person has."""
    iu = np.triu(same, 1)
    close = iu & (mean < MIN_MARKER_DISTANCE_MM)
    if np.any(close):
        i, j = np.argwhere(close)[0]
        _fail(f"trajectories of group {group_names[mg[i]]!r}",
              f"markers at least {MIN_MARKER_DISTANCE_MM:g} mm apart (distinct markers on a person)",
              f"a mean distance of {mean[i, j]:.3g} mm between {names[i]!r} and {names[j]!r}"
              f" ({int(close.sum())} such pair(s))")
    far = iu & (mean > MAX_GROUP_DISTANCE_MM)
    if np.any(far):
        i, j = np.argwhere(far)[0]
        _fail(f"trajectories of group {group_names[mg[i]]!r}",
              f"markers of one body segment within {MAX_GROUP_DISTANCE_MM:g} mm of each other",
              f"a mean distance of {mean[i, j]:.4g} mm between {names[i]!r} and {names[j]!r} "
              "(wrong units or wrong labels?)")


def _fit_joints(x: np.ndarray, mg: np.ndarray, group_names, parents, pos: np.ndarray, min_frames: int = 30):
    """Joint centres between rigid groups and their rigid parents, by the functional method.

    In every frame where both groups show 3 markers, each group's pose is
    fitted; the joint centre is the point fixed in both frames that best
    satisfies ``R_p c_p + t_p = R_c c_c + t_c`` over the frames, in the
    least-squares sense (SCoRE, Ehrig et al. 2006). Where the joint turns
    about one axis only (a hinge) any point of the axis fits; the smallest
    solution is taken. Joints seen in fewer than ``min_frames`` stay unknown.
    """
    g = len(group_names)
    jp, jc, js = np.full((g, 3), np.nan), np.full((g, 3), np.nan), np.full(g, np.nan)
    members = [np.flatnonzero(mg == i) for i in range(g)]
    poses = {}
    for i, mem in enumerate(members):
        if len(mem) >= 3:
            seen = np.all(np.isfinite(x[:, mem]), axis=2)
            ok = seen.sum(axis=1) >= 3
            r, t = rigid_poses(pos[mem], x[:, mem], seen & ok[:, None])
            poses[i] = (r, t, ok)
    for c, p in enumerate(parents):
        if p is None:
            continue
        pi = group_names.index(p)
        if c not in poses or pi not in poses:
            continue
        rp, tp, okp = poses[pi]
        rc, tc, okc = poses[c]
        both = okp & okc
        if both.sum() < min_frames:
            continue
        a = np.concatenate([rp[both], -rc[both]], axis=2).reshape(-1, 6)
        y = (tc[both] - tp[both]).reshape(-1)
        # a hinge (or a joint that barely turns) leaves the centre free along an axis: the smallest
        # solution (directions of tiny singular values dropped) is a point on it, near the frames' origins
        sol = np.linalg.lstsq(a, y, rcond=1e-3)[0]
        e = np.linalg.norm((a @ sol - y).reshape(-1, 3), axis=1)
        jp[c], jc[c], js[c] = sol[:3], sol[3:], float(np.sqrt(np.mean(e * e)))
    return jp, jc, js


def concatenate_markersets(sets: Sequence[MarkerSet], prefixes: Sequence[str] | None = None) -> MarkerSet:
    """Join marker sets (several actors) into one; names and groups get prefixes.

    Parameters
    ----------
    sets : sequence of MarkerSet
    prefixes : sequence of str, optional
        One per set, prepended to marker and group names; default
        ``"a0_", "a1_", ...``. Distances across sets are unknown (NaN).

    Returns
    -------
    MarkerSet

    Examples
    --------
    >>> ms = markerset_from_positions(["a", "b", "c"], {"g": ["a", "b", "c"]},
    ...                               [[0, 0, 0], [100, 0, 0], [0, 50, 0]])
    >>> two = concatenate_markersets([ms, ms], ["p_", "q_"])
    >>> two.names, two.group_names
    (('p_a', 'p_b', 'p_c', 'q_a', 'q_b', 'q_c'), ('p_g', 'q_g'))
    """
    sets = list(sets)
    if not sets:
        _fail("sets", "at least one MarkerSet", "none")
    if prefixes is None:
        prefixes = [f"a{i}_" for i in range(len(sets))]
    prefixes = [str(p) for p in prefixes]
    if len(prefixes) != len(sets):
        _fail("prefixes", f"{len(sets)} prefixes (one per set)", len(prefixes))
    names, gnames, parents, mg, pos, joints = [], [], [], [], [], []
    m_total = sum(s.n_markers for s in sets)
    mats = {k: np.full((m_total, m_total), np.nan) for k in ("distance_mean", "distance_std", "distance_min", "distance_max")}
    off_m = off_g = 0
    for s, p in zip(sets, prefixes):
        if not isinstance(s, MarkerSet):
            _fail("sets", "MarkerSet objects", type(s).__name__)
        names += [p + n for n in s.names]
        gnames += [p + n for n in s.group_names]
        parents += [None if q is None else p + q for q in s.group_parents]
        mg.append(s.marker_group + off_g)
        pos.append(s.positions)
        joints.append((s.joint_in_parent, s.joint_in_group, s.joint_spread_mm))
        sl = slice(off_m, off_m + s.n_markers)
        for k in mats:
            mats[k][sl, sl] = getattr(s, k)
        off_m += s.n_markers
        off_g += s.n_groups
    jp, jg, js = (np.concatenate([j[i] for j in joints]) for i in range(3))
    return MarkerSet(
        tuple(names), tuple(gnames), tuple(parents), np.concatenate(mg), np.concatenate(pos), **mats,
        joint_in_parent=jp, joint_in_group=jg, joint_spread_mm=js,
    )
