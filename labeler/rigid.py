"""Least-squares rigid fits of group models onto observed points, many at once.

The weighted Kabsch solution, batched over fits: used to estimate the
markers a group is missing from the ones it shows (each frame's answer in
:mod:`labeler.search`, a whole trial in :mod:`labeler.trajectories`).
"""
from __future__ import annotations

import numpy as np

__all__ = ["fit_rigid"]


def fit_rigid(model: np.ndarray, observed: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Model points moved by the proper rigid motion that best fits the observed ones.

    Parameters
    ----------
    model : (B, S, 3) float, mm
        Model positions of each fit's points (any frame).
    observed : (B, S, 3) float, mm
        Observed positions; only the rows with ``weight > 0`` are read (NaN allowed elsewhere).
    weight : (B, S) float or bool
        Weight of each point in the fit; each fit needs 3 non-collinear
        weighted points for a unique answer.

    Returns
    -------
    (B, S, 3) float64, mm
        Every model point at the fitted pose (rotation with determinant +1,
        so a mirror image of the model is never produced).

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> p = np.array([[[0., 0, 0], [100, 0, 0], [0, 60, 0], [20, 10, 50]]])
    >>> q = Rotation.from_euler("z", 30, degrees=True).apply(p[0])[None] + 7.0
    >>> w = np.array([[1.0, 1.0, 1.0, 0.0]])
    >>> np.allclose(fit_rigid(p, np.where(w[..., None] > 0, q, np.nan), w), q)
    True
    """
    p = np.asarray(model, dtype=np.float64)
    w = np.asarray(weight, dtype=np.float64)
    w = np.where(np.isfinite(w), w, 0.0)
    q = np.where(w[..., None] > 0, np.asarray(observed, dtype=np.float64), 0.0)
    q = np.where(np.isfinite(q), q, 0.0)
    wsum = np.maximum(w.sum(axis=1, keepdims=True), 1e-12)
    cp = (p * w[..., None]).sum(axis=1) / wsum
    cq = (q * w[..., None]).sum(axis=1) / wsum
    pc = p - cp[:, None]
    h = np.matmul((pc * w[..., None]).transpose(0, 2, 1), q - cq[:, None])
    u, _, vt = np.linalg.svd(h)
    det = np.sign(np.linalg.det(np.matmul(u, vt)))  # det(V U^T) = det(U V^T)
    det[det == 0] = 1.0
    v_d = vt.transpose(0, 2, 1).copy()
    v_d[:, :, 2] *= det[:, None]
    r = np.matmul(v_d, u.transpose(0, 2, 1))  # V D U^T
    return np.matmul(pc, r.transpose(0, 2, 1)) + cq[:, None]
