"""Linear blend skinning: pose any surface point with the skeleton's segments.

A point at rest ``p`` with segment weights ``w_s`` is posed as
``sum_s w_s * X_s(t) @ inv(R_s) @ p``, where ``X_s(t)`` is the segment's
world-from-segment transform at frame t and ``R_s`` its rest transform. A point
weighted 1 on one segment moves rigidly with it; points in a joint band blend
the transforms of the segments around the joint, as skin does.
"""
from __future__ import annotations

import logging

import numpy as np

from body_models.errors import BodyModelError

logger = logging.getLogger(__name__)

N_INFLUENCES = 4
_CHUNK_FRAMES = 64


class SkinningError(BodyModelError):
    """Bad input to a skinning function (names what was expected and what arrived)."""


def _check(name, value, shape, dtype=np.float64):
    """One validation helper: ``shape`` uses None for free sizes."""
    array = np.asarray(value, dtype=dtype)
    if array.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, array.shape)):
        pretty = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise SkinningError(f"Expected `{name}` to have shape {pretty}, got {array.shape}")
    return array


def _dense_weights(skin_index, skin_weight, n_segments):
    """(P, S) weight matrix, rows normalised to sum 1; index -1 (or weight 0) is ignored."""
    used = (skin_index >= 0) & (skin_weight != 0)
    if np.any(skin_index[used] >= n_segments):
        raise SkinningError(f"Expected `skin_index` in [-1, {n_segments - 1}], got max {int(skin_index.max())}")
    if np.any(skin_weight < 0) or not np.all(np.isfinite(skin_weight)):
        raise SkinningError("Expected `skin_weight` finite and >= 0, got negative or non-finite weights")
    dense = np.zeros((len(skin_index), n_segments))
    rows = np.broadcast_to(np.arange(len(skin_index))[:, None], skin_index.shape)
    np.add.at(dense, (rows[used], skin_index[used]), skin_weight[used])
    total = dense.sum(axis=1, keepdims=True)
    empty = np.flatnonzero(total[:, 0] <= 0)
    if len(empty):
        raise SkinningError(f"Expected every point to have a positive weight, got none for points {empty[:10].tolist()}")
    return dense / total


def skin_points(transforms, rest_transforms, points, skin_index, skin_weight) -> np.ndarray:
    """Pose points by linear blend skinning.

    Parameters
    ----------
    transforms : (T, S, 4, 4) or (S, 4, 4) float
        World-from-segment transforms of the posed frames (mm).
    rest_transforms : (S, 4, 4) float
        World-from-segment transforms at rest.
    points : (P, 3) float, mm
        Points at rest (world).
    skin_index : (P, K) int
        Segment indices influencing each point; -1 for an unused slot.
    skin_weight : (P, K) float
        Their weights (renormalised to sum 1 per point).

    Returns
    -------
    (T, P, 3) or (P, 3) float64, mm
        Posed points.

    Raises
    ------
    SkinningError
        Shapes do not match, an index is out of range, a weight is negative,
        or a point has no weight.

    Examples
    --------
    >>> rest = np.stack([np.eye(4), np.eye(4)])
    >>> moved = rest.copy(); moved[1, :3, 3] = [0, 0, 10]
    >>> skin_points(moved, rest, [[1.0, 2, 3]], [[0, 1]], [[0.5, 0.5]]).tolist()
    [[1.0, 2.0, 8.0]]
    """
    x = np.asarray(transforms, dtype=np.float64)
    single = x.ndim == 3
    if single:
        x = x[None]
    rest = _check("rest_transforms", rest_transforms, (None, 4, 4))
    n_segments = len(rest)
    x = _check("transforms", x, (None, n_segments, 4, 4))
    p = _check("points", points, (None, 3))
    index = _check("skin_index", skin_index, (len(p), None), dtype=np.int64)
    weight = _check("skin_weight", skin_weight, index.shape)
    dense = _dense_weights(index, weight, n_segments)
    try:
        rest_inv = np.linalg.inv(rest)
    except np.linalg.LinAlgError:
        raise SkinningError("Expected invertible `rest_transforms`, got a singular matrix") from None
    n_frames = len(x)
    out = np.empty((n_frames, len(p), 3))
    homogeneous = np.c_[p, np.ones(len(p))]
    # Points weighted 1 on one segment ("rigid") are grouped by segment into
    # contiguous blocks of a work array, so each block is one matrix product
    # written in place; blended points accumulate per influencing segment.
    dominant = np.argmax(dense, axis=1)
    rigid = dense[np.arange(len(p)), dominant] == 1.0
    order = np.lexsort((dominant, ~rigid))  # rigid first, by segment
    inverse = np.empty_like(order)
    inverse[order] = np.arange(len(order))
    h = homogeneous[order]
    n_rigid = int(rigid.sum())
    bounds = np.searchsorted(dominant[order][:n_rigid], np.arange(n_segments + 1))
    blended = dense[order][n_rigid:]
    blended_rows = [n_rigid + np.flatnonzero(blended[:, s] > 0) for s in range(n_segments)]
    for start in range(0, n_frames, _CHUNK_FRAMES):
        stop = min(start + _CHUNK_FRAMES, n_frames)
        m = (x[start:stop] @ rest_inv)[:, :, :3, :]  # (Tc, S, 3, 4) skinning matrices
        acc = np.zeros((len(p), (stop - start) * 3))
        for s in range(n_segments):
            matrix = m[:, s].reshape(-1, 4).T  # (4, Tc*3)
            a, b = bounds[s], bounds[s + 1]
            if b > a:
                np.matmul(h[a:b], matrix, out=acc[a:b])
            rows = blended_rows[s]
            if len(rows):
                acc[rows] += (h[rows] @ matrix) * blended[rows - n_rigid, s, None]
        out[start:stop] = np.transpose(acc.reshape(len(p), stop - start, 3)[inverse], (1, 0, 2))
    return out[0] if single else out


def surface_skin_weights(vertex_skin_index, vertex_skin_weight, faces, face_index, barycentric, *, n_influences: int = N_INFLUENCES):
    """Skin weights of surface points, interpolated from their triangle's vertices.

    The weights of the three corners are blended with the barycentric
    coordinates; equal segment indices are merged, the ``n_influences``
    largest kept and renormalised.

    Parameters
    ----------
    vertex_skin_index : (V, K) int
        Segment indices of each vertex (-1 unused).
    vertex_skin_weight : (V, K) float
        Their weights.
    faces : (F, 3) int
        Triangles.
    face_index : (P,) int
        Triangle of each point.
    barycentric : (P, 3) float
        Barycentric coordinates of each point in its triangle (sum 1).
    n_influences : int, keyword-only
        Influences kept per point (default 4).

    Returns
    -------
    skin_index : (P, n_influences) int64
        Largest weight first; -1 in unused slots.
    skin_weight : (P, n_influences) float64
        Rows sum to 1; 0 in unused slots.

    Raises
    ------
    SkinningError
        Shapes or indices do not match.

    Examples
    --------
    >>> index = np.array([[0, -1], [1, -1], [1, 2]])
    >>> weight = np.array([[1.0, 0], [1.0, 0], [0.5, 0.5]])
    >>> i, w = surface_skin_weights(index, weight, [[0, 1, 2]], [0], [[0.5, 0.25, 0.25]], n_influences=2)
    >>> i.tolist(), w.round(3).tolist()
    ([[0, 1]], [[0.571, 0.429]])
    """
    v_index = _check("vertex_skin_index", vertex_skin_index, (None, None), dtype=np.int64)
    v_weight = _check("vertex_skin_weight", vertex_skin_weight, v_index.shape)
    f = _check("faces", faces, (None, 3), dtype=np.int64)
    fi = _check("face_index", face_index, (None,), dtype=np.int64)
    bary = _check("barycentric", barycentric, (len(fi), 3))
    if len(f) and (f.min() < 0 or f.max() >= len(v_index)):
        raise SkinningError(f"Expected `faces` to index {len(v_index)} vertices, got indices {int(f.min())}..{int(f.max())}")
    if len(fi) and (fi.min() < 0 or fi.max() >= len(f)):
        raise SkinningError(f"Expected `face_index` in [0, {len(f) - 1}], got {int(fi.min())}..{int(fi.max())}")
    if not n_influences >= 1:
        raise SkinningError(f"Expected `n_influences` >= 1, got {n_influences}")
    n_segments = int(max(v_index.max(initial=-1), 0)) + 1
    corners = f[fi]  # (P, 3)
    idx = v_index[corners]  # (P, 3, K)
    wt = v_weight[corners] * bary[:, :, None]
    used = (idx >= 0) & (wt > 0)
    dense = np.zeros((len(fi), max(n_segments, n_influences)))
    rows = np.broadcast_to(np.arange(len(fi))[:, None, None], idx.shape)
    np.add.at(dense, (rows[used], idx[used]), wt[used])
    order = np.argsort(-dense, axis=1, kind="stable")[:, :n_influences]
    top = np.take_along_axis(dense, order, axis=1)
    total = top.sum(axis=1, keepdims=True)
    weight = np.divide(top, total, out=np.zeros_like(top), where=total > 0)
    index = np.where(weight > 0, order, -1).astype(np.int64)
    return index, weight
