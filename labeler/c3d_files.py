"""C3D files (through ezc3d): read a :class:`labeler.recording.Trial`, write labeled points.

The conventions (units, residuals, what ``like`` an input keeps) are in :mod:`labeler.trials`.
"""
from __future__ import annotations

import logging
from pathlib import Path

import ezc3d
import numpy as np

from body_models.files import atomic_output

from .recording import (UNIT_NAME, UNIT_SCALE, UP_AXES, Trial, TrialFileError, check_trial_arrays, check_trial_path,
                        ghost_labels, orient_to_z_up, z_up_to_file_frame)
from .status import STATUS_AMBIGUOUS, STATUS_ESTIMATED, STATUS_MISSING, STATUS_OBSERVED

__all__ = ["read_c3d", "read_c3d_status", "write_c3d", "RESIDUAL_OBSERVED", "RESIDUAL_ESTIMATED", "RESIDUAL_MISSING"]

_log = logging.getLogger(__name__)

RESIDUAL_OBSERVED, RESIDUAL_ESTIMATED, RESIDUAL_MISSING = 1.0, 0.0, -1.0
"""The residual written for an observed, an estimated and a missing (or ambiguous) sample."""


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
    path = check_trial_path(path)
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
    if unit not in UNIT_SCALE:
        raise TrialFileError(f"{path}: POINT:UNITS: expected one of mm, cm, m, got {units[0]!r}")
    if UNIT_SCALE[unit] != 1.0:
        pts *= UNIT_SCALE[unit]
        notes.append(f"converted from {unit} to mm")
    rate = pp.get("RATE", {}).get("value", [])
    rate_hz = float(rate[0]) if len(rate) else float(c3d["header"]["points"]["frame_rate"])
    if not rate_hz > 0:
        raise TrialFileError(f"{path}: POINT:RATE: expected a positive frame rate, got {rate_hz}")
    header_up = None
    ys = pp.get("Y_SCREEN", {}).get("value", [])
    if len(ys):
        s = str(ys[0]).strip().lower().lstrip("+")
        if s in UP_AXES:
            header_up = s
    pts, file_up = orient_to_z_up(pts, up, header_up, "z", notes)
    return Trial(tuple(_c3d_labels(pp, n)), pts, rate_hz, str(path), tuple(notes), file_up=file_up,
                 file_unit=UNIT_NAME[UNIT_SCALE[unit]],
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
    path = check_trial_path(path)
    c3d = _open_c3d(path)
    pts = np.transpose(np.asarray(c3d["data"]["points"], dtype=np.float64)[:3], (2, 1, 0))
    res = np.asarray(c3d["data"]["meta_points"].get("residuals", np.zeros((1,) + pts.shape[1::-1])))
    res = np.transpose(res[0], (1, 0)) if res.size else np.ones(pts.shape[:2])
    out = np.where(res > 0, STATUS_OBSERVED, STATUS_ESTIMATED).astype(np.int8)
    out[(res < 0) | np.all(pts == 0.0, axis=2) | ~np.all(np.isfinite(pts), axis=2)] = STATUS_MISSING
    return out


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
    labels, pts, rate_hz, st, gh = check_trial_arrays(labels, points, rate_hz, status, ghosts)
    t, m = pts.shape[:2]
    g = gh.shape[1]
    allpts = z_up_to_file_frame(np.concatenate([pts, gh], axis=1), up, unit)
    res = np.full((t, m + g), RESIDUAL_OBSERVED)
    res[:, :m][st == STATUS_ESTIMATED] = RESIDUAL_ESTIMATED
    res[:, :m][(st == STATUS_MISSING) | (st == STATUS_AMBIGUOUS)] = RESIDUAL_MISSING
    bad = ~np.all(np.isfinite(allpts), axis=2)
    res[bad] = RESIDUAL_MISSING
    allpts = np.where((res < 0)[..., None], 0.0, allpts)
    names = labels + ghost_labels(g, labels)
    desc = ["marker"] * m + ["ghost (unlabeled point)"] * g
    if template is not None:
        template = check_trial_path(template)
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
