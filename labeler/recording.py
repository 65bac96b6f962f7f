"""A recorded trial in the project's conventions, and the vertical axis and units of its file.

:class:`Trial` is what a C3D or TRC file holds once converted (mm, Z up, NaN
missing), remembering the file's axis, unit and first frame so that a result is
written back in them. This module holds what the two formats share: the units
(:data:`UNIT_SCALE`), the vertical axis (:func:`detect_up_axis`,
:func:`up_axis_rotation`, :func:`orient_to_z_up` on reading,
:func:`z_up_to_file_frame` on writing), the checks of a path to read and of
arrays to write, and the names of ghost points. The formats are in
:mod:`labeler.c3d_files` and :mod:`labeler.trc_files`; :mod:`labeler.trials`
reads and writes either (and says how, in its notes).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from .errors import LabelerError
from .status import STATUS_MISSING, STATUS_OBSERVED

__all__ = ["Trial", "TrialFileError", "UNIT_SCALE", "UNIT_NAME", "UP_AXES", "up_axis_rotation", "detect_up_axis",
           "orient_to_z_up", "z_up_to_file_frame", "check_trial_path", "check_trial_arrays", "ghost_labels"]

UNIT_SCALE = {"mm": 1.0, "millimeters": 1.0, "millimetres": 1.0, "cm": 10.0, "m": 1000.0,
              "meters": 1000.0, "metres": 1000.0}
"""Millimetres per unit of a file's length-unit field."""
UNIT_NAME = {1.0: "mm", 10.0: "cm", 1000.0: "m"}
UP_AXES = ("x", "y", "z", "-x", "-y", "-z")
"""The vertical axes a file may have."""


class TrialFileError(LabelerError):
    """A trial file (C3D or TRC) cannot be read or written as asked."""


@dataclass(frozen=True, eq=False)


class Trial:
    """Labeled marker trajectories of one capture, in mm, Z up.

    Parameters
    ----------
    labels : (M,) tuple of str
        Marker (point) labels, in file order. Unlabeled slots keep their file
        names (``*39`` ...).
    points : (T, M, 3) float64, mm
        Trajectories; NaN where the marker was not seen.
    rate_hz : float
        Frame rate.
    source : str
        Where the trial came from (a path, or a description).
    notes : tuple of str
        What the reader changed (axis rotation, unit conversion ...).
    file_up : str
        Vertical axis of the file ('z', 'y', '-x' ...): the file's frame is
        ``points @ up_axis_rotation(file_up)``.
    file_unit : str
        Length unit of the file ('mm', 'cm', 'm').
    first_frame : int
        Number of the first frame (1-based, as TRC ``Frame#`` and C3D readers count).
    start_s : float
        Time of the first frame (a TRC file's first ``Time``), s.

    Examples
    --------
    >>> import numpy as np
    >>> t = Trial(("a", "b"), np.zeros((5, 2, 3)), 100.0)
    >>> t.n_frames, t.n_markers, t.duration_s
    (5, 2, 0.05)
    """

    labels: tuple
    points: np.ndarray
    rate_hz: float
    source: str = ""
    notes: tuple = field(default=())
    file_up: str = "z"
    file_unit: str = "mm"
    first_frame: int = 1
    start_s: float = 0.0

    def __post_init__(self):
        labels = tuple(str(s) for s in self.labels)
        pts = np.array(self.points, dtype=np.float64, copy=True)
        if pts.ndim != 3 or pts.shape[1:] != (len(labels), 3):
            raise TrialFileError(
                f"Trial.points: expected shape (T, {len(labels)}, 3) for {len(labels)} labels, got {pts.shape}"
            )
        if not (isinstance(self.rate_hz, (int, float, np.floating, np.integer)) and self.rate_hz > 0
                and math.isfinite(self.rate_hz)):
            raise TrialFileError(f"Trial.rate_hz: expected a positive number, got {self.rate_hz!r}")
        pts[~np.all(np.isfinite(pts), axis=2)] = np.nan
        pts.flags.writeable = False
        object.__setattr__(self, "labels", labels)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "rate_hz", float(self.rate_hz))
        object.__setattr__(self, "source", str(self.source))
        object.__setattr__(self, "notes", tuple(str(n) for n in self.notes))
        up = str(self.file_up).lower().lstrip("+")
        if up not in UP_AXES:
            raise TrialFileError(f"Trial.file_up: expected one of {list(UP_AXES)}, got {self.file_up!r}")
        unit = str(self.file_unit).lower()
        if unit not in UNIT_SCALE:
            raise TrialFileError(f"Trial.file_unit: expected one of mm, cm, m, got {self.file_unit!r}")
        object.__setattr__(self, "file_up", up)
        object.__setattr__(self, "file_unit", unit)
        object.__setattr__(self, "first_frame", int(self.first_frame))
        object.__setattr__(self, "start_s", float(self.start_s) if math.isfinite(float(self.start_s)) else 0.0)

    @property
    def n_frames(self) -> int:
        """Number of frames T."""
        return self.points.shape[0]

    @property
    def n_markers(self) -> int:
        """Number of labels M."""
        return len(self.labels)

    @property
    def duration_s(self) -> float:
        """Length of the trial in seconds, ``n_frames / rate_hz``."""
        return self.n_frames / self.rate_hz

    def missing_fraction(self) -> float:
        """Fraction of (frame, marker) samples that are NaN."""
        if self.points.size == 0:
            return 0.0
        return float(np.mean(np.isnan(self.points[..., 0])))


# ----------------------------------------------------------------------------- axes

def up_axis_rotation(up: str) -> np.ndarray:
    """Rotation taking a file whose vertical axis is ``up`` to Z up.

    Parameters
    ----------
    up : {'x', 'y', 'z', '-x', '-y', '-z'}

    Returns
    -------
    (3, 3) float64
        Proper rotation R with ``p_z_up = R @ p_file``.

    Examples
    --------
    >>> up_axis_rotation("y") @ [0.0, 1.0, 0.0]
    array([0., 0., 1.])
    >>> up_axis_rotation("y") @ [0.0, 0.0, 1.0]
    array([ 0., -1.,  0.])
    """
    mats = {
        "z": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
        "y": [[1, 0, 0], [0, 0, -1], [0, 1, 0]],  # +90 deg about X
        "-y": [[1, 0, 0], [0, 0, 1], [0, -1, 0]],  # -90 deg about X
        "x": [[0, 0, -1], [0, 1, 0], [1, 0, 0]],  # -90 deg about Y
        "-x": [[0, 0, 1], [0, 1, 0], [-1, 0, 0]],  # +90 deg about Y
        "-z": [[1, 0, 0], [0, -1, 0], [0, 0, -1]],  # 180 deg about X
    }
    key = str(up).lower().lstrip("+")
    if key not in mats:
        raise TrialFileError(f"up: expected one of {list(UP_AXES)}, got {up!r}")
    return np.array(mats[key], dtype=np.float64)


def detect_up_axis(points) -> str | None:
    """The vertical axis of marker trajectories, or None when the data cannot tell.

    The vertical is the axis along which the markers of a frame spread
    furthest (median over frames of the 5-95 % extent), when it is at least
    1.6 times the next; its sign puts the median marker above the floor
    plane (coordinate 0).

    Parameters
    ----------
    points : (T, M, 3) float, NaN missing

    Returns
    -------
    str or None
        One of 'x', 'y', 'z', '-x', '-y', '-z'.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> body = rng.uniform([-200, -100, 0], [200, 100, 1700], size=(10, 40, 3))
    >>> detect_up_axis(body), detect_up_axis(body[..., [0, 2, 1]])
    ('z', 'y')
    """
    x = np.asarray(points, dtype=np.float64)
    if x.ndim != 3 or x.shape[2] != 3 or x.shape[0] == 0:
        return None
    step = max(1, x.shape[0] // 400)
    ext = []
    for f in x[::step]:
        f = f[np.all(np.isfinite(f), axis=1)]
        if len(f) >= 4:
            lo, hi = np.percentile(f, [5, 95], axis=0)
            ext.append(hi - lo)
    if len(ext) == 0:
        return None
    med = np.median(np.asarray(ext), axis=0)
    order = np.argsort(med)[::-1]
    if not med[order[0]] >= 1.6 * med[order[1]]:
        return None
    axis = int(order[0])
    vals = x[..., axis][np.isfinite(x[..., axis])]
    sign = "" if np.median(vals) >= 0 else "-"
    return sign + "xyz"[axis]


def orient_to_z_up(points: np.ndarray, up: str, header_up: str | None, default_up: str, notes: list):
    """Rotate trajectories to Z up following ``up`` ('auto' or an axis); record notes.

    Returns the rotated points and the file's vertical axis."""
    if up == "auto":
        found = detect_up_axis(points)
        if found is not None:
            chosen, why = found, "found from the spread of the markers"
            if header_up is not None and header_up != found:
                notes.append(f"the file's header says {header_up} is up but the data say {found}: used the data")
        elif header_up is not None:
            chosen, why = header_up, "given by the file header"
        else:
            chosen, why = default_up, "assumed: the data could not tell"
    else:
        chosen, why = str(up).lower().lstrip("+"), "given by up="
        if chosen not in UP_AXES:
            raise TrialFileError(f"up: expected 'auto' or one of {list(UP_AXES)}, got {up!r}")
    if chosen == "z":
        return points, chosen
    rot = up_axis_rotation(chosen)
    notes.append(f"vertical axis {chosen} ({why}) rotated to Z up")
    return points @ rot.T, chosen


# ----------------------------------------------------------------------------- checks

def check_trial_path(path) -> Path:
    """``path`` as a Path to an existing file; a directory or a missing file raises TrialFileError."""
    path = Path(path)
    if path.is_dir():
        raise TrialFileError(f"{path}: expected a trial file, got a directory")
    if not path.is_file():
        raise TrialFileError(f"{path}: no such file")
    return path


def check_trial_arrays(labels, points, rate_hz, status, ghosts):
    """Check what a writer was given: (labels list, points (T, M, 3), rate, status (T, M) int8, ghosts (T, G, 3)).

    Missing ``status`` is observed where the points are finite, missing elsewhere; missing
    ``ghosts`` is (T, 0, 3). Raises TrialFileError naming the argument.
    """
    labels = [str(s) for s in labels]
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 3 or pts.shape[1:] != (len(labels), 3):
        raise TrialFileError(f"points: expected shape (T, {len(labels)}, 3) for {len(labels)} labels, got {pts.shape}")
    if len(set(labels)) != len(labels):
        dup = sorted({s for s in labels if labels.count(s) > 1})
        raise TrialFileError(f"labels: expected unique names, got duplicates {dup}")
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise TrialFileError(f"rate_hz: expected a positive number, got {rate_hz!r}")
    t = pts.shape[0]
    if status is None:
        st = np.where(np.all(np.isfinite(pts), axis=2), STATUS_OBSERVED, STATUS_MISSING).astype(np.int8)
    else:
        st = np.asarray(status)
        if st.shape != pts.shape[:2]:
            raise TrialFileError(f"status: expected shape {pts.shape[:2]} (T, M), got {st.shape}")
        st = st.astype(np.int8)
    if ghosts is None:
        gh = np.zeros((t, 0, 3))
    else:
        gh = np.asarray(ghosts, dtype=np.float64)
        if gh.ndim != 3 or gh.shape[0] != t or gh.shape[2] != 3:
            raise TrialFileError(f"ghosts: expected shape ({t}, G, 3), got {gh.shape}")
    return labels, pts, float(rate_hz), st, gh

def ghost_labels(n: int, taken: Sequence[str] = ()) -> list[str]:
    """Names of ``n`` ghost points, ``*0``, ``*1`` ..., skipping names in ``taken``.

    Examples
    --------
    >>> ghost_labels(3, taken=["*1"])
    ['*0', '*2', '*3']
    """
    taken = set(taken)
    out, k = [], 0
    while len(out) < n:
        if f"*{k}" not in taken:
            out.append(f"*{k}")
        k += 1
    return out

def z_up_to_file_frame(points: np.ndarray, up: str, unit: str) -> np.ndarray:
    """Points (..., 3) mm Z up -> the file's axes and unit (the inverse of reading)."""
    key = str(up).lower().lstrip("+")
    if key not in UP_AXES:
        raise TrialFileError(f"up: expected one of {list(UP_AXES)}, got {up!r}")
    u = str(unit).lower()
    if u not in UNIT_SCALE:
        raise TrialFileError(f"unit: expected one of mm, cm, m, got {unit!r}")
    out = points if key == "z" else points @ up_axis_rotation(key)  # R.T @ p = inverse rotation
    return out / UNIT_SCALE[u] if UNIT_SCALE[u] != 1.0 else out
