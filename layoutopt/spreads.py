"""Margins in soft-tissue units: how much each marker distance moves with the skin.

The labeler tells markers apart by their distances, and accepts a distance
within a few spreads of its model (:data:`labeler.markerset.DEFAULT_TOLERANCE_SCALE`,
3). What matters for labeling is therefore not a margin in millimetres but the
margin divided by how much the distances it compares move. This module
measures that spread under the very model ``layoutopt score`` simulates
(:func:`labeler.simulation.simulate_observations` with the soft-tissue
artifact, on the synthetic motion library, rigid skinning), and divides the
congruence, polyhedron, mirror and isosceles margins by it:

- the spread of a within-group pair ``(i, j)`` is the standard deviation of
  its distance over the library frames, pooled over several draws of the
  soft-tissue field (``seeds``), mm;
- the labeler takes a distance ``d1`` for a model distance ``d2`` when it lies
  within 3 spreads of it: two distances compared are told apart by
  ``|d1 - d2| / max(s1, s2)`` spreads (the larger spread: the wider of the two
  acceptance windows). Congruence (per sorted side), isosceles and polyhedron
  (per matched pair) values are each difference over that spread, the largest
  over the sides or pairs compared (the same max-min structure as the mm
  margins, in spreads); the mirror height of ``D`` over the plane ``ABC``
  moves like ``D``'s distances to ``A, B, C``: its spread is their RMS.
"""
from __future__ import annotations

import math

import numpy as np

from labeler.simulation import place_markers, simulate_observations
from layoutopt.margins import LayoutStructure, check_positions, polyhedron_distance, sorted_sides
from layoutopt.scoring import LIBRARY, layout_markerset, scoring_motion

__all__ = ["DEFAULT_SPREAD_FRAMES", "pair_distance_spreads", "sigma_margins", "SIGMA_KEYS"]

#: Library frames simulated per draw of the soft-tissue field.
DEFAULT_SPREAD_FRAMES = 600

#: Keys of :func:`sigma_margins` (the ``layoutopt check`` keys).
SIGMA_KEYS = ("congruence_margin_sigma", "polyhedron_margin_sigma", "mirror_margin_sigma",
              "isosceles_margin_sigma")


def pair_distance_spreads(layout, body, *, frames: int = DEFAULT_SPREAD_FRAMES, sta_mm: float = 5.0,
                          seeds=(0, 1), skinning: str = "rigid") -> np.ndarray:
    """Spread of every within-group marker distance over the motion library, mm.

    Parameters
    ----------
    layout : layoutopt.layout_file.Layout
    body : body_models.mesh.Body
    frames : int
        Library frames per draw.
    sta_mm : float, mm
        Soft-tissue artifact amplitude (``layoutopt score --sta-mm``; 5 by default, 10 at "hard").
    seeds : sequence of int
        Draws of the soft-tissue field (and of the library's motions) pooled.
    skinning : {"rigid", "surface"}

    Returns
    -------
    (M, M) float64, mm
        Standard deviation of ``|p_i - p_j|`` over the frames (deviations from each
        draw's own mean, pooled); NaN for markers of different groups, 0 on the diagonal.
    """

    truth = layout_markerset(layout)
    radius = float(np.median(layout.marker_diameter_mm)) / 2.0 if layout.marker_diameter_mm is not None else 7.0
    placed = place_markers(body, truth, marker_radius_mm=radius, skinning=skinning)
    mg = np.asarray(layout.marker_group)
    same = mg[:, None] == mg[None]
    sq, n = np.zeros(same.shape), 0
    for seed in seeds:
        motion = scoring_motion(body, LIBRARY, frames=frames, rng=int(seed))
        obs = simulate_observations(body, placed, motion, noise_mm=0.0, sta_mm=sta_mm, cameras=0, ghosts=0,
                                    dropout=0.0, shuffle=False, rng=int(seed))
        p = obs.true_positions                                         # (T, M, 3)
        d = np.linalg.norm(p[:, :, None] - p[:, None], axis=3)         # (T, M, M)
        sq += ((d - d.mean(axis=0)) ** 2).sum(axis=0)
        n += len(d)
    spread = np.sqrt(sq / max(n - len(seeds), 1))
    spread[~same] = np.nan
    return spread


def sigma_margins(positions, structure: LayoutStructure, spreads) -> dict:
    """Congruence, polyhedron (one marker missing), mirror and isosceles margins in spreads.

    Parameters
    ----------
    positions : (M, 3) float, mm
        Marker centres in their group frames.
    structure : LayoutStructure
    spreads : (M, M) float, mm
        Within-group distance spreads (:func:`pair_distance_spreads`).

    Returns
    -------
    dict
        The :data:`SIGMA_KEYS` (dimensionless; NaN when there is nothing to measure).

    Examples
    --------
    >>> from layoutopt.margins import build_layout_structure
    >>> s = build_layout_structure(["a"], [0, 0, 0])
    >>> sigma_margins([[0, 0, 0], [30, 0, 0], [0, 40, 0]], s, np.full((3, 3), 2.0))["isosceles_margin_sigma"]
    5.0
    """
    p = check_positions(positions, structure)
    spreads = np.asarray(spreads, dtype=float)
    if spreads.shape != (structure.n_markers,) * 2:
        raise ValueError(f"spreads: expected shape {(structure.n_markers,) * 2}, got {spreads.shape}")
    pair = structure.pair_index
    pair_spread = np.maximum(spreads[pair[:, 0], pair[:, 1]], 1e-9)
    sides, rows = sorted_sides(p, structure)
    side_spread = pair_spread[rows]
    out = {}
    ta, tb = structure.triangle_pairs.T
    if ta.size:
        ratio = np.abs(sides[ta] - sides[tb]) / np.maximum(side_spread[ta], side_spread[tb])
        out["congruence_margin_sigma"] = float(ratio.max(axis=1).min())
    else:
        out["congruence_margin_sigma"] = math.nan
    iso = np.minimum((sides[:, 1] - sides[:, 0]) / np.maximum(side_spread[:, 1], side_spread[:, 0]),
                     (sides[:, 2] - sides[:, 1]) / np.maximum(side_spread[:, 2], side_spread[:, 1]))
    out["isosceles_margin_sigma"] = float(iso.min()) if iso.size else math.nan
    mc = structure.mirror_combos
    if mc.size:
        normal = np.cross(p[mc[:, 1]] - p[mc[:, 0]], p[mc[:, 2]] - p[mc[:, 0]])
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
        height = np.abs(np.einsum("qi,qi->q", p[mc[:, 3]] - p[mc[:, 0]], normal))
        s = np.sqrt(np.mean(np.stack([spreads[mc[:, 3], mc[:, k]] for k in range(3)]) ** 2, axis=0))
        out["mirror_margin_sigma"] = float((height / np.maximum(s, 1e-9)).min())
    else:
        out["mirror_margin_sigma"] = math.nan
    dist = np.linalg.norm(p[:, None] - p[None], axis=2)
    members = [structure.group_members(g) for g in range(structure.n_groups)]
    poly = math.inf   # the smallest: each pair's search stops at once above the smallest so far
    for a, b in structure.group_pairs:
        ia, ib = np.ix_(members[a], members[a]), np.ix_(members[b], members[b])
        poly = min(poly, polyhedron_distance(dist[ia], dist[ib], drop_one=True, scale_a=spreads[ia],
                                             scale_b=spreads[ib], bound=poly)[0])
    out["polyhedron_margin_sigma"] = float(poly) if structure.group_pairs.size else math.nan
    return out
