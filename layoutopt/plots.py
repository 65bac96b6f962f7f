"""Robustness curves: how labeling holds up as captures get worse, one line per layout.

The curves dict
---------------
:func:`layoutopt.scoring.robustness_curves` computes, and :func:`plot_robustness`
draws, a plain JSON-ready dict::

    {layout_name: {axis: {"x": [x0, x1, ...],
                          "accuracy": [...], "wrong_label_rate": [...], ...}}}

- ``layout_name``: any label, e.g. ``"optimized"`` or ``"symmetric"``;
- ``axis``: what was varied, the other settings held fixed: ``"dropout"``
  (dropout rate, a fraction), ``"ghosts"`` (mean ghost points per frame),
  ``"sta_mm"`` (soft-tissue artifact amplitude, mm), ``"noise_mm"``
  (measurement noise, mm);
- ``"x"``: the values of the axis; every metric list has the same length.
  Metrics are the keys of ``labeler evaluate``: ``accuracy``,
  ``wrong_label_rate`` (fractions), ``f1``, ``ambiguous_rate``, ...

Axes are drawn in the order of :data:`AXIS_LABELS` (others after them);
layouts in the order of the dict. ``layoutopt plot`` reads such dicts from
JSON files (:func:`read_curves`).
"""
from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import Mapping, Sequence

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import PercentFormatter

from body_models.files import atomic_output, write_text_atomic
from layoutopt.errors import LayoutoptError

__all__ = [
    "AXIS_LABELS",
    "METRIC_LABELS",
    "PlotError",
    "check_curves",
    "merge_curves",
    "plot_robustness",
    "read_curves",
]

_log = logging.getLogger(__name__)

AXIS_LABELS = {
    "dropout": "dropout rate (fraction of marker samples)",
    "ghosts": "ghost points per frame",
    "sta_mm": "soft-tissue artifact amplitude (mm)",
    "noise_mm": "measurement noise (mm)",
}
"""Axis titles with units, in drawing order."""

METRIC_LABELS = {
    "accuracy": "accuracy",
    "wrong_label_rate": "wrong-label rate",
    "f1": "F1 score",
    "ambiguous_rate": "ambiguous rate",
    "precision": "precision",
    "recall": "recall",
}
"""Row titles; these metrics are fractions, drawn in percent (the tick labels say %)."""

MAX_PLOT_DPI = 2400.0
"""Highest resolution of a raster plot (a figure of a few inches stays within matplotlib's image limits)."""

_STYLES = ("-o", "--s", "-.^", ":D", "-v", "--P")


class PlotError(LayoutoptError):
    """Curves that cannot be drawn (wrong structure, unknown metric, unreadable file)."""


def check_curves(curves, *, source: str = "curves", metrics: Sequence[str] = ()) -> dict:
    """Validate a curves dict (see the module docstring); returns it as plain lists of floats.

    Raises
    ------
    PlotError
        Naming the layout, axis and field at fault.

    >>> check_curves({"a": {"dropout": {"x": [0, 0.1], "accuracy": [1, 0.9]}}})["a"]["dropout"]["x"]
    [0.0, 0.1]
    """
    if not isinstance(curves, Mapping) or not curves:
        raise PlotError(f"{source}: expected a mapping {{layout: {{axis: {{x: [...], metric: [...]}}}}}}, "
                        f"got {type(curves).__name__ if not isinstance(curves, Mapping) else 'an empty mapping'}")
    out = {}
    for name, axes in curves.items():
        where = f"{source}: layout {name!r}"
        if not isinstance(axes, Mapping) or not axes:
            raise PlotError(f"{where}: expected a mapping of axes (dropout, ghosts, sta_mm), got {axes!r:.60}")
        out[str(name)] = {}
        for axis, row in axes.items():
            if not isinstance(row, Mapping) or "x" not in row:
                raise PlotError(f"{where}, axis {axis!r}: expected a mapping with 'x' and metric lists, got {row!r:.60}")
            fixed = {}
            for key, values in row.items():
                if not isinstance(values, Sequence) or isinstance(values, str):
                    raise PlotError(f"{where}, axis {axis!r}, {key!r}: expected a list of numbers, got {values!r:.60}")
                try:
                    fixed[str(key)] = [float("nan") if v is None else float(v) for v in values]
                except (TypeError, ValueError):
                    raise PlotError(f"{where}, axis {axis!r}, {key!r}: expected a list of numbers, "
                                    f"got {list(values)!r:.60}") from None
                if len(fixed[str(key)]) != len(row["x"]):
                    raise PlotError(f"{where}, axis {axis!r}, {key!r}: expected {len(row['x'])} values (one per x), "
                                    f"got {len(fixed[str(key)])}")
            if not fixed["x"]:
                raise PlotError(f"{where}, axis {axis!r}: expected at least one x value, got none")
            for metric in metrics:
                if metric not in fixed:
                    raise PlotError(f"{where}, axis {axis!r}: expected metric {metric!r}, got only "
                                    f"{sorted(k for k in fixed if k != 'x')}")
            out[str(name)][str(axis)] = fixed
    return out


def curves_data_path(picture) -> Path:
    """Where ``layoutopt score --plot PICTURE`` writes the curves' data: ``PICTURE`` with ``.json``.

    >>> curves_data_path("out/curves.png").as_posix()
    'out/curves.json'
    """
    return Path(picture).with_suffix(".json")


def write_curves(path, curves) -> Path:
    """Write a curves dict as JSON (``{"curves": ...}``) that :func:`read_curves` reads back; atomic.

    NaN values are written as ``null``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = write_curves(pathlib.Path(tempfile.mkdtemp()) / "c.json",
    ...                  {"a": {"dropout": {"x": [0, 0.1], "accuracy": [1, float("nan")]}}})
    >>> read_curves(p)["a"]["dropout"]["accuracy"][0]
    1.0
    """
    clean = check_curves(curves)
    plain = {n: {a: {k: [None if math.isnan(v) else v for v in vals] for k, vals in row.items()}
                 for a, row in axes.items()} for n, axes in clean.items()}
    return write_text_atomic(path, json.dumps({"curves": plain}, indent=1) + "\n", option="curves data")


def merge_curves(named: Sequence[tuple[str, Mapping]]) -> dict:
    """Merge curves dicts from several sources; a layout name seen twice gets `` (source)`` appended.

    >>> merge_curves([("a.json", {"opt": {}}), ("b.json", {"opt": {}})]).keys()
    dict_keys(['opt', 'opt (b)'])
    """
    out = {}
    for source, curves in named:
        for name, axes in curves.items():
            key = name
            if key in out:
                key = f"{name} ({Path(source).stem})"
            k = 2
            while key in out:
                key = f"{name} ({Path(source).stem} {k})"
                k += 1
            out[key] = axes
    return out


def read_curves(path) -> dict:
    """Read a curves JSON file: the curves dict itself, or an object with a ``curves`` key.

    Raises
    ------
    PlotError
        Unreadable file, bad JSON (with its line) or a bad structure.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise PlotError(f"{path}: expected a readable JSON file of curves, got {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise PlotError(f"{path} line {exc.lineno}: expected JSON, got a syntax error ({exc.msg})") from None
    if isinstance(data, Mapping) and "curves" in data:
        data = data["curves"]
    return check_curves(data, source=str(path))


def _axis_order(curves) -> list[str]:
    seen = []
    for axes in curves.values():
        for axis in axes:
            if axis not in seen:
                seen.append(axis)
    known = [a for a in AXIS_LABELS if a in seen]
    return known + [a for a in seen if a not in AXIS_LABELS]


def plot_robustness(curves, path=None, *, metrics: Sequence[str] = ("accuracy", "wrong_label_rate"),
                    title: str | None = None, dpi: float = 150.0):
    """Draw robustness curves: one column per axis, one row per metric, one line per layout.

    Parameters
    ----------
    curves : dict
        See the module docstring.
    path : str or Path, optional
        Also save the figure there (PNG, PDF or SVG, by the suffix).
    metrics : sequence of str
        Rows, top to bottom (fractions, drawn in percent).
    title : str, optional
    dpi : float
        For a raster file.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = plot_robustness({"optimized": {"dropout": {"x": [0.0, 0.2], "accuracy": [1.0, 0.99],
    ...                                                  "wrong_label_rate": [0.0, 0.001]}}})
    >>> [ax.get_xlabel() for ax in fig.axes][-1]
    'dropout rate (fraction of marker samples)'
    """
    metrics = [metrics] if isinstance(metrics, str) else list(metrics)
    if not metrics:
        raise PlotError("metrics: expected at least one metric name, got none")
    curves = check_curves(curves, metrics=metrics)
    axes_names = _axis_order(curves)
    n_rows, n_cols = len(metrics), len(axes_names)
    fig = Figure(figsize=(3.6 * n_cols + 0.6, 2.8 * n_rows + 0.9), layout="constrained")
    FigureCanvasAgg(fig)
    grid = fig.subplots(n_rows, n_cols, squeeze=False)
    for c, axis in enumerate(axes_names):
        for r, metric in enumerate(metrics):
            ax = grid[r][c]
            for k, (name, per_axis) in enumerate(curves.items()):
                if axis not in per_axis:
                    continue
                row = per_axis[axis]
                ax.plot(row["x"], [100.0 * v for v in row[metric]], _STYLES[k % len(_STYLES)], label=name,
                        color=f"C{k}", markersize=4, linewidth=1.5)
            ax.yaxis.set_major_formatter(PercentFormatter(100.0, decimals=None))
            ax.grid(True, color="0.9")
            if r == n_rows - 1:
                ax.set_xlabel(AXIS_LABELS.get(axis, axis))
            if c == 0:
                ax.set_ylabel(METRIC_LABELS.get(metric, metric))
            if r == 0:
                ax.set_title(f"varying {AXIS_LABELS.get(axis, axis).split(' (')[0]}", fontsize=10)
    handles, labels = grid[0][0].get_legend_handles_labels()
    for ax in grid.flat:  # layouts missing from the first panel
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc="outside lower center", ncol=min(len(labels), 4), frameon=False)
    if title:
        fig.suptitle(title)
    if path is not None:
        if not 0 < dpi <= MAX_PLOT_DPI:
            raise PlotError(f"dpi: expected a resolution above 0 and at most {MAX_PLOT_DPI:g}, got {dpi!r}")
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_output(path, option="plot") as tmp:
            fig.savefig(tmp, dpi=dpi, format=path.suffix.lower().lstrip(".") or None)
        _log.info("wrote %s", path)
    return fig

