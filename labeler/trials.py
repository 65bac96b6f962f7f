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
rates are kept, and the points are in the input's axes and unit.
:func:`write_trc` has no place for statuses: estimated positions
are written as positions, missing ones as ``NaN``.

Modules: the :class:`Trial` record, its units and vertical axis in
:mod:`labeler.recording`; the formats in :mod:`labeler.c3d_files` and
:mod:`labeler.trc_files`; this module reads and writes either by extension.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .c3d_files import RESIDUAL_ESTIMATED, RESIDUAL_MISSING, RESIDUAL_OBSERVED, read_c3d, read_c3d_status, write_c3d
from .recording import Trial, TrialFileError, detect_up_axis, ghost_labels, up_axis_rotation
from .status import STATUS_AMBIGUOUS, STATUS_MISSING
from .trc_files import read_trc, write_trc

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
    "RESIDUAL_OBSERVED",
    "RESIDUAL_ESTIMATED",
    "RESIDUAL_MISSING",
]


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
