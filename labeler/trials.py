"""Motion-capture trials: read C3D and TRC files, write labeled C3D and TRC.

A :class:`Trial` is what a file holds once converted to the project's
conventions: marker labels, trajectories in **millimetres**, **Z up**, NaN
where a marker was not seen.

Reading
-------
- **C3D** (through ezc3d): ``POINT:UNITS`` (mm, cm or m) converts to mm;
  labels come from ``POINT:LABELS`` then ``LABELS2``, ``LABELS3`` ...; a
  sample with a negative residual, or exactly (0, 0, 0), is missing (NaN).
- **TRC** (plain text): the ``DataRate`` and ``Units`` header fields, the
  marker-name row and the ``X1 Y1 Z1`` row; fields separated by tabs (empty
  fields are missing) or, in a file without tabs, by spaces; ``NaN`` and
  empty fields are missing, and so is a sample at exactly (0, 0, 0) (as
  in C3D: a marker parked at the origin was not seen).
- A file without a frame of data is refused; a C3D file holding fewer
  frames than its header announces is read with a warning (and a note).
- **Vertical axis.** The vertical axis is found from the data: a standing or
  moving person spans far more along the vertical than along either
  horizontal axis in every frame (the median over frames of the 5-95 %
  extent of the markers), and the lab floor is at 0 so the subject is on the
  positive side of it. When the data cannot tell (fewer than 4 markers, or
  no axis clearly the longest), a C3D file's ``POINT:Y_SCREEN`` field (the
  axis drawn upwards) decides, and a TRC file is taken as Y up (the OpenSim
  convention). A file that is not Z up is rotated to Z up (Y up: +90 degrees
  about X, so that (x, y, z) becomes (x, -z, y)) and the trial carries a note
  saying so. ``up=`` forces the axis. The trial remembers the file's axis,
  unit and first frame (``file_up``, ``file_unit``, ``first_frame``) so that
  a result is written back in the input's own frame (``write_trial(...,
  like=trial)``).

Writing
-------
:func:`write_c3d` writes the marker names as ``POINT:LABELS`` (ezc3d spills
names beyond 255 into ``POINT:LABELS2`` ...), then the unlabeled points as
ghost points named ``*0``, ``*1`` ... Residual convention (one value per
sample, ``POINT:SCALE`` = -1):

====================  =========  ==========================================
status                residual   meaning to a C3D reader
====================  =========  ==========================================
observed              1          measured (nominal residual)
estimated             0          valid but computed, not measured (C3D spec)
missing, ambiguous    -1         occluded: readers see no data
====================  =========  ==========================================

The parameter group ``ASYMMARK`` repeats this (``RESIDUALS``) and holds
``N_MARKERS`` and ``N_GHOSTS``; ``POINT:DESCRIPTIONS`` says ``marker`` or
``ghost``. Written ``like`` an input C3D (``template=``), the file is the
input's own with only the POINT data, labels and descriptions replaced:
analog data, events, every other parameter group, the first frame and the
rates are kept, and the points are in the input's axes and unit. :func:`write_trc` has no place for statuses: estimated positions
are written as positions, missing ones as ``NaN``.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from body_models.files import atomic_output, write_text_atomic
from labeler.errors import LabelerError

from .status import STATUS_AMBIGUOUS, STATUS_ESTIMATED, STATUS_MISSING, STATUS_OBSERVED

__all__ = [
    "Trial",
    "TrialFileError",
    "read_trial",
    "read_c3d",
    "read_trc",
    "write_c3d",
    "write_trc",
    "write_trial",
    "ghost_labels",
    "read_c3d_status",
    "up_axis_rotation",
    "detect_up_axis",
]

_log = logging.getLogger(__name__)

RESIDUAL_OBSERVED, RESIDUAL_ESTIMATED, RESIDUAL_MISSING = 1.0, 0.0, -1.0

_UNIT_SCALE = {"mm": 1.0, "millimeters": 1.0, "millimetres": 1.0, "cm": 10.0, "m": 1000.0,
               "meters": 1000.0, "metres": 1000.0}
_UNIT_NAME = {1.0: "mm", 10.0: "cm", 1000.0: "m"}
_UP_AXES = ("x", "y", "z", "-x", "-y", "-z")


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
        if up not in _UP_AXES:
            raise TrialFileError(f"Trial.file_up: expected one of {list(_UP_AXES)}, got {self.file_up!r}")
        unit = str(self.file_unit).lower()
        if unit not in _UNIT_SCALE:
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
        raise TrialFileError(f"up: expected one of {list(_UP_AXES)}, got {up!r}")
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


def _orient(points: np.ndarray, up: str, header_up: str | None, default_up: str, notes: list):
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
        if chosen not in _UP_AXES:
            raise TrialFileError(f"up: expected 'auto' or one of {list(_UP_AXES)}, got {up!r}")
    if chosen == "z":
        return points, chosen
    rot = up_axis_rotation(chosen)
    notes.append(f"vertical axis {chosen} ({why}) rotated to Z up")
    return points @ rot.T, chosen


# ----------------------------------------------------------------------------- C3D

def _check_input(path) -> Path:
    path = Path(path)
    if path.is_dir():
        raise TrialFileError(f"{path}: expected a trial file, got a directory")
    if not path.is_file():
        raise TrialFileError(f"{path}: no such file")
    return path


def _c3d_header_frames(path: Path) -> int | None:
    """Frame count announced by a C3D file's own header (ezc3d trims it to the data it finds)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(512)
            fh.seek(512 * (head[0] - 1) + 3) if len(head) >= 12 and head[0] >= 1 else None
            proc = fh.read(1)
    except OSError:
        return None
    if len(head) < 12 or head[1] != 0x50:
        return None
    order = ">" if proc and proc[0] == 86 else "<"  # 84 Intel, 85 DEC (little-endian words), 86 MIPS
    first, last = np.frombuffer(head[6:10], dtype=f"{order}u2").astype(int)
    if last == 0xFFFF or last < first:
        return None
    return int(last - first + 1)


def _open_c3d(path: Path):
    import ezc3d

    try:
        return ezc3d.c3d(str(path), extract_forceplat_data=False)
    except Exception as exc:  # ezc3d raises RuntimeError/IOError variants
        raise TrialFileError(f"{path}: not a readable C3D file ({exc})") from None


def _c3d_labels(point_params: dict, n: int) -> list[str]:
    labels: list[str] = []
    keys = ["LABELS"] + [f"LABELS{k}" for k in range(2, 100)]
    for k in keys:
        if k not in point_params:
            if k != "LABELS":
                break
            continue
        labels += [str(s).strip() for s in point_params[k]["value"]]
    labels = labels[:n]
    labels += [f"*{i}" for i in range(len(labels), n)]
    return labels


def read_c3d(path, *, up: str = "auto") -> Trial:
    """Read a C3D file into a :class:`Trial` (mm, Z up, NaN missing).

    Parameters
    ----------
    path : str or Path
    up : str
        'auto' (see the module notes) or the file's vertical axis.

    Returns
    -------
    Trial

    Raises
    ------
    TrialFileError
        The file is missing, not a C3D file, or its units are unknown.
    """
    path = _check_input(path)
    c3d = _open_c3d(path)
    pp = c3d["parameters"]["POINT"]
    data = np.asarray(c3d["data"]["points"], dtype=np.float64)
    n = data.shape[1]
    pts = np.transpose(data[:3], (2, 1, 0)).copy()  # (T, M, 3)
    notes: list[str] = []
    header = c3d["header"]["points"]
    if pts.shape[0] == 0:
        raise TrialFileError(f"{path}: expected at least one frame of point data, got none")
    expected = _c3d_header_frames(path)
    if expected is not None and expected > pts.shape[0]:
        msg = f"truncated file: {pts.shape[0]} of the header's {expected} frames"
        _log.info("%s: %s", path, msg)
        notes.append(msg)
    res = c3d["data"]["meta_points"].get("residuals")
    if res is not None and np.asarray(res).size:
        res = np.transpose(np.asarray(res, dtype=np.float64)[0], (1, 0))
        pts[res < 0] = np.nan
    pts[np.all(pts == 0.0, axis=2)] = np.nan
    units = [str(u).strip() for u in pp.get("UNITS", {}).get("value", [])]
    unit = units[0].lower() if units and units[0] else ""
    if unit == "":
        notes.append("POINT:UNITS empty: taken as mm")
        unit = "mm"
    if unit not in _UNIT_SCALE:
        raise TrialFileError(f"{path}: POINT:UNITS: expected one of mm, cm, m, got {units[0]!r}")
    if _UNIT_SCALE[unit] != 1.0:
        pts *= _UNIT_SCALE[unit]
        notes.append(f"converted from {unit} to mm")
    rate = pp.get("RATE", {}).get("value", [])
    rate_hz = float(rate[0]) if len(rate) else float(c3d["header"]["points"]["frame_rate"])
    if not rate_hz > 0:
        raise TrialFileError(f"{path}: POINT:RATE: expected a positive frame rate, got {rate_hz}")
    header_up = None
    ys = pp.get("Y_SCREEN", {}).get("value", [])
    if len(ys):
        s = str(ys[0]).strip().lower().lstrip("+")
        if s in _UP_AXES:
            header_up = s
    pts, file_up = _orient(pts, up, header_up, "z", notes)
    return Trial(tuple(_c3d_labels(pp, n)), pts, rate_hz, str(path), tuple(notes), file_up=file_up,
                 file_unit=_UNIT_NAME[_UNIT_SCALE[unit]],
                 first_frame=int(header["first_frame"]) + 1)


def read_c3d_status(path) -> np.ndarray:
    """Per-sample status of a C3D file from its residuals (the convention of :func:`write_c3d`).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    (T, M) int8
        0 observed (residual > 0), 1 estimated (residual 0: computed, not
        measured; other software marks interpolated samples so too),
        2 missing (residual < 0, or exactly (0, 0, 0)).

    Examples
    --------
    >>> import numpy as np, tempfile, os
    >>> p = os.path.join(tempfile.mkdtemp(), "s.c3d")
    >>> write_c3d(p, ["a"], np.ones((3, 1, 3)), rate_hz=10.0, status=[[0], [1], [2]])
    >>> read_c3d_status(p).ravel().tolist()
    [0, 1, 2]
    """
    path = _check_input(path)
    c3d = _open_c3d(path)
    pts = np.transpose(np.asarray(c3d["data"]["points"], dtype=np.float64)[:3], (2, 1, 0))
    res = np.asarray(c3d["data"]["meta_points"].get("residuals", np.zeros((1,) + pts.shape[1::-1])))
    res = np.transpose(res[0], (1, 0)) if res.size else np.ones(pts.shape[:2])
    out = np.where(res > 0, STATUS_OBSERVED, STATUS_ESTIMATED).astype(np.int8)
    out[(res < 0) | np.all(pts == 0.0, axis=2) | ~np.all(np.isfinite(pts), axis=2)] = STATUS_MISSING
    return out


# ----------------------------------------------------------------------------- TRC

def _split(line: str, tabs: bool) -> list[str]:
    line = line.rstrip("\r\n")
    return [f.strip() for f in line.split("\t")] if tabs else line.split()


def read_trc(path, *, up: str = "auto") -> Trial:
    """Read a TRC text file into a :class:`Trial` (mm, Z up, NaN missing).

    Parameters
    ----------
    path : str or Path
    up : str
        'auto' (see the module notes; a TRC file the data cannot place is
        taken as Y up) or the file's vertical axis.

    Returns
    -------
    Trial

    Raises
    ------
    TrialFileError
        Naming the file and line: a missing header field, unknown units, a
        value that is not a number.
    """
    path = _check_input(path)
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as exc:
        raise TrialFileError(f"{path}: cannot read ({exc})") from None
    if len(lines) < 5:
        raise TrialFileError(f"{path}: expected a TRC file (5 header lines), got {len(lines)} line(s)")
    if not lines[0].startswith("PathFileType"):
        raise TrialFileError(f"{path}, line 1: expected 'PathFileType ...', got {lines[0][:40]!r}")
    tabs = "\t" in lines[1]
    keys = _split(lines[1], tabs)
    vals = _split(lines[2], tabs)
    header = {k: v for k, v in zip(keys, vals) if k}
    for key in ("DataRate", "Units"):
        if key not in header:
            raise TrialFileError(f"{path}, line 2: expected a {key!r} header field, got {[k for k in keys if k]}")
    try:
        rate_hz = float(header["DataRate"])
    except ValueError:
        raise TrialFileError(f"{path}, line 3: DataRate: expected a number, got {header['DataRate']!r}") from None
    if not rate_hz > 0:
        raise TrialFileError(f"{path}, line 3: DataRate: expected a positive number, got {rate_hz}")
    unit = header["Units"].strip().lower()
    if unit not in _UNIT_SCALE:
        raise TrialFileError(f"{path}, line 3: Units: expected one of mm, cm, m, got {header['Units']!r}")
    name_fields = _split(lines[3], "\t" in lines[3])
    if len(name_fields) < 2 or name_fields[0].lower() != "frame#":
        raise TrialFileError(f"{path}, line 4: expected 'Frame#  Time  name ...', got {lines[3][:40]!r}")
    labels = [f for f in name_fields[2:] if f]  # names every 3rd column (tab files) or consecutive
    if not labels:
        raise TrialFileError(f"{path}, line 4: expected marker names, got none")
    if "NumMarkers" in header:
        try:
            nm = int(float(header["NumMarkers"]))
        except ValueError:
            raise TrialFileError(f"{path}, line 3: NumMarkers: expected an integer, got {header['NumMarkers']!r}") from None
        if nm != len(labels):
            _log.warning("%s: NumMarkers=%d but %d marker names", path, nm, len(labels))
    m = len(labels)
    rows, first = [], None
    for ln in range(5, len(lines)):
        line = lines[ln]
        if not line.strip():
            continue
        fields = _split(line, "\t" in line)
        coords = fields[2:2 + 3 * m]
        if len(fields) > 2 + 3 * m and any(f for f in fields[2 + 3 * m:]):
            raise TrialFileError(
                f"{path}, line {ln + 1}: expected at most {2 + 3 * m} fields (Frame#, Time, {m} markers x 3), "
                f"got {len([f for f in fields if f])}"
            )
        if first is None:
            first = fields[:2]
        row = np.full(3 * m, np.nan)
        for k, f in enumerate(coords):
            if f == "":
                continue
            try:
                row[k] = float(f)
            except ValueError:
                raise TrialFileError(
                    f"{path}, line {ln + 1}: {labels[k // 3]} {'XYZ'[k % 3]}: expected a number or NaN, got {f!r}"
                ) from None
        rows.append(row)
    if not rows:
        raise TrialFileError(f"{path}: expected at least one frame of data after line 5, got none")
    pts = np.array(rows, dtype=np.float64).reshape(len(rows), m, 3)
    pts[np.all(pts == 0.0, axis=2)] = np.nan  # (0, 0, 0) is missing, as in C3D
    notes: list[str] = []
    if _UNIT_SCALE[unit] != 1.0:
        pts = pts * _UNIT_SCALE[unit]
        notes.append(f"converted from {unit} to mm")
    pts, file_up = _orient(pts, up, None, "y", notes)
    first_frame, start_s = 1, 0.0
    try:
        first_frame = int(float(first[0]))
        start_s = float(first[1])
    except (ValueError, IndexError):
        pass
    return Trial(tuple(labels), pts, rate_hz, str(path), tuple(notes), file_up=file_up,
                 file_unit=_UNIT_NAME[_UNIT_SCALE[unit]],
                 first_frame=first_frame, start_s=start_s)


def read_trial(path, *, up: str = "auto") -> Trial:
    """Read a C3D or TRC file (by its extension) into a :class:`Trial`.

    Parameters
    ----------
    path : str or Path
        ``.c3d`` or ``.trc`` (any case).
    up : str
        'auto' or the file's vertical axis ('x', 'y', 'z', '-x', '-y', '-z').

    Returns
    -------
    Trial
        mm, Z up, NaN missing; ``notes`` says what was converted.

    Examples
    --------
    >>> import numpy as np, tempfile, os
    >>> d = tempfile.mkdtemp()
    >>> write_trc(os.path.join(d, "t.trc"), ["a"], np.ones((2, 1, 3)), rate_hz=50.0)
    >>> read_trial(os.path.join(d, "t.trc"), up="z").labels
    ('a',)
    """
    ext = Path(path).suffix.lower()
    if Path(path).is_dir():
        raise TrialFileError(f"{path}: expected a trial file, got a directory")
    if ext == ".c3d":
        return read_c3d(path, up=up)
    if ext == ".trc":
        return read_trc(path, up=up)
    raise TrialFileError(f"{path}: expected a .c3d or .trc file, got extension {ext or '(none)'!r}")


# ----------------------------------------------------------------------------- writing

def _check_write(labels, points, rate_hz, status, ghosts):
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


def _to_file_frame(points: np.ndarray, up: str, unit: str) -> np.ndarray:
    """Points (..., 3) mm Z up -> the file's axes and unit (the inverse of reading)."""
    key = str(up).lower().lstrip("+")
    if key not in _UP_AXES:
        raise TrialFileError(f"up: expected one of {list(_UP_AXES)}, got {up!r}")
    u = str(unit).lower()
    if u not in _UNIT_SCALE:
        raise TrialFileError(f"unit: expected one of mm, cm, m, got {unit!r}")
    out = points if key == "z" else points @ up_axis_rotation(key)  # R.T @ p = inverse rotation
    return out / _UNIT_SCALE[u] if _UNIT_SCALE[u] != 1.0 else out


def _replace_parameter(group: dict, name: str, value) -> None:
    if name in group:
        group[name]["value"] = value


def write_c3d(path, labels, points, *, rate_hz, status=None, ghosts=None, up: str = "z", unit: str = "mm",
              first_frame: int = 1, template=None) -> None:
    """Write labeled trajectories (and unlabeled ghost points) to a C3D file.

    The file is written atomically and checked (:mod:`body_models.files`).

    Parameters
    ----------
    path : str or Path
    labels : (M,) sequence of str
        Marker names, written as ``POINT:LABELS`` (then ``LABELS2`` ... past 255).
    points : (T, M, 3) float, mm, Z up
        Positions; NaN where missing.
    rate_hz : float
    status : (T, M) int8, optional
        0 observed, 1 estimated, 2 missing, 3 ambiguous (see the module
        notes for the residual each gets). Default: observed where finite.
    ghosts : (T, G, 3) float, mm, optional
        Unlabeled points of each frame (NaN padded), written after the
        markers as points ``*0`` ... ``*{G-1}``.
    up : str
        Vertical axis of the file ('z', 'y', ...): the points are rotated
        back to it (the inverse of reading).
    unit : {'mm', 'cm', 'm'}
        ``POINT:UNITS`` of the file; the points are converted to it.
    first_frame : int
        Number of the first frame (1-based).
    template : str or Path, optional
        A C3D file (the input) whose content is kept: analog data, events,
        parameter groups, first frame and rates; only the points, their
        labels, descriptions and units are replaced. It must hold T frames.

    Examples
    --------
    >>> import numpy as np, tempfile, os
    >>> p = os.path.join(tempfile.mkdtemp(), "x.c3d")
    >>> write_c3d(p, ["a", "b"], np.ones((3, 2, 3)), rate_hz=100.0, ghosts=np.ones((3, 1, 3)))
    >>> read_c3d(p, up="z").labels
    ('a', 'b', '*0')
    """
    import ezc3d

    labels, pts, rate_hz, st, gh = _check_write(labels, points, rate_hz, status, ghosts)
    t, m = pts.shape[:2]
    g = gh.shape[1]
    allpts = _to_file_frame(np.concatenate([pts, gh], axis=1), up, unit)
    res = np.full((t, m + g), RESIDUAL_OBSERVED)
    res[:, :m][st == STATUS_ESTIMATED] = RESIDUAL_ESTIMATED
    res[:, :m][(st == STATUS_MISSING) | (st == STATUS_AMBIGUOUS)] = RESIDUAL_MISSING
    bad = ~np.all(np.isfinite(allpts), axis=2)
    res[bad] = RESIDUAL_MISSING
    allpts = np.where((res < 0)[..., None], 0.0, allpts)
    names = labels + ghost_labels(g, labels)
    desc = ["marker"] * m + ["ghost (unlabeled point)"] * g
    if template is not None:
        template = _check_input(template)
        c3d = _open_c3d(template)
        n_in = np.asarray(c3d["data"]["points"]).shape[2]
        if n_in != t:
            raise TrialFileError(f"template {template}: expected {t} frames like the points, got {n_in}")
        pp = c3d["parameters"]["POINT"]
        for k in [k for k in pp if k.startswith(("LABELS", "DESCRIPTIONS")) and k not in ("LABELS", "DESCRIPTIONS")]:
            del pp[k]
        if "DESCRIPTIONS" not in pp:
            c3d.add_parameter("POINT", "DESCRIPTIONS", desc[:255])
    else:
        c3d = ezc3d.c3d()
        pp = c3d["parameters"]["POINT"]
        pp["RATE"]["value"] = [rate_hz]
        c3d["header"]["points"]["first_frame"] = max(int(first_frame) - 1, 0)
    pp["UNITS"]["value"] = [str(unit).lower()]
    pp["SCALE"]["value"] = [-1.0]  # floating-point data, as the header says
    pp["LABELS"]["value"] = names
    pp["DESCRIPTIONS"]["value"] = desc[:255]  # ezc3d splits LABELS past 255 itself, not DESCRIPTIONS
    data = np.ones((4, m + g, t))
    data[:3] = np.transpose(allpts, (2, 1, 0))
    c3d["data"]["points"] = data
    c3d["data"]["meta_points"] = {"residuals": np.transpose(res, (1, 0))[None]}
    for k in range(1, (len(desc) + 254) // 255):
        c3d.add_parameter("POINT", f"DESCRIPTIONS{k + 1}", desc[255 * k : 255 * (k + 1)])
    if template is None:
        key = str(up).lower().lstrip("+")
        screen = {"z": ("+X", "+Z"), "-z": ("+X", "-Z"), "y": ("+X", "+Y"), "-y": ("+X", "-Y"),
                  "x": ("+Y", "+X"), "-x": ("+Y", "-X")}[key]
        c3d.add_parameter("POINT", "X_SCREEN", [screen[0]])
        c3d.add_parameter("POINT", "Y_SCREEN", [screen[1]])
    c3d.add_parameter("ASYMMARK", "RESIDUALS", ["observed=1 estimated=0 missing/ambiguous=-1"])
    c3d.add_parameter("ASYMMARK", "N_MARKERS", [int(m)])
    c3d.add_parameter("ASYMMARK", "N_GHOSTS", [int(g)])
    try:
        with atomic_output(path, option="C3D output") as tmp:
            c3d.write(str(tmp))
    except OSError:
        raise
    except Exception as exc:  # ezc3d raises RuntimeError variants
        raise TrialFileError(f"{path}: cannot write C3D ({exc})") from None


def _fmt(v: float, decimals: int = 6) -> str:
    return "NaN" if not np.isfinite(v) else f"{v:.{decimals}f}"


def write_trc(path, labels, points, *, rate_hz, ghosts=None, up: str = "z", unit: str = "mm",
              first_frame: int = 1, start_s: float = 0.0) -> None:
    """Write trajectories (and ghost points) to a TRC text file.

    The file is written atomically and checked (:mod:`body_models.files`).

    Parameters
    ----------
    path : str or Path
    labels : (M,) sequence of str
    points : (T, M, 3) float, mm, Z up; NaN missing (written ``NaN``)
    rate_hz : float
    ghosts : (T, G, 3) float, optional
        Written after the markers as columns ``*0`` ...
    up : str
        Vertical axis of the file ('z', 'y', '-x' ...): 'y' rotates to Y up
        (OpenSim's convention), the inverse of what :func:`read_trc` does.
    unit : {'mm', 'cm', 'm'}
        The file's ``Units``; the points are converted to it.
    first_frame : int
        ``Frame#`` of the first row.
    start_s : float
        ``Time`` of the first row, s.

    Examples
    --------
    >>> import numpy as np, tempfile, os
    >>> p = os.path.join(tempfile.mkdtemp(), "x.trc")
    >>> write_trc(p, ["a"], np.full((2, 1, 3), 7.0), rate_hz=60.0)
    >>> read_trc(p, up="z").points[1, 0].tolist()
    [7.0, 7.0, 7.0]
    """
    labels, pts, rate_hz, _, gh = _check_write(labels, points, rate_hz, None, ghosts)
    names = labels + ghost_labels(gh.shape[1], labels)
    allpts = _to_file_frame(np.concatenate([pts, gh], axis=1), up, unit)
    u = str(unit).lower()
    decimals = 6 + int(round(math.log10(_UNIT_SCALE[u])))
    t, n = allpts.shape[:2]
    f0 = int(first_frame)
    out = [
        f"PathFileType\t4\t(X/Y/Z)\t{Path(path).name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
        f"{rate_hz:g}\t{rate_hz:g}\t{t}\t{n}\t{u}\t{rate_hz:g}\t{f0}\t{t}",
        "Frame#\tTime\t" + "\t".join(f"{s}\t\t" for s in names),
        "\t\t" + "\t".join(f"X{i + 1}\tY{i + 1}\tZ{i + 1}" for i in range(n)),
        "",
    ]
    for f in range(t):
        vals = "\t".join(_fmt(v, decimals) for v in allpts[f].ravel())
        out.append(f"{f0 + f}\t{start_s + f / rate_hz:.6f}\t{vals}")
    write_text_atomic(path, "\n".join(out) + "\n", option="TRC output")


def write_trial(path, labels, points, *, rate_hz, status=None, ghosts=None, like: Trial | None = None) -> None:
    """Write a C3D or TRC file chosen by the extension of ``path``.

    TRC files cannot hold statuses: ``status`` is then used only to blank
    missing and ambiguous samples.

    Parameters
    ----------
    like : Trial, optional
        The input trial: the output is written in its axes, unit and frame
        numbers, and a C3D output from a C3D input keeps the input's other
        content (see :func:`write_c3d`'s ``template``).
    """
    ext = Path(path).suffix.lower()
    frame = {}
    if like is not None:
        frame = dict(up=like.file_up, unit=like.file_unit, first_frame=like.first_frame)
    if ext == ".c3d":
        template = None
        if like is not None and Path(like.source).suffix.lower() == ".c3d" and Path(like.source).is_file():
            template = like.source
        write_c3d(path, labels, points, rate_hz=rate_hz, status=status, ghosts=ghosts, template=template, **frame)
    elif ext == ".trc":
        pts = np.array(points, dtype=np.float64)
        if status is not None:
            st = np.asarray(status)
            if st.shape == pts.shape[:2]:
                pts[(st == STATUS_MISSING) | (st == STATUS_AMBIGUOUS)] = np.nan
        if like is not None:
            frame["start_s"] = like.start_s if Path(like.source).suffix.lower() == ".trc" else 0.0
        write_trc(path, labels, pts, rate_hz=rate_hz, ghosts=ghosts, **frame)
    else:
        raise TrialFileError(f"{path}: expected a .c3d or .trc output, got extension {ext or '(none)'!r}")
