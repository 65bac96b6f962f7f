"""TRC files (plain text): read a :class:`labeler.recording.Trial`, write labeled points.

The conventions (fields, gaps, units) are in :mod:`labeler.trials`.
"""
from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np

from body_models.files import write_text_atomic

from .recording import (UNIT_NAME, UNIT_SCALE, Trial, TrialFileError, check_trial_arrays, check_trial_path,
                        ghost_labels, orient_to_z_up, z_up_to_file_frame)

__all__ = ["read_trc", "write_trc"]

_log = logging.getLogger(__name__)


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
    path = check_trial_path(path)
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
    if unit not in UNIT_SCALE:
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
    if UNIT_SCALE[unit] != 1.0:
        pts = pts * UNIT_SCALE[unit]
        notes.append(f"converted from {unit} to mm")
    pts, file_up = orient_to_z_up(pts, up, None, "y", notes)
    first_frame, start_s = 1, 0.0
    try:
        first_frame = int(float(first[0]))
        start_s = float(first[1])
    except (ValueError, IndexError):
        pass
    return Trial(tuple(labels), pts, rate_hz, str(path), tuple(notes), file_up=file_up,
                 file_unit=UNIT_NAME[UNIT_SCALE[unit]],
                 first_frame=first_frame, start_s=start_s)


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
    labels, pts, rate_hz, _, gh = check_trial_arrays(labels, points, rate_hz, None, ghosts)
    names = labels + ghost_labels(gh.shape[1], labels)
    allpts = z_up_to_file_frame(np.concatenate([pts, gh], axis=1), up, unit)
    u = str(unit).lower()
    decimals = 6 + int(round(math.log10(UNIT_SCALE[u])))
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
