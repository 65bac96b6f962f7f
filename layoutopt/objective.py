"""The asymmetry objective as smooth constraints with analytic gradients.

The design problem is the max-min, in epigraph form::

    maximize t  subject to  soft_k(x) >= t * w_k   (congruence, isosceles, mirror)
                            hard_k(x) >= 0          (spacing, altitude, accuracy)

over the parameters ``x`` of a :class:`Parameterization` (each marker moved by
two surface coordinates); :mod:`layoutopt.optimize` solves it so, or through a
soft minimum of the ``soft_k / w_k`` under the same hard rows. :func:`constraint_terms` gives the rows and their
gradients with respect to marker positions; :func:`evaluate_problem` chains
them through the parameterization's Jacobian.

Rows (all mm):

- congruence, one per triangle pair: a p-norm of the differences of the sorted
  sides, ``(sum_i |a_(i) - b_(i)|**p)**(1/p)``, a smooth upper bound of the
  exact ``max_i`` (at most ``3**(1/p)`` times it); the exact value is kept too;
- isosceles, two per triangle: ``a_(2) - a_(1)`` and ``a_(3) - a_(2)``
  (the min of the two is exact in the epigraph form);
- mirror, one per triangle and further vertex of its group: ``|(D - A) . n|``;
- crowding (opt-in, ``ObjectiveSettings.crowding_mm``), one per pair of groups (a group with
  itself included): a smooth count of ALL its triangle pairs within the labeler's tolerance
  (:func:`crowding_rows`), not only the closest; off by default;
- hard: spacing ``d_ij - min_spacing_mm`` within groups and, in the rest pose,
  to neighbouring groups; with ``min_posed_spacing_mm``, the same neighbour
  pairs at least that far apart in each pose of ``structure.pose_to_world``
  (segments folded onto each other); altitude ``h_k - min_altitude_mm``, three per
  triangle (only the smallest binds); optionally the RMS spread about the
  group centroid minus ``min_rms_spread_mm``.

With ``ObjectiveSettings.amplitude_aware`` (opt-in) and a structure that knows its joint
centres, each soft row is divided by the RMS skin-motion factor of its markers
(:func:`joint_amplitude`, relative to a marker 100 mm from every joint, never below 1): a
margin between markers near joints counts in the larger soft-tissue motion there, as the
labeler's tolerance learned from it does.

Sorting is piecewise smooth: the gradient is exact wherever the sides of each
triangle are distinct, which the isosceles rows enforce once ``t > 0``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from layoutopt.margins import (LayoutStructure, LayoutStructureError, check_positions,
                               sorted_sides, tolerance_weights)

__all__ = [
    "ConstraintTerms",
    "LayoutProblem",
    "ObjectiveSettings",
    "Parameterization",
    "ProblemValues",
    "SOFT_KINDS",
    "HARD_KINDS",
    "VisibilityRows",
    "visibility_rows",
    "POSITION_HARD_KINDS",
    "region_rows",
    "constraint_terms",
    "crowding_rows",
    "joint_amplitude",
    "evaluate_problem",
]

#: Row kinds of :class:`ConstraintTerms` (index = code in ``kind``).
SOFT_KINDS = ("congruence", "isosceles", "mirror", "crowding")
#: Hard rows computed from marker positions (:func:`constraint_terms`).
POSITION_HARD_KINDS = ("spacing", "altitude", "rms_spread")
#: All hard row kinds; ``region`` rows come from the parameterization (:func:`region_rows`).
HARD_KINDS = POSITION_HARD_KINDS + ("region", "visibility")
_TINY = 1e-12


@runtime_checkable
class Parameterization(Protocol):
    """Where a layout's markers may go: ``x (n_params,)`` to group-frame positions.

    Each marker is moved by two parameters (surface coordinates u, v).

    Attributes
    ----------
    n_params : int
    bounds : tuple of (n_params,) float arrays
        ``(lower, upper)``.
    param_index : (M, 2) int64
        The two entries of ``x`` that move each marker.
    """

    n_params: int
    bounds: tuple
    param_index: np.ndarray

    def to_positions(self, x) -> np.ndarray:
        """Marker positions ``(M, 3)`` mm in their group frames."""

    def jacobian(self, x) -> np.ndarray:
        """``(M, 3, 2)``: d position[m] / d x[param_index[m, k]]."""


def dense_jacobian(parameterization, x) -> np.ndarray:
    """The full Jacobian ``(M, 3, n_params)`` of a :class:`Parameterization`."""
    local = parameterization.jacobian(x)
    out = np.zeros(local.shape[:2] + (parameterization.n_params,))
    rows = np.arange(local.shape[0])
    for k in range(local.shape[2]):
        np.add.at(out, (rows, slice(None), parameterization.param_index[:, k]), local[:, :, k])
    return out


@dataclass(frozen=True)
class ObjectiveSettings:
    """Settings of the asymmetry objective (mm).

    ``family_scale`` multiplies the epigraph weight of each soft kind
    (``soft_k >= t * w_k * family_scale[kind]``); ``tolerance_aware`` divides
    by the groups' distance spreads (:func:`layoutopt.margins.tolerance_weights`).
    """

    min_spacing_mm: float = 40.0
    min_altitude_mm: float = 15.0
    min_rms_spread_mm: float | None = None
    min_posed_spacing_mm: float | None = None
    p_norm: float = 8.0
    tolerance_aware: bool = True
    family_scale: tuple = (("congruence", 1.0), ("isosceles", 1.0), ("mirror", 1.0))
    #: Opt-in crowding rows (None: off): the labeler's tolerance ``tau`` (mm at the reference
    #: spread) below which a triangle pair counts as confusable (see :func:`crowding_rows`).
    crowding_mm: float | None = None
    crowding_power: float = 4.0
    crowding_softness_mm: float = 2.0
    crowding_scale: float = 1.0
    #: Opt-in: divide each margin row by the skin-motion amplitude of its markers near joints
    #: (:func:`joint_amplitude`); only where the structure has ``joint_centres``. Off by default:
    #: one 300 s design with it (323 evaluations on a loaded machine) labeled no better at "hard"
    #: (0.851 against 0.873 without) and kept less margin (10.9 mm against 12.8).
    amplitude_aware: bool = False

    def __post_init__(self):
        if not self.p_norm >= 2:
            raise ValueError(f"p_norm: expected >= 2 (smooth), got {self.p_norm}")
        scale = dict(self.family_scale)
        if set(scale) != set(SOFT_KINDS[:3]) or not all(v > 0 for v in scale.values()):
            raise ValueError(f"family_scale: expected positive values for {SOFT_KINDS[:3]}, got {scale}")
        if self.crowding_mm is not None and not self.crowding_mm > 0:
            raise ValueError(f"crowding_mm: expected None or > 0 mm, got {self.crowding_mm}")
        for name in ("crowding_power", "crowding_softness_mm", "crowding_scale"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: expected > 0, got {getattr(self, name)}")


@dataclass(frozen=True)
class ConstraintTerms:
    """Constraint rows and their gradients with respect to marker positions.

    Attributes
    ----------
    values : (R,) float, mm
        Smooth row values (soft rows: compared with ``t * weights``; hard rows:
        must be >= 0, thresholds already subtracted).
    exact : (R,) float, mm
        Exact values (differ from ``values`` for congruence only).
    soft : (R,) bool
    kind : (R,) int8
        Index into ``SOFT_KINDS`` for soft rows, ``HARD_KINDS`` for hard rows.
    weights : (R,) float
        Epigraph weight of soft rows (1 for hard rows).
    markers : (Rg, K) int64
        Markers each row of ``gradient_rows`` depends on (padded with 0 and zero gradient).
    gradient : (Rg, K, 3) float
        d value / d position of each of those markers (mm / mm).
    gradient_rows : (Rg,) int64 or None
        The rows ``markers`` and ``gradient`` are of, increasing; None: every row.
    """

    values: np.ndarray
    exact: np.ndarray
    soft: np.ndarray
    kind: np.ndarray
    weights: np.ndarray
    markers: np.ndarray
    gradient: np.ndarray
    gradient_rows: np.ndarray | None = None


def _unit(v, axis=-1):
    n = np.linalg.norm(v, axis=axis, keepdims=True)
    return v / np.where(n > 0, n, 1.0), n[..., 0]


def _from_distances(grad_d, rows_d, pair_index, unit):
    """Rows with gradients w.r.t. distances ``(R, Kd)`` -> markers ``(R, 2Kd)`` and ``(R, 2Kd, 3)``."""
    i, j = pair_index[rows_d, 0], pair_index[rows_d, 1]
    g = grad_d[..., None] * unit[rows_d]
    return np.concatenate([i, j], axis=1), np.concatenate([g, -g], axis=1)



def _congruence_values(sides, ta, tb, p_norm, with_gradient=True):
    """Smooth congruence rows ``(P,)`` of triangle pairs and d row / d sorted sides ``(P, 6)``."""
    d = sides[ta] - sides[tb]
    big = np.abs(d).max(axis=1)
    safe = np.where(big > 0, big, 1.0)
    r = np.abs(d) / safe[:, None]
    norm_r = np.maximum(np.sum(r ** p_norm, axis=1) ** (1 / p_norm), _TINY)
    value = safe * norm_r * (big > 0)
    if not with_gradient:
        return value, big, None
    g = np.sign(d) * (r / norm_r[:, None]) ** (p_norm - 1) * (big > 0)[:, None]
    return value, big, np.concatenate([g, -g], 1)


def crowding_rows(positions, structure: LayoutStructure, settings: ObjectiveSettings, *,
                  with_gradient=True):
    """Opt-in soft rows counting ALL confusable triangle pairs, one per pair of groups.

    The max-min rows only see the closest triangle pair; the labeler confuses every pair
    within its tolerance. For each pair of groups ``(a, b)`` (``a == b``: congruence within
    a group) with triangle pairs ``k`` at smooth congruence ratio ``r_k`` (mm at the reference
    spread, :func:`layoutopt.margins.tolerance_weights`), with ``tau = settings.crowding_mm``,
    ``q = crowding_power`` and ``s = crowding_softness_mm``::

        c_ab = (sum_k (m_k**-q - tau**-q)) ** (-1/q),   m_k = tau - s * log(1 + exp((tau - r_k) / s))

    ``m_k`` is a smooth ``min(r_k, tau)``: pairs beyond ``tau`` add nothing, one pair at ``r``
    gives ``c ~ r``, ``n`` pairs at ``r`` give ``c ~ r * n**(-1/q)``. The row is capped at
    ``4 * tau`` (no pair near); ``m_k`` is floored at 1 mm (zero gradient there).

    Returns
    -------
    values : (R,) float, mm
    group_pairs : (R, 2) int64
    markers : (R, K) int64
        The markers of the two groups, padded with 0 (zero gradient).
    gradient : (R, K, 3) float or None
    """
    p = check_positions(positions, structure)
    tau = float(settings.crowding_mm)
    q, soft = float(settings.crowding_power), float(settings.crowding_softness_mm)
    ta, tb = structure.triangle_pairs.T
    tg = structure.triangle_group
    ga, gb = np.minimum(tg[ta], tg[tb]), np.maximum(tg[ta], tg[tb])
    keys, row = np.unique(ga * structure.n_groups + gb, return_inverse=True)
    row = row.ravel()
    group_pairs = np.stack([keys // structure.n_groups, keys % structure.n_groups], 1).astype(np.int64)
    members = [structure.group_members(g) for g in range(structure.n_groups)]
    cols = [np.unique(np.concatenate([members[a], members[b]])) for a, b in group_pairs]
    width = max((len(c) for c in cols), default=0)
    markers = np.zeros((len(keys), width), np.int64)
    for k, c in enumerate(cols):
        markers[k, :len(c)] = c
    if not ta.size:
        return np.zeros(0), group_pairs, markers, (np.zeros((0, width, 3)) if with_gradient else None)
    sides, side_rows = sorted_sides(p, structure)
    weight = tolerance_weights(structure)[tg[ta], tg[tb]]
    value, _, g_sides = _congruence_values(sides, ta, tb, settings.p_norm, with_gradient)
    ratio = value / weight
    z = (tau - ratio) / soft
    m_raw = tau - soft * np.logaddexp(0.0, z)
    m = np.maximum(m_raw, 1.0)
    u = np.maximum(m ** -q - tau ** -q, 0.0)
    total = np.bincount(row, u, minlength=len(keys))
    cap = 4.0 * tau
    floor = cap ** -q
    c = np.where(total > floor, np.maximum(total, floor) ** (-1.0 / q), cap)
    if not with_gradient:
        return c, group_pairs, markers, None
    # dc / dr_k = S**(-1/q - 1) * m_k**(-q - 1) * sigmoid(z_k)   (zero where capped or floored)
    sig = 0.5 * (1.0 + np.tanh(0.5 * z))
    live = (total[row] > floor) & (m_raw > 1.0)
    dc_dr = np.where(live, np.maximum(total[row], floor) ** (-1.0 / q - 1.0) * m ** (-q - 1.0) * sig, 0.0)
    g_dist = (dc_dr / weight)[:, None] * g_sides                                 # (P, 6)
    dist_index = np.concatenate([side_rows[ta], side_rows[tb]], 1)                # (P, 6)
    n_dist = len(structure.pair_index)
    per_dist = np.bincount((row[:, None] * n_dist + dist_index).ravel(), g_dist.ravel(),
                           minlength=len(keys) * n_dist).reshape(len(keys), n_dist)
    pair = structure.pair_index
    unit, _ = _unit(p[pair[:, 0]] - p[pair[:, 1]])
    dense = np.zeros((len(keys), structure.n_markers, 3))
    for end, sign in ((0, 1.0), (1, -1.0)):
        np.add.at(dense, (slice(None), pair[:, end]), sign * per_dist[:, :, None] * unit[None])
    grad = np.take_along_axis(dense, markers[:, :, None], axis=1)
    for k, cc in enumerate(cols):
        grad[k, len(cc):] = 0.0
    return c, group_pairs, markers, grad


#: Width (mm) of the larger skin motion near a joint centre: the soft-tissue model of
#: :mod:`labeler.simulation` multiplies a marker's amplitude by ``1 + exp(-(d / width)**2)``.
JOINT_AMPLITUDE_WIDTH_MM = 100.0
#: A margin row's amplitude factor is relative to a marker this far from every joint (and never below 1).
JOINT_AMPLITUDE_REFERENCE_MM = 100.0


def joint_amplitude(positions, structure: LayoutStructure):
    """Each marker's skin-motion amplitude factor near joints and its gradient.

    ``h_m = 1 + exp(-(d_m / JOINT_AMPLITUDE_WIDTH_MM)**2)``, ``d_m`` the rest-pose distance
    of marker ``m`` to the nearest of ``structure.joint_centres`` (the factor the simulated
    soft-tissue artifact applies, so a distance between markers near joints spreads more,
    and the labeler learns a wider tolerance for it).

    Returns
    -------
    h : (M,) float
        1 .. 2; ones when the structure has no joint centres.
    dh : (M, 3) float
        d h / d position (group frame).

    Examples
    --------
    >>> from layoutopt.margins import build_layout_structure
    >>> s = build_layout_structure(["a"], [0, 0, 0], joint_centres=[[0.0, 0.0, 0.0]])
    >>> joint_amplitude([[0, 0, 0], [100, 0, 0], [0, 1000, 0]], s)[0].round(3).tolist()
    [2.0, 1.368, 1.0]
    """
    p = np.asarray(positions, dtype=float)
    jc = structure.joint_centres
    if not len(jc):
        return np.ones(len(p)), np.zeros_like(p)
    mg = structure.marker_group
    rot = structure.group_to_world[mg, :3, :3]
    w = np.einsum("mij,mj->mi", rot, p) + structure.group_to_world[mg, :3, 3]
    diff = w[:, None] - jc[None]
    d = np.linalg.norm(diff, axis=2)
    k = np.argmin(d, axis=1)
    near = d[np.arange(len(p)), k]
    e = np.exp(-(near / JOINT_AMPLITUDE_WIDTH_MM) ** 2)
    unit = diff[np.arange(len(p)), k] / np.maximum(near, _TINY)[:, None]
    dh_world = (-2.0 * near / JOINT_AMPLITUDE_WIDTH_MM ** 2 * e)[:, None] * unit
    return 1.0 + e, np.einsum("mji,mj->mi", rot, dh_world)


def _amplitude_scaled(values, exact, markers, grad, h, dh, entries=None, sel=None):
    """Rows divided by the RMS amplitude factor of their markers (relative to the reference, floored at 1).

    ``entries (R, K)``: the markers defining each row's factor (default ``markers``); ``markers``
    and ``grad`` are those of the rows ``sel`` (default all; the same entries, in order) or empty.
    Returns the scaled values, exact values and gradients.
    """
    h_ref = 1.0 + np.exp(-(JOINT_AMPLITUDE_REFERENCE_MM / JOINT_AMPLITUDE_WIDTH_MM) ** 2)
    ent = markers if entries is None else entries
    raw = np.sqrt(np.mean(h[ent] ** 2, axis=1)) / h_ref
    f = np.maximum(raw, 1.0)
    out_v, out_e = values / f, exact / f
    if grad.shape[1] == 0:
        return out_v, out_e, grad
    k = np.arange(len(values)) if sel is None else sel
    fk, live = f[k], (raw[k] > 1.0)
    d_f = (h[markers] / (ent.shape[1] * h_ref ** 2 * raw[k])[:, None])[..., None] * dh[markers]   # (Rk, K, 3)
    grad = grad / fk[:, None, None] - (values[k] / fk ** 2 * live)[:, None, None] * d_f
    return out_v, out_e, grad


def constraint_terms(positions, structure: LayoutStructure,
                     settings: ObjectiveSettings = ObjectiveSettings(), *, soft: bool = True,
                     with_gradient: bool = True, gradient_soft_rows=None) -> ConstraintTerms:
    """All constraint rows at ``positions (M, 3)`` mm with analytic gradients.

    ``soft=False``: the hard rows only (spacing, altitude, spread), the same values; the soft
    rows of a suit of 120 markers are millions of triangle pairs, and repairing a random
    layout needs none of them. ``with_gradient=False``: the same values, ``gradient`` is
    ``(R, 0, 3)`` and the soft rows' ``markers`` are 0 (the gradients of a large suit's soft
    rows are gigabytes). ``gradient_soft_rows`` (increasing indices into the soft rows): only
    the congruence rows among them get gradients (``gradient_rows`` says which rows have them).

    Examples
    --------
    >>> from layoutopt.margins import build_layout_structure
    >>> s = build_layout_structure(["a"], [0, 0, 0])
    >>> t = constraint_terms([[0, 0, 0], [50, 0, 0], [0, 70, 0]], s)
    >>> t.values[t.soft].round(3).tolist()  # isosceles: 70 - 50, sqrt(7400) - 70
    [20.0, 16.023]
    """
    p = check_positions(positions, structure)
    pair = structure.pair_index
    unit, _ = _unit(p[pair[:, 0]] - p[pair[:, 1]])
    sides, side_rows = sorted_sides(p, structure)
    weight = tolerance_weights(structure) if settings.tolerance_aware else \
        np.ones((structure.n_groups,) * 2)
    scale = dict(settings.family_scale)
    tg, mg = structure.triangle_group, structure.marker_group
    blocks = []  # (values, exact, soft, kind, weights, markers, gradient)
    # margins near joints count in the larger skin motion there (the labeler's wider tolerance)
    amp = joint_amplitude(p, structure) if (settings.amplitude_aware and soft and
                                            len(structure.joint_centres)) else None

    # congruence: p-norm of sorted side differences
    ta, tb = structure.triangle_pairs.T
    if ta.size and soft:
        d = sides[ta] - sides[tb]
        big = np.abs(d).max(axis=1)
        safe = np.where(big > 0, big, 1.0)
        r = np.abs(d) / safe[:, None]
        norm_r = np.maximum(np.sum(r ** settings.p_norm, axis=1) ** (1 / settings.p_norm), _TINY)
        value = safe * norm_r * (big > 0)
        sel = None
        if with_gradient and gradient_soft_rows is not None:
            sel = np.asarray(gradient_soft_rows, np.int64)
            sel = sel[sel < len(ta)]
        if with_gradient:
            k = slice(None) if sel is None else sel
            g = np.sign(d[k]) * (r[k] / norm_r[k, None]) ** (settings.p_norm - 1) * (big[k] > 0)[:, None]
            markers, grad = _from_distances(np.concatenate([g, -g], 1),
                                            np.concatenate([side_rows[ta[k]], side_rows[tb[k]]], 1), pair, unit)
        else:
            markers, grad = np.zeros((len(value), 0), np.int64), np.zeros((len(value), 0, 3))
        if amp is not None:
            rows_all = np.concatenate([side_rows[ta], side_rows[tb]], 1)
            entries = np.concatenate([pair[rows_all, 0], pair[rows_all, 1]], axis=1)
            value, big, grad = _amplitude_scaled(value, big, markers, grad, *amp, entries=entries, sel=sel)
        blocks.append((value, big, True, 0, weight[tg[ta], tg[tb]] * scale["congruence"], markers, grad, sel))

    # isosceles: consecutive sorted side differences
    n_tri = len(sides)
    if soft:
        value = np.concatenate([sides[:, 1] - sides[:, 0], sides[:, 2] - sides[:, 1]])
        rows_d = np.concatenate([side_rows[:, [1, 0]], side_rows[:, [2, 1]]])
        markers, grad = _from_distances(np.tile([1.0, -1.0], (2 * n_tri, 1)), rows_d, pair, unit)
        exact = value
        if amp is not None:
            value, exact, grad = _amplitude_scaled(value, value, markers, grad, *amp)
        blocks.append((value, exact, True, 1, np.tile(weight[tg, tg], 2) * scale["isosceles"], markers, grad, None))

    # mirror: |u| of each further vertex from each triangle plane
    mc = structure.mirror_combos
    if mc.size and soft:
        a, b, c, dd = (p[mc[:, k]] for k in range(4))
        pb, pc, pd = b - a, c - a, dd - a
        cross = np.cross(pb, pc)
        n_hat, s = _unit(cross)
        s = np.maximum(s, _TINY)
        num = np.einsum("qi,qi->q", pd, cross)
        u = num / s
        sign = np.sign(u)[:, None]
        dn = [np.cross(pc, pd), np.cross(pd, pb), cross]          # d num / d B, C, D
        ds = [np.cross(pc, n_hat), np.cross(n_hat, pb)]           # d s / d B, C
        g_b = (dn[0] - u[:, None] * ds[0]) / s[:, None]
        g_c = (dn[1] - u[:, None] * ds[1]) / s[:, None]
        g_d = dn[2] / s[:, None]
        grad = sign[:, None] * np.stack([-(g_b + g_c + g_d), g_b, g_c, g_d], axis=1)
        value = exact = np.abs(u)
        if amp is not None:
            value, exact, grad = _amplitude_scaled(value, exact, mc, grad, *amp)
        blocks.append((value, exact, True, 2,
                       weight[mg[mc[:, 0]], mg[mc[:, 0]]] * scale["mirror"], mc, grad, None))

    # crowding (opt-in): every triangle pair within the labeler's tolerance, per pair of groups
    if settings.crowding_mm is not None and soft and ta.size:
        value, _, markers, grad = crowding_rows(p, structure, settings, with_gradient=with_gradient)
        if not with_gradient:
            markers, grad = np.zeros((len(value), 0), np.int64), np.zeros((len(value), 0, 3))
        blocks.append((value, value, True, 3, np.full(len(value), settings.crowding_scale),
                       markers, grad, None))

    # spacing within groups (group frame) and to neighbouring groups (rest pose, world)
    dist = np.linalg.norm(p[pair[:, 0]] - p[pair[:, 1]], axis=1)
    blocks.append((dist - settings.min_spacing_mm, dist - settings.min_spacing_mm, False, 0,
                   np.ones(len(pair)), pair, np.stack([unit, -unit], axis=1), None))
    cp = structure.cross_spacing_pairs
    if cp.size:
        rot = structure.group_to_world[:, :3, :3]
        w = np.einsum("mij,mj->mi", rot[mg], p) + structure.group_to_world[mg, :3, 3]
        e, dw = _unit(w[cp[:, 0]] - w[cp[:, 1]])
        g_i = np.einsum("cji,cj->ci", rot[mg[cp[:, 0]]], e)
        g_j = -np.einsum("cji,cj->ci", rot[mg[cp[:, 1]]], e)
        blocks.append((dw - settings.min_spacing_mm, dw - settings.min_spacing_mm, False, 0,
                       np.ones(len(cp)), cp, np.stack([g_i, g_j], axis=1), None))
        if settings.min_posed_spacing_mm is not None:
            # the same pairs in the poses where neighbouring segments fold onto each other
            for pose in structure.pose_to_world:
                rot = pose[:, :3, :3]
                w = np.einsum("mij,mj->mi", rot[mg], p) + pose[mg, :3, 3]
                e, dw = _unit(w[cp[:, 0]] - w[cp[:, 1]])
                g_i = np.einsum("cji,cj->ci", rot[mg[cp[:, 0]]], e)
                g_j = -np.einsum("cji,cj->ci", rot[mg[cp[:, 1]]], e)
                v = dw - settings.min_posed_spacing_mm
                blocks.append((v, v, False, 0, np.ones(len(cp)), cp, np.stack([g_i, g_j], axis=1), None))

    # altitude onto each side: |(B - A) x (C - A)| / side
    tri = structure.triangles
    a, b, c = (p[tri[:, k]] for k in range(3))
    n_hat, s = _unit(np.cross(b - a, c - a))
    ds_b, ds_c = np.cross(c - a, n_hat), np.cross(n_hat, b - a)
    ds = np.stack([-(ds_b + ds_c), ds_b, ds_c], axis=1)                 # (T, 3 vertices, 3)
    side_len = np.maximum(dist[structure.triangle_sides], _TINY)        # (T, 3), side k opposite vertex k
    value = s[:, None] / side_len - settings.min_altitude_mm
    # side k joins vertices (k+1, k+2); d side_k / d vertex = +-unit along it
    grad = ds[:, None] / side_len[:, :, None, None]                     # (T, side k, vertex, 3)
    for k in range(3):
        v1, v2 = (k + 1) % 3, (k + 2) % 3
        e, _ = _unit(p[tri[:, v1]] - p[tri[:, v2]])
        coef = (s / side_len[:, k] ** 2)[:, None]
        grad[:, k, v1] -= coef * e
        grad[:, k, v2] += coef * e
    blocks.append((value.T.ravel(), value.T.ravel(), False, 1, np.ones(3 * n_tri),
                   np.tile(tri, (3, 1)), grad.transpose(1, 0, 2, 3).reshape(-1, 3, 3), None))

    if settings.min_rms_spread_mm is not None:
        for g in range(structure.n_groups):
            m = structure.group_members(g)
            centred = p[m] - p[m].mean(axis=0)
            rms = np.sqrt(np.mean(np.sum(centred ** 2, axis=1)))
            grad = centred / (len(m) * max(rms, 1e-12))
            blocks.append((np.array([rms - settings.min_rms_spread_mm]),
                           np.array([rms - settings.min_rms_spread_mm]), False, 2, np.ones(1),
                           m[None], grad[None], None))

    width = max(blk[5].shape[1] for blk in blocks)
    cols, rows, offset, subset = [], [], 0, False
    for values, exact, soft, kind, weights, markers, grad, sel in blocks:
        pad = width - markers.shape[1]
        cols.append((values, exact, np.full(len(values), soft), np.full(len(values), kind, np.int8),
                     weights, np.pad(markers, ((0, 0), (0, pad))),
                     np.pad(grad, ((0, 0), (0, pad), (0, 0))) if with_gradient else np.zeros((len(values), 0, 3))))
        rows.append(offset + (np.arange(len(values)) if sel is None else sel))
        subset |= sel is not None
        offset += len(values)
    value_parts = [np.concatenate(part) for part in zip(*[c[:5] for c in cols])]
    markers = np.concatenate([c[5] for c in cols])
    gradient = np.concatenate([c[6] for c in cols])
    return ConstraintTerms(*value_parts, markers, gradient, np.concatenate(rows) if subset else None)


@dataclass(frozen=True)
class LayoutProblem:
    """A design problem: the layout's structure, where markers may go, the settings."""

    structure: LayoutStructure
    parameterization: Parameterization
    settings: ObjectiveSettings = field(default_factory=ObjectiveSettings)
    #: Optional :class:`VisibilityRows`: keep every marker where the cameras see it.
    visibility: object = None

    def __post_init__(self):
        if not isinstance(self.parameterization, Parameterization):
            raise LayoutStructureError(
                f"parameterization: expected a Parameterization, got {type(self.parameterization).__name__}")
        index = np.asarray(self.parameterization.param_index)
        if index.shape != (self.structure.n_markers, 2):
            raise LayoutStructureError(
                f"parameterization.param_index: expected shape ({self.structure.n_markers}, 2), "
                f"got {index.shape}")


@dataclass(frozen=True)
class ProblemValues:
    """Constraint rows at ``x`` with gradients with respect to ``x``.

    Values over all rows: ``soft_* (Rs,)``, ``hard_* (Rh,)``; Jacobians over the
    rows asked for: ``soft_jac (rs, n_params)``, ``hard_jac (rh, n_params)``; ``score`` is the
    exact objective ``min(exact_soft / soft_weights)`` (mm at the reference
    spread) and ``violation_mm`` the largest hard-constraint shortfall (0 when
    feasible).
    """

    soft_values: np.ndarray
    soft_weights: np.ndarray
    soft_exact: np.ndarray
    soft_kind: np.ndarray
    soft_jac: np.ndarray
    hard_values: np.ndarray
    hard_kind: np.ndarray
    hard_jac: np.ndarray
    score: float
    violation_mm: float


#: A marker's allowed-region margin (about -0.5 .. 0.5) is scaled to mm-like rows by this.
REGION_SCALE_MM = 20.0


def region_rows(param, x, *, with_jacobian=True):
    """Hard rows keeping each marker inside its allowed region, if the parameterization has one.

    A parameterization with ``regions`` and a ``region_margin(x) -> (value (M,), grad (M, 2))``
    method (:class:`layoutopt.surface.SurfaceParameterization`) gives one row per marker,
    ``REGION_SCALE_MM * value >= 0``; the box bounds alone cannot exclude zones and bands.

    Returns
    -------
    None, or (values (M,), jacobian (M, n_params)) ; the Jacobian is empty (M, 0) without it.
    """
    if getattr(param, "regions", None) is None or not hasattr(param, "region_margin"):
        return None
    value, grad = param.region_margin(x)
    values = REGION_SCALE_MM * np.asarray(value, dtype=float)
    if not with_jacobian:
        return values, np.zeros((len(values), 0))
    index = np.asarray(param.param_index)
    jac = np.zeros((len(values), param.n_params))
    rows = np.arange(len(values))
    jac[rows, index[:, 0]] = REGION_SCALE_MM * grad[:, 0]
    jac[rows, index[:, 1]] = REGION_SCALE_MM * grad[:, 1]
    return values, jac


@dataclass(frozen=True, eq=False)
class VisibilityRows:
    """Hard rows ``VISIBILITY_SCALE_MM * (seen(u, v) - min_fraction) >= 0``, one per marker.

    ``field`` is a :class:`layoutopt.visibility.VisibilityField` (seen fraction
    over each group's chart, with its gradient); ``group_of_marker (M,)`` names
    each marker's group.
    """

    field: object
    group_of_marker: tuple
    min_fraction: float = 0.85


#: A marker's seen fraction (0..1) is scaled to mm-like rows by this.
VISIBILITY_SCALE_MM = 50.0


def visibility_rows(problem: LayoutProblem, x, *, with_jacobian=True):
    """The :class:`VisibilityRows` of ``problem`` at ``x``: None, or (values (M,), jacobian (M, n_params))."""
    vis = problem.visibility
    if vis is None:
        return None
    param = problem.parameterization
    uv = np.asarray(x, dtype=float).reshape(-1, 2)
    groups = np.asarray(vis.group_of_marker)
    values = np.empty(len(uv))
    grad = np.empty((len(uv), 2))
    for name in dict.fromkeys(vis.group_of_marker):
        idx = np.flatnonzero(groups == name)
        values[idx], grad[idx, 0], grad[idx, 1] = vis.field(name, uv[idx, 0], uv[idx, 1])
    values = VISIBILITY_SCALE_MM * (values - vis.min_fraction)
    if not with_jacobian:
        return values, np.zeros((len(values), 0))
    index = np.asarray(param.param_index)
    jac = np.zeros((len(values), param.n_params))
    rows = np.arange(len(values))
    jac[rows, index[:, 0]] = VISIBILITY_SCALE_MM * grad[:, 0]
    jac[rows, index[:, 1]] = VISIBILITY_SCALE_MM * grad[:, 1]
    return values, jac


def evaluate_problem(problem: LayoutProblem, x, *, with_jacobian=True, soft_rows=None,
                     hard_rows=None) -> ProblemValues:
    """Rows of ``problem`` at parameters ``x (n_params,)`` and their Jacobians.

    ``soft_rows`` / ``hard_rows`` (index arrays, default all) choose the rows
    whose Jacobian is computed: ``soft_jac`` is ``(len(soft_rows), n_params)``.
    Values and ``score`` always cover every row.
    """
    param = problem.parameterization
    x = np.asarray(x, dtype=float)
    terms = constraint_terms(param.to_positions(x), problem.structure, problem.settings,
                             with_gradient=with_jacobian,
                             gradient_soft_rows=None if soft_rows is None else np.unique(soft_rows))
    region = region_rows(param, x, with_jacobian=with_jacobian)  # hard rows after the position ones
    seen = visibility_rows(problem, x, with_jacobian=with_jacobian)
    if seen is not None:       # after the region rows, as one block of per-marker rows
        kinds = np.concatenate([np.full(0 if region is None else len(region[0]), HARD_KINDS.index("region")),
                                np.full(len(seen[0]), HARD_KINDS.index("visibility"))]).astype(np.int8)
        region = seen if region is None else (np.concatenate([region[0], seen[0]]),
                                              np.concatenate([region[1], seen[1]]))
    else:
        kinds = None if region is None else np.full(len(region[0]), HARD_KINDS.index("region"), np.int8)
    soft_index, hard_index = np.flatnonzero(terms.soft), np.flatnonzero(~terms.soft)
    n_position_hard = len(hard_index)
    n_hard = n_position_hard + (0 if region is None else len(region[0]))
    soft_rows = np.arange(len(soft_index)) if soft_rows is None else np.asarray(soft_rows, np.int64)
    hard_rows = np.arange(n_hard) if hard_rows is None else np.asarray(hard_rows, np.int64)
    position_hard_rows = hard_rows[hard_rows < n_position_hard]
    n = param.n_params
    if with_jacobian:
        rows = np.concatenate([soft_index[soft_rows], hard_index[position_hard_rows]])
        at = rows if terms.gradient_rows is None else np.searchsorted(terms.gradient_rows, rows)
        markers = terms.markers[at]
        local = param.jacobian(x)                                      # (M, 3, 2)
        g = np.einsum("rkc,rkcp->rkp", terms.gradient[at], local[markers])
        cols = np.asarray(param.param_index)[markers]                  # (R, K, 2)
        flat = np.arange(len(rows))[:, None, None] * n + cols
        jac = np.bincount(flat.ravel(), g.ravel(), minlength=len(rows) * n).reshape(-1, n)
    else:
        jac = np.zeros((len(soft_rows) + len(position_hard_rows), 0))
    soft = terms.soft
    ratio = terms.exact[soft] / terms.weights[soft]
    hard = terms.values[~soft]
    hard_kind = terms.kind[~soft]
    hard_jac = jac[len(soft_rows):]
    if region is not None:
        values, rjac = region
        hard = np.concatenate([hard, values])
        hard_kind = np.concatenate([hard_kind, kinds])
        if with_jacobian:
            hard_jac = np.concatenate([hard_jac, rjac[hard_rows[hard_rows >= n_position_hard] - n_position_hard]])
    return ProblemValues(
        soft_values=terms.values[soft], soft_weights=terms.weights[soft],
        soft_exact=terms.exact[soft], soft_kind=terms.kind[soft], soft_jac=jac[:len(soft_rows)],
        hard_values=hard, hard_kind=hard_kind, hard_jac=hard_jac,
        score=float(ratio.min()) if ratio.size else float("inf"),
        violation_mm=float(max(0.0, -hard.min())) if hard.size else 0.0)
