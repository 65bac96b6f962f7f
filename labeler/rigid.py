"""Least-squares rigid fits of group models onto observed points, many at once.

The weighted Kabsch solution, batched over fits: used to estimate the
markers a group is missing from the ones it shows (each frame's answer in
:mod:`labeler.search`, a whole trial in :mod:`labeler.trajectories`).
"""
from __future__ import annotations

import numpy as np

__all__ = ["fit_rigid", "rigid_align", "rigid_poses"]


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
    r, t = rigid_poses(p, observed, weight)
    return np.matmul(p, r.transpose(0, 2, 1)) + t[:, None]


def rigid_align(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rotation and translation taking ``source`` onto ``target`` (Kabsch).

    Parameters
    ----------
    source, target : (n, 3) float
        Corresponding points, n >= 3, finite.

    Returns
    -------
    rotation : (3, 3) float64
        Proper rotation (det +1).
    translation : (3,) float64
        So that ``target ~ source @ rotation.T + translation``.

    Examples
    --------
    >>> import numpy as np
    >>> p = np.array([[0., 0, 0], [1, 0, 0], [0, 2, 0], [0, 0, 3]])
    >>> r, t = rigid_align(p, p + 5)
    >>> np.allclose(r, np.eye(3)), np.allclose(t, 5)
    (True, True)
    """
    source = np.asarray(source, dtype=np.float64)
    r, t = rigid_poses(source, np.asarray(target, dtype=np.float64)[None], np.ones((1, len(source))))
    return r[0], t[0]


def rigid_poses(model: np.ndarray, observed: np.ndarray, weight: np.ndarray):
    """Proper rigid motions (rotation, translation) that best fit the model onto the observed points.

    Parameters
    ----------
    model, observed : (B, S, 3) float, mm
        As in :func:`fit_rigid` (``model`` may be (S, 3), shared by every fit).
    weight : (B, S) float or bool

    Returns
    -------
    rotation : (B, 3, 3) float64
        Determinant +1.
    translation : (B, 3) float64, mm
        ``observed ~ model @ rotation.T + translation``.

    Examples
    --------
    >>> import numpy as np
    >>> p = np.array([[0., 0, 0], [100, 0, 0], [0, 60, 0]])
    >>> r, t = rigid_poses(p, (p + [1.0, 2, 3])[None], np.ones((1, 3)))
    >>> np.allclose(r[0], np.eye(3)), t[0].round(6).tolist()
    (True, [1.0, 2.0, 3.0])
    """
    q = np.asarray(observed, dtype=np.float64)
    w = np.asarray(weight, dtype=np.float64)
    p = np.broadcast_to(np.asarray(model, dtype=np.float64), q.shape)
    w = np.where(np.isfinite(w), w, 0.0)
    q = np.where(w[..., None] > 0, q, 0.0)
    q = np.where(np.isfinite(q), q, 0.0)
    wsum = np.maximum(w.sum(axis=1, keepdims=True), 1e-12)
    cp = (p * w[..., None]).sum(axis=1) / wsum
    cq = (q * w[..., None]).sum(axis=1) / wsum
    h = np.matmul(((p - cp[:, None]) * w[..., None]).transpose(0, 2, 1), q - cq[:, None])
    u, _, vt = np.linalg.svd(h)
    det = np.sign(np.linalg.det(np.matmul(u, vt)))  # det(V U^T) = det(U V^T)
    det[det == 0] = 1.0
    v_d = vt.transpose(0, 2, 1).copy()
    v_d[:, :, 2] *= det[:, None]
    r = np.matmul(v_d, u.transpose(0, 2, 1))  # V D U^T
    return r, cq - np.einsum("bij,bj->bi", r, cp)
