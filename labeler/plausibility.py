"""Is a number physically plausible for a human capture? Checks that warn, not fail.

Two checks, each returning plain values and a list of warnings (sentences a
user can act on):

- :func:`trial_warnings`: a trial's scale (a person is 0.5 to 2.5 m tall: a
  file in metres marked mm, or a coordinate kilometres away, shows here).
- :func:`labeling_fit`: whether a marker set fits the trial it labeled: the
  fraction of the trial's points labeled, the fraction of frames in which
  each group was found, and how far the labeled markers' pair distances are
  from the set's learned ones. An unrelated marker set labels few points,
  finds groups rarely, and what it labels is off its distances.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["trial_warnings", "labeling_fit", "LabelingFit",
           "MIN_LABELED_FRACTION", "MIN_GROUP_FOUND_FRACTION", "MAX_DISTANCE_ERROR_MM"]

HUMAN_EXTENT_MM = (500.0, 2500.0)
"""Plausible range of a person's vertical marker extent (median over frames of the 5-95 % spread), mm."""
MAX_COORDINATE_MM = 50_000.0
"""A marker coordinate further than this from the lab origin (50 m) is not a capture."""
MIN_LABELED_FRACTION = 0.6
"""Below this fraction of the trial's points labeled, the marker set is taken not to fit."""
MIN_GROUP_FOUND_FRACTION = 0.3
"""Median over groups of the fraction of frames each group is found in, below which the set does not fit."""
MAX_DISTANCE_ERROR_MM = 10.0
"""Median |labeled pair distance - learned distance| (within groups) above which the set does not fit."""


def trial_warnings(points) -> list[str]:
    """Warnings about a trial's scale that a human capture would not show.

    Parameters
    ----------
    points : (T, M, 3) float, mm, Z up; NaN missing

    Returns
    -------
    list of str

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> person = rng.uniform([-200, -150, 0], [200, 150, 1700], size=(5, 30, 3))
    >>> trial_warnings(person)
    []
    >>> trial_warnings(person / 1000.0)[0][:39]
    'the markers span 1.55 mm vertically (me'
    """
    x = np.asarray(points, dtype=np.float64)
    out: list[str] = []
    if x.ndim != 3 or x.shape[-1] != 3 or x.size == 0:
        return out
    finite = x[np.all(np.isfinite(x), axis=-1)]
    if len(finite) == 0:
        return ["no marker is seen in any frame"]
    far = np.abs(finite).max()
    if far > MAX_COORDINATE_MM:
        out.append(f"a coordinate is {far:.3g} mm from the lab origin: expected within "
                   f"{MAX_COORDINATE_MM / 1000:g} m (corrupt sample or wrong units?)")
    step = max(1, x.shape[0] // 200)
    ext = []
    for f in x[::step]:
        f = f[np.all(np.isfinite(f), axis=1)]
        if len(f) >= 4:
            lo, hi = np.percentile(f[:, 2], [5, 95])
            ext.append(hi - lo)
    if ext:
        e = float(np.median(ext))
        if not HUMAN_EXTENT_MM[0] <= e <= HUMAN_EXTENT_MM[1]:
            out.append(f"the markers span {e:.3g} mm vertically (median over frames): expected "
                       f"{HUMAN_EXTENT_MM[0]:g} to {HUMAN_EXTENT_MM[1]:g} mm for a person "
                       "(check the file's units, or its vertical axis)")
    return out


@dataclass(frozen=True)
class LabelingFit:
    """How well a marker set fits the trial it labeled.

    ``labeled_fraction`` of the trial's points; ``group_found_fraction``
    (group name -> fraction of frames with at least min(3, size) of its
    markers observed); ``median_distance_error_mm`` (NaN when no pair was
    seen); ``plausible`` and ``warnings``.
    """

    labeled_fraction: float
    group_found_fraction: dict
    median_distance_error_mm: float
    plausible: bool
    warnings: tuple = field(default=())

    def as_dict(self) -> dict:
        """JSON-ready dictionary (NaN as None)."""
        e = self.median_distance_error_mm
        return {"plausible": self.plausible, "labeled_fraction": self.labeled_fraction,
                "group_found_fraction": dict(self.group_found_fraction),
                "median_distance_error_mm": None if not np.isfinite(e) else e,
                "warnings": list(self.warnings)}


def labeling_fit(markerset, points, labels, status) -> LabelingFit:
    """Judge whether ``markerset`` fits the trial it labeled.

    Parameters
    ----------
    markerset : MarkerSet
    points : (T, K, 3) float, mm
        The trial's points, NaN missing.
    labels : (T, K) int64
        Marker index of each point, -1 unlabeled.
    status : (T, M) int8
        Per-marker status (0 observed).

    Returns
    -------
    LabelingFit
    """
    pts = np.asarray(points, dtype=np.float64)
    lab = np.asarray(labels)
    st = np.asarray(status)
    t = pts.shape[0]
    finite = np.all(np.isfinite(pts), axis=2)
    n_points = int(finite.sum())
    labeled = finite & (lab >= 0)
    frac = float(labeled.sum() / n_points) if n_points else 0.0
    mg = np.asarray(markerset.marker_group)
    found = {}
    for gi, g in enumerate(markerset.group_names):
        members = np.flatnonzero(mg == gi)
        need = min(3, len(members))
        seen = (st[:, members] == 0).sum(axis=1) >= need if t else np.zeros(0, bool)
        found[str(g)] = float(seen.mean()) if t else 0.0
    # within-group distances of labeled points against the learned means
    errs = []
    step = max(1, t // 300)
    same = mg[:, None] == mg[None, :]
    for f in range(0, t, step):
        k = np.flatnonzero(labeled[f])
        if len(k) < 2:
            continue
        m_idx = lab[f, k]
        p = pts[f, k]
        d = np.linalg.norm(p[:, None] - p[None, :], axis=2)
        ref = markerset.distance_mean[np.ix_(m_idx, m_idx)]
        ok = same[np.ix_(m_idx, m_idx)] & np.isfinite(ref) & np.triu(np.ones_like(d, bool), 1)
        errs.append(np.abs(d - ref)[ok])
    err = float(np.median(np.concatenate(errs))) if errs and sum(len(e) for e in errs) else float("nan")
    warnings = []
    if frac < MIN_LABELED_FRACTION:
        warnings.append(f"only {100 * frac:.1f} % of the trial's points were labeled (expected at least "
                        f"{100 * MIN_LABELED_FRACTION:g} % when the marker set fits the trial)")
    med_found = float(np.median(list(found.values()))) if found else 0.0
    if med_found < MIN_GROUP_FOUND_FRACTION:
        worst = sorted(found, key=found.get)[:3]
        warnings.append(f"the groups were found in a median {100 * med_found:.1f} % of the frames (expected at "
                        f"least {100 * MIN_GROUP_FOUND_FRACTION:g} %; least found: {', '.join(worst)})")
    if np.isfinite(err) and err > MAX_DISTANCE_ERROR_MM:
        warnings.append(f"the labeled markers sit a median {err:.1f} mm off the marker set's distances "
                        f"(expected at most {MAX_DISTANCE_ERROR_MM:g} mm)")
    if warnings:
        warnings.append("the marker set does not seem to fit this trial: its labels are likely wrong")
    return LabelingFit(frac, found, err, not warnings, tuple(warnings))
