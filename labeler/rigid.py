"""Least-squares rigid fits of group models onto observed points, many at once.

The weighted least-squares proper rotation (Kabsch's problem, solved by
Horn's unit quaternion in compiled code), batched over fits: used to estimate the
markers a group is missing from the ones it shows (each frame's answer in
:mod:`labeler.search`, a whole trial in :mod:`labeler.trajectories`).
"""
from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["fit_rigid", "rigid_align", "rigid_poses", "pose_fit", "posed_coordinate"]


@njit(cache=True, nogil=True, inline="always")
def posed_coordinate(p, r, t, c):
    """Coordinate ``c`` of the model point ``p`` (3,) moved by the pose ``r`` (3, 3), ``t`` (3,) mm
    (``(r @ p + t)[c]``, summed in that order), for compiled callers placing a group's markers."""
    return p[0] * r[c, 0] + p[1] * r[c, 1] + p[2] * r[c, 2] + t[c]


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
    p = np.asarray(model, dtype=np.float64)
    if p.shape != q.shape:
        p = np.broadcast_to(p, q.shape)
    if q.shape[0] == 0:
        return np.zeros((0, 3, 3)), np.zeros((0, 3))
    return _kabsch(np.ascontiguousarray(p), np.ascontiguousarray(q), np.ascontiguousarray(w))


@njit(cache=True, nogil=True)
def _horn_rotation(h):
    """The proper rotation R minimising ``sum w |R p - q|^2``, from ``H = sum w p q^T`` of centred points (3, 3).

    Horn's unit-quaternion solution: the eigenvector of the largest eigenvalue
    of the symmetric 4x4 matrix built from H (cyclic Jacobi sweeps), the same
    rotation as Kabsch's SVD with the determinant fixed to +1 wherever that
    one is unique.
    """
    sxx, sxy, sxz = h[0, 0], h[0, 1], h[0, 2]
    syx, syy, syz = h[1, 0], h[1, 1], h[1, 2]
    szx, szy, szz = h[2, 0], h[2, 1], h[2, 2]
    n = np.empty((4, 4))
    n[0, 0] = sxx + syy + szz
    n[0, 1] = n[1, 0] = syz - szy
    n[0, 2] = n[2, 0] = szx - sxz
    n[0, 3] = n[3, 0] = sxy - syx
    n[1, 1] = sxx - syy - szz
    n[1, 2] = n[2, 1] = sxy + syx
    n[1, 3] = n[3, 1] = szx + sxz
    n[2, 2] = -sxx + syy - szz
    n[2, 3] = n[3, 2] = syz + szy
    n[3, 3] = -sxx - syy + szz
    v = np.eye(4)
    scale = 0.0
    for i in range(4):
        for j in range(4):
            scale = max(scale, abs(n[i, j]))
    if scale > 0:
        for _ in range(60):
            off = 0.0
            for i in range(3):
                for j in range(i + 1, 4):
                    off += n[i, j] * n[i, j]
            if off <= 1e-28 * scale * scale:
                break
            for i in range(3):
                for j in range(i + 1, 4):
                    aij = n[i, j]
                    if aij == 0.0:
                        continue
                    theta = (n[j, j] - n[i, i]) / (2.0 * aij)
                    t = (1.0 if theta >= 0 else -1.0) / (abs(theta) + np.sqrt(theta * theta + 1.0))
                    c = 1.0 / np.sqrt(t * t + 1.0)
                    s = t * c
                    for k in range(4):  # columns i, j of n
                        nki, nkj = n[k, i], n[k, j]
                        n[k, i] = c * nki - s * nkj
                        n[k, j] = s * nki + c * nkj
                    for k in range(4):  # rows i, j of n
                        nik, njk = n[i, k], n[j, k]
                        n[i, k] = c * nik - s * njk
                        n[j, k] = s * nik + c * njk
                    for k in range(4):
                        vki, vkj = v[k, i], v[k, j]
                        v[k, i] = c * vki - s * vkj
                        v[k, j] = s * vki + c * vkj
    best = 0
    for i in range(1, 4):
        if n[i, i] > n[best, best]:
            best = i
    qw, qx, qy, qz = v[0, best], v[1, best], v[2, best], v[3, best]
    nq = np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    qw, qx, qy, qz = qw / nq, qx / nq, qy / nq, qz / nq
    r = np.empty((3, 3))
    r[0, 0] = qw * qw + qx * qx - qy * qy - qz * qz
    r[0, 1] = 2.0 * (qx * qy - qw * qz)
    r[0, 2] = 2.0 * (qx * qz + qw * qy)
    r[1, 0] = 2.0 * (qx * qy + qw * qz)
    r[1, 1] = qw * qw - qx * qx + qy * qy - qz * qz
    r[1, 2] = 2.0 * (qy * qz - qw * qx)
    r[2, 0] = 2.0 * (qx * qz - qw * qy)
    r[2, 1] = 2.0 * (qy * qz + qw * qx)
    r[2, 2] = qw * qw - qx * qx - qy * qy + qz * qz
    return r


@njit(cache=True, nogil=True)
def _kabsch(p, q, w):
    """Weighted least-squares proper rigid motion per fit (compiled): rotations (B, 3, 3), translations (B, 3)."""
    b_n = w.shape[0]
    rot = np.zeros((b_n, 3, 3))
    trans = np.zeros((b_n, 3))
    for b in range(b_n):
        rot[b], trans[b] = pose_fit(p[b], q[b], w[b])
    return rot, trans


@njit(cache=True, nogil=True)
def pose_fit(p, q, w):
    """One weighted proper rigid fit, compiled (for other compiled kernels).

    Parameters
    ----------
    p, q : (S, 3) float64, mm
        Model and observed points (``q`` read only where ``w > 0``).
    w : (S,) float64
        Weights (NaN counts as 0).

    Returns
    -------
    rotation : (3, 3) float64
    translation : (3,) float64
        ``q ~ p @ rotation.T + translation``.
    """
    s_n = w.shape[0]
    h = np.zeros((3, 3))
    wsum = 0.0
    cp = np.zeros(3)
    cq = np.zeros(3)
    for s in range(s_n):
        ws = w[s]
        if not np.isfinite(ws):
            ws = 0.0
        wsum += ws
        for c in range(3):
            cp[c] += p[s, c] * ws
            qv = q[s, c] if ws > 0 else 0.0
            if not np.isfinite(qv):
                qv = 0.0
            cq[c] += qv * ws
    wsum = max(wsum, 1e-12)
    for c in range(3):
        cp[c] /= wsum
        cq[c] /= wsum
    for s in range(s_n):
        ws = w[s]
        if not np.isfinite(ws) or ws == 0.0:
            continue
        for r in range(3):
            pr = (p[s, r] - cp[r]) * ws
            for c in range(3):
                qv = q[s, c] if ws > 0 else 0.0
                if not np.isfinite(qv):
                    qv = 0.0
                h[r, c] += pr * (qv - cq[c])
    r3 = _horn_rotation(h)
    t = np.empty(3)
    for c in range(3):
        t[c] = cq[c] - (r3[c, 0] * cp[0] + r3[c, 1] * cp[1] + r3[c, 2] * cp[2])
    return r3, t
