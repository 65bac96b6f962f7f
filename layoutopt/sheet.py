"""The placement sheet: what a suit maker needs at the sewing table, as PDF pages or a PNG.

Pages (landscape A4 or US Letter, every font at least :data:`MIN_FONT_PT`):

1. A title block (layout name, body and height, dates, software version,
   margins) and the front, back, left and right views of the body with every
   visible marker numbered and coloured by group, each view labelled, and a
   legend of the group colours.
2. Close-ups, four groups to a page: each group's skin tinted with its colour,
   seen from the two directions that show its markers best (body parts in
   front of it cut away), its markers numbered, and the list of its numbers
   and names.
3. The table: number, name, group, where to put the marker (its description,
   measured from joint centres, then as a suit maker measures it: distance and
   direction from the nearest palpable landmark and tape distances to the
   other markers of its group, :mod:`layoutopt.landmarks`), its centre in the
   group frame (mm) and its diameter; split over as many pages as needed.

Markers are numbered 1..M in layout order on every page
(:func:`layoutopt.viz.marker_numbers`). Views are orthographic, so lengths on
one picture compare; markers are drawn :data:`DEFAULT_MARKER_SCALE` times their
real size (still sitting on the skin) so they show when printed.

Rendering uses pyvista off-screen through :mod:`layoutopt.viz`; the pages are
matplotlib figures (:func:`sheet_figures`), written by :func:`make_sheet`.
"""
from __future__ import annotations

import datetime as _dt
import logging
import math
import textwrap
from pathlib import Path
from typing import Sequence

import matplotlib.image
import matplotlib.patheffects as pe
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from body_models.files import atomic_output
from body_models.viz import group_colours
from layoutopt import viz
from layoutopt.errors import LayoutoptError
from layoutopt.landmarks import marker_measurements, measurement_text
from layoutopt.layout_check import check_layout
from layoutopt.layout_file import LayoutError
from layoutopt.viz import marker_numbers

__all__ = [
    "DEFAULT_MARKER_SCALE",
    "GROUPS_PER_PAGE",
    "MIN_FONT_PT",
    "PAPER_SIZES_MM",
    "SheetError",
    "make_sheet",
    "place_labels",
    "sheet_figures",
    "table_rows",
]

_log = logging.getLogger(__name__)

MAX_SHEET_DPI = 1200.0
"""Highest PNG resolution of a sheet (a landscape page is then about 14,000 pixels wide)."""
PAPER_SIZES_MM = {"a4": (297.0, 210.0), "letter": (279.4, 215.9)}
"""Landscape page sizes ``(width, height)`` in mm."""

MIN_FONT_PT = 7.0
"""No text on the sheet is smaller than this (points)."""

DEFAULT_MARKER_SCALE = 1.5
"""Markers are drawn this many times their diameter on the sheet's pictures."""

GROUPS_PER_PAGE = 4
"""Close-ups per page (a 2 x 2 grid)."""

_MARGIN_MM = 10.0
_FONT = {"title": 14.0, "head": 9.0, "body": 8.0, "small": 7.5, "number": 8.0}
_MM_PER_IN = 25.4
_TABLE_COLUMNS = (  # (title, width mm, alignment)
    ("No.", 10.0, "right"),
    ("Name", 18.0, "left"),
    ("Group", 24.0, "left"),
    ("Where to put it", 0.0, "left"),  # takes the width left over
    ("x mm", 16.0, "right"),
    ("y mm", 16.0, "right"),
    ("z mm", 16.0, "right"),
    ("Ø mm", 12.0, "right"),
)
_MARGIN_KEYS = (
    ("congruence_margin_mm", "congruence"),
    ("polyhedron_margin_mm", "polyhedron"),
    ("mirror_margin_mm", "mirror"),
    ("isosceles_margin_mm", "isosceles"),
    ("min_spacing_mm", "min. spacing"),
)


class SheetError(LayoutoptError):
    """Bad arguments for a placement sheet (paper, output type, views)."""


# --------------------------------------------------------------------------- page geometry


class _Page:
    """A landscape page of ``paper`` with helpers placing axes in millimetres from the top left."""

    def __init__(self, paper: str):
        self.width, self.height = PAPER_SIZES_MM[paper]
        self.fig = Figure(figsize=(self.width / _MM_PER_IN, self.height / _MM_PER_IN))
        FigureCanvasAgg(self.fig)

    def axes(self, x_mm, y_mm, w_mm, h_mm, *, off=True):
        ax = self.fig.add_axes((x_mm / self.width, 1.0 - (y_mm + h_mm) / self.height, w_mm / self.width,
                                h_mm / self.height))
        if off:
            ax.set_axis_off()
        return ax

    def text(self, x_mm, y_mm, s, *, size=_FONT["body"], **kwargs):
        kwargs.setdefault("va", "top")
        return self.fig.text(x_mm / self.width, 1.0 - y_mm / self.height, s, fontsize=size, **kwargs)


def _header(page: _Page, info: dict, number: int, total: int) -> float:
    """Running head of a page; returns the y (mm) below it."""
    page.text(_MARGIN_MM, _MARGIN_MM - 2, f"{info['name']} — marker placement sheet", size=_FONT["head"],
              weight="bold")
    page.text(page.width - _MARGIN_MM, _MARGIN_MM - 2,
              f"{info['body_line']} · asymmark {info['version']} · page {number} of {total}",
              size=_FONT["small"], ha="right")
    line = page.axes(_MARGIN_MM, _MARGIN_MM + 3.2, page.width - 2 * _MARGIN_MM, 0.01)
    line.axhline(0.5, color="0.4", lw=0.6)
    return _MARGIN_MM + 5.0


def _fmt_mm(value) -> str:
    return "—" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.1f} mm"


def _sheet_info(layout, name: str | None) -> dict:
    margins, source = {}, "recomputed"
    try:
        report = check_layout(layout)
        margins = {k: report.get(k) for k, _ in _MARGIN_KEYS}
    except (LayoutError, ValueError) as exc:  # e.g. a group of fewer than 3 markers
        _log.info("margins not recomputed (%s); using the file's", exc)
        margins = {k: layout.margins.get(k) for k, _ in _MARGIN_KEYS}
        source = "as recorded"
    body = layout.body
    diam = np.unique(layout.marker_diameter_mm)
    return {
        "name": name or "layout",
        "body_line": f"body {body.name}, {body.height_mm:.0f} mm",
        "body_source": body.source,
        "version": layout.software_version,
        "created": layout.created or "not recorded",
        "printed": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "margins": margins,
        "margins_source": source,
        "diameter": ", ".join(f"{d:g}" for d in diam) + " mm",
        "seed": layout.settings.get("seed"),
    }


# --------------------------------------------------------------------------- numbers on pictures


def place_labels(points_px, marker_radius_px, label_size_px, bounds_px) -> np.ndarray:
    """Offsets (N, 2) px for number labels next to points, avoiding each other and the markers.

    Greedy: each label, in order, takes the first of eight positions around
    its point (right, upper right, above, ...) that overlaps least with the
    labels already placed, the marker discs, and the picture's edges.

    Parameters
    ----------
    points_px : (N, 2) float, px
        Label anchors (marker centres), image coordinates (row down).
    marker_radius_px : float or (N,) float, px
    label_size_px : (N, 2) float, px
        Width and height of each label's box.
    bounds_px : (width, height)

    Returns
    -------
    (N, 2) float64
        Offset of each label's centre from its point.

    >>> off = place_labels([[10.0, 10.0], [14.0, 10.0]], 2.0, [[6.0, 4.0], [6.0, 4.0]], (100, 100))
    >>> bool(np.abs(off[0] - off[1]).max() > 0)
    True
    """
    pts = np.asarray(points_px, dtype=np.float64).reshape(-1, 2)
    n = len(pts)
    rad = np.broadcast_to(np.asarray(marker_radius_px, dtype=np.float64), (n,))
    size = np.asarray(label_size_px, dtype=np.float64).reshape(n, 2)
    angles = np.radians([0, 45, 90, 135, 180, 225, 270, 315])
    directions = np.stack([np.cos(angles), -np.sin(angles)], axis=1)
    placed = []
    out = np.zeros((n, 2))

    def overlap(c, s, c2, s2):
        dx = np.minimum(c[0] + s[0] / 2, c2[:, 0] + s2[:, 0] / 2) - np.maximum(c[0] - s[0] / 2, c2[:, 0] - s2[:, 0] / 2)
        dy = np.minimum(c[1] + s[1] / 2, c2[:, 1] + s2[:, 1] / 2) - np.maximum(c[1] - s[1] / 2, c2[:, 1] - s2[:, 1] / 2)
        return (np.clip(dx, 0, None) * np.clip(dy, 0, None)).sum()

    discs = np.hstack([pts, 2 * rad[:, None], 2 * rad[:, None]])
    for i in range(n):
        best, best_cost = None, np.inf
        for k, d in enumerate(directions):
            reach = rad[i] + 0.5 * np.abs(d) @ size[i] + 1.0
            c = pts[i] + reach * d
            cost = 0.0
            if placed:
                p = np.asarray(placed)
                cost += 4.0 * overlap(c, size[i], p[:, :2], p[:, 2:])
            cost += 2.0 * overlap(c, size[i], discs[:, :2], discs[:, 2:])
            lo, hi = c - size[i] / 2, c + size[i] / 2
            outside = np.clip(-lo, 0, None).sum() + np.clip(hi - np.asarray(bounds_px, float), 0, None).sum()
            cost += 10.0 * outside * size[i].max() + 1e-3 * k
            if cost < best_cost:
                best, best_cost = c, cost
        out[i] = best - pts[i]
        placed.append(np.concatenate([best, size[i]]))
    return out


def _draw_view(ax, view, layout, *, number_size=_FONT["number"], marker_scale=DEFAULT_MARKER_SCALE):
    """Show a rendered view in ``ax`` with its visible markers numbered."""
    ax.imshow(view.image, interpolation="lanczos")
    ax.set_xlim(-0.5, view.image.shape[1] - 0.5)
    ax.set_ylim(view.image.shape[0] - 0.5, -0.5)
    ax.set_axis_off()
    index = np.flatnonzero(view.marker_visible)
    if not len(index):
        return []
    fig = ax.figure
    box = ax.get_position()
    ax_w_in = box.width * fig.get_figwidth()
    px_per_pt = view.image.shape[1] / ax_w_in / 72.0
    numbers = marker_numbers(layout)[index]
    text_h = number_size * 1.15 * px_per_pt
    sizes = np.array([[0.62 * number_size * len(str(k)) * px_per_pt + 2 * px_per_pt, text_h] for k in numbers])
    radius = 0.5 * marker_scale * layout.marker_diameter_mm[index] / view.mm_per_px
    offsets = place_labels(view.marker_xy[index], radius, sizes, (view.image.shape[1], view.image.shape[0]))
    texts = []
    for j, i in enumerate(index):
        x, y = view.marker_xy[i] + offsets[j]
        t = ax.text(x, y, str(numbers[j]), fontsize=number_size, ha="center", va="center", color="black",
                    weight="bold", path_effects=[pe.withStroke(linewidth=2.2, foreground="white")])
        texts.append(t)
    return texts


def _legend(page: _Page, layout, y_mm: float) -> None:
    colours = group_colours(layout.group_names)
    counts = layout.group_counts()
    n = layout.n_groups
    width = page.width - 2 * _MARGIN_MM
    ax = page.axes(_MARGIN_MM, y_mm, width, 5.0)
    ax.set_xlim(0, width)
    ax.set_ylim(0, 5)
    step = width / n
    for g in range(n):
        x = g * step
        ax.add_patch(Rectangle((x, 1.0), 3.0, 3.0, facecolor=colours[g], edgecolor="black", lw=0.4))
        ax.text(x + 4.0, 2.5, f"{layout.group_names[g]} ({counts[g]})", fontsize=_FONT["small"], va="center")


def _title_block(page: _Page, info: dict, layout, y_mm: float) -> float:
    m = info["margins"]
    margins = ", ".join(f"{label} {_fmt_mm(m.get(key))}" for key, label in _MARGIN_KEYS)
    left = [
        f"Layout: {info['name']}    {layout.n_markers} markers on {layout.n_groups} groups, "
        f"marker diameter {info['diameter']}",
        f"Body: {layout.body.name} ({info['body_source']}), standing height {layout.body.height_mm:.0f} mm",
        f"Designed: {info['created']}    printed: {info['printed']}    software: asymmark {info['version']}"
        + (f"    seed {info['seed']}" if info["seed"] is not None else ""),
        f"Margins ({info['margins_source']}): {margins}",
    ]
    page.text(_MARGIN_MM, y_mm, f"{info['name']}", size=_FONT["title"], weight="bold")
    for k, line in enumerate(left):
        page.text(_MARGIN_MM, y_mm + 7.0 + 4.0 * k, line, size=_FONT["body"])
    note = ("Numbers match the table at the end. Left and right are the subject's. "
            f"Markers are drawn {DEFAULT_MARKER_SCALE:g}× their real size; a number is shown where its marker is seen.")
    page.text(_MARGIN_MM, y_mm + 7.0 + 4.0 * len(left), note, size=_FONT["small"], color="0.25")
    return y_mm + 7.0 + 4.0 * len(left) + 5.0


def _row_of_views(page: _Page, views, layout, x_mm, y_mm, w_mm, h_mm, *, caption_size=_FONT["head"],
                  gap_mm=3.0, marker_scale=DEFAULT_MARKER_SCALE):
    """Views side by side at one scale, fitted into a box, captions (wrapped to the view) above."""
    line_mm = caption_size / 72 * _MM_PER_IN * 1.25
    world_w = np.array([v.image.shape[1] * v.mm_per_px for v in views])  # mm on the body
    world_h = np.array([v.image.shape[0] * v.mm_per_px for v in views])
    avail_w = w_mm - gap_mm * (len(views) - 1)
    scale = min((h_mm - 2 * line_mm) / world_h.max(), avail_w / world_w.sum())  # paper mm per body mm
    widths = world_w * scale
    labels = []
    for v, ww in zip(views, widths):
        chars = max(8, int(ww / (caption_size * 0.6 / 72 * _MM_PER_IN)))
        labels.append(textwrap.wrap(v.label, chars))
    caption_h = max(len(lines) for lines in labels) * line_mm + 0.8
    scale = min(scale, (h_mm - caption_h) / world_h.max())
    widths, heights = world_w * scale, world_h * scale
    total = widths.sum() + gap_mm * (len(views) - 1)
    x = x_mm + 0.5 * (w_mm - total)
    for v, lines, ww, hh in zip(views, labels, widths, heights):
        page.text(x + 0.5 * ww, y_mm + caption_h - 0.8, "\n".join(lines), size=caption_size, ha="center",
                  va="bottom", weight="bold", linespacing=1.1)
        ax = page.axes(x, y_mm + caption_h, ww, hh)
        _draw_view(ax, v, layout, marker_scale=marker_scale)
        x += ww + gap_mm
    return scale


# --------------------------------------------------------------------------- the table


def table_rows(layout, measurements=None) -> list[tuple[str, ...]]:
    """The table's rows: number, name, group, description, x, y, z (mm, group frame), diameter (mm).

    ``measurements`` (from :func:`layoutopt.landmarks.marker_measurements`)
    add the landmark distances and tapes to each description.

    >>> from layoutopt.layout_file import BodyInfo, Layout
    >>> lay = Layout(names=("A1", "A2", "A3"), group_names=("head",), group_parents=(None,),
    ...              marker_group=[0, 0, 0], positions=[[0, 90, 100], [60, 40, 120], [-50, -20, 150.25]],
    ...              body=BodyInfo("default", "", 1666.0), descriptions=("front", "left", "back"))
    >>> table_rows(lay)[2]
    ('3', 'A3', 'head', 'back', '-50.0', '-20.0', '150.2', '14')
    """
    rows = []
    for i, number in enumerate(marker_numbers(layout)):
        p = layout.positions[i]
        desc = layout.descriptions[i] or "—"
        if measurements is not None:
            desc = f"{desc.rstrip('.')}. {measurement_text(measurements[i])}"
        rows.append((str(number), layout.names[i], layout.group_names[layout.marker_group[i]],
                     desc, *(f"{c:.1f}" for c in p),
                     f"{layout.marker_diameter_mm[i]:g}"))
    return rows


def _table_pages(paper: str, layout, top_mm: float, measurements=None) -> list[list[tuple[tuple[str, ...], list[str]]]]:
    """Rows split into pages; each row with its wrapped description lines."""
    width, height = PAPER_SIZES_MM[paper]
    desc_w = width - 2 * _MARGIN_MM - sum(w for _, w, _ in _TABLE_COLUMNS)
    chars = int(desc_w / (_FONT["body"] * 0.5 / 72 * _MM_PER_IN))
    line_h = _FONT["body"] / 72 * _MM_PER_IN * 1.35
    avail = height - _MARGIN_MM - top_mm - 17.0
    pages, page, used = [], [], 0.0
    for row in table_rows(layout, measurements):
        lines = textwrap.wrap(row[3], chars) or [""]
        h = len(lines) * line_h + 1.6
        if page and used + h > avail:
            pages.append(page)
            page, used = [], 0.0
        page.append((row, lines))
        used += h
    pages.append(page)
    return pages


def _draw_table(page: _Page, layout, rows, y_mm: float, *, first: bool, continued: bool) -> None:
    colours = dict(zip(layout.group_names, group_colours(layout.group_names)))
    width = page.width - 2 * _MARGIN_MM
    desc_w = width - sum(w for _, w, _ in _TABLE_COLUMNS)
    widths = [w or desc_w for _, w, _ in _TABLE_COLUMNS]
    title = "Markers" + (" (continued)" if continued else "")
    page.text(_MARGIN_MM, y_mm, title, size=_FONT["head"] + 2, weight="bold")
    y = y_mm + 6.0
    if first:
        page.text(_MARGIN_MM, y, "Position: the marker centre in its group's frame (mm): origin at the proximal "
                  "joint centre, z along the bone, y anterior (flexor side on the arms), x = y × z.\n"
                  "'Where to put it' is measured from joint centres, then from the nearest palpable landmark "
                  "(straight line; up/anterior/lateral in standing) with tapes to the group's other markers; "
                  "left and right are the subject's.", size=_FONT["small"], color="0.25", linespacing=1.3)
        y += 8.0
    line_h = _FONT["body"] / 72 * _MM_PER_IN * 1.35
    total_h = sum(len(lines) * line_h + 1.6 for _, lines in rows) + line_h + 2.0
    ax = page.axes(_MARGIN_MM, y, width, total_h)
    ax.set_xlim(0, width)
    ax.set_ylim(total_h, 0)
    xs = np.concatenate([[0.0], np.cumsum(widths)])
    ax.add_patch(Rectangle((0, 0), width, line_h + 1.6, facecolor="0.88", edgecolor="none"))
    for (name, _, align), x0, w in zip(_TABLE_COLUMNS, xs[:-1], widths):
        xt = x0 + (w - 1.0 if align == "right" else 1.0)
        ax.text(xt, 0.8 + 0.5 * line_h, name, fontsize=_FONT["body"], weight="bold", ha=align, va="center")
    yy = line_h + 1.6
    for r, (row, lines) in enumerate(rows):
        h = len(lines) * line_h + 1.6
        if r % 2:
            ax.add_patch(Rectangle((0, yy), width, h, facecolor="0.95", edgecolor="none"))
        for c, ((_, _, align), x0, w) in enumerate(zip(_TABLE_COLUMNS, xs[:-1], widths)):
            xt = x0 + (w - 1.0 if align == "right" else 1.0)
            if c == 2:
                ax.add_patch(Rectangle((x0 + 0.8, yy + 0.8 + 0.5 * line_h - 1.4), 2.8, 2.8,
                                       facecolor=colours[row[2]], edgecolor="black", lw=0.4))
                xt = x0 + 4.6
            text = "\n".join(lines) if c == 3 else row[c]
            ax.text(xt, yy + 0.8, text, fontsize=_FONT["body"], ha=align, va="top", linespacing=1.2,
                    weight="bold" if c == 0 else "normal")
        yy += h
        ax.axhline(yy, color="0.75", lw=0.3)


# --------------------------------------------------------------------------- close-ups


def _closeup_cell(page: _Page, layout, views, group: str, x_mm, y_mm, w_mm, h_mm) -> None:
    gi = layout.group_index(group)
    colour = group_colours(layout.group_names)[gi]
    members = layout.group_members(group)
    numbers = marker_numbers(layout)[members]
    span = f"{numbers.min()}–{numbers.max()}" if len(numbers) > 1 else f"{numbers[0]}"
    ax = page.axes(x_mm, y_mm + 0.6, 3.4, 3.4)
    ax.add_patch(Rectangle((0, 0), 1, 1, facecolor=colour, edgecolor="black", lw=0.5, transform=ax.transAxes))
    page.text(x_mm + 5.0, y_mm, f"{group}: markers {span}", size=_FONT["head"] + 1, weight="bold")
    list_w = 32.0
    seen = np.zeros(layout.n_markers, dtype=bool)
    for v in views:
        seen |= v.marker_visible
    lines = [f"{n}  {layout.names[i]}" + ("" if seen[i] else "  (not seen)") for n, i in zip(numbers, members)]
    page.text(x_mm + w_mm - list_w, y_mm + 8.0, "\n".join(lines), size=_FONT["body"], linespacing=1.35,
              family="DejaVu Sans Mono")
    _row_of_views(page, views, layout, x_mm, y_mm + 6.0, w_mm - list_w - 2.0, h_mm - 6.0,
                  caption_size=_FONT["small"], marker_scale=DEFAULT_MARKER_SCALE)


# --------------------------------------------------------------------------- assembling


def sheet_figures(layout, body, *, paper: str = "a4", name: str | None = None,
                  body_views: Sequence[str] = ("front", "back", "left", "right"),
                  closeups: bool = True) -> list:
    """The sheet's pages as matplotlib figures (landscape), in order.

    Parameters
    ----------
    layout : layoutopt.layout_file.Layout
    body : body_models.mesh.Body
        The body the layout was designed on (same scale).
    paper : {'a4', 'letter'}
    name : str, optional
        Layout name shown in the title (e.g. the file's stem).
    body_views : sequence of str
        Whole-body views of page 1 (names of :data:`layoutopt.viz.VIEW_DIRECTIONS`).
    closeups : bool
        Include the per-group close-up pages (when False, the page numbers
        still count them).

    Returns
    -------
    list of matplotlib.figure.Figure
    """
    paper = _check_paper(paper)
    body_views = viz._check_views(body_views)
    info = _sheet_info(layout, name)
    views = viz.render_layout_views(body, layout, None, body_views, marker_scale=DEFAULT_MARKER_SCALE)
    groups = [g for g in layout.group_names if g in [str(b) for b in body.group_names]]
    n_closeup_pages = math.ceil(len(groups) / GROUPS_PER_PAGE)  # counted even when not drawn
    if not closeups:
        groups = []
    group_views = {g: viz.render_group_views(body, layout, g, marker_scale=DEFAULT_MARKER_SCALE) for g in groups}
    width, height = PAPER_SIZES_MM[paper]
    table_top = _MARGIN_MM + 5.0 + 6.0

    table_pages = _table_pages(paper, layout, table_top + 5.0, marker_measurements(layout, body))
    total = 1 + n_closeup_pages + len(table_pages)
    figures = []

    page = _Page(paper)
    y = _header(page, info, 1, total)
    y = _title_block(page, info, layout, y + 1.0)
    legend_h = 7.0
    _row_of_views(page, views, layout, _MARGIN_MM, y, width - 2 * _MARGIN_MM, height - _MARGIN_MM - y - legend_h)
    _legend(page, layout, height - _MARGIN_MM - 5.0)
    figures.append(page.fig)

    cell_w = 0.5 * (width - 2 * _MARGIN_MM - 6.0)
    for p in range(n_closeup_pages if closeups else 0):
        page = _Page(paper)
        y = _header(page, info, 2 + p, total) + 2.0
        cell_h = 0.5 * (height - _MARGIN_MM - y - 4.0)
        for k, g in enumerate(groups[p * GROUPS_PER_PAGE:(p + 1) * GROUPS_PER_PAGE]):
            row, col = divmod(k, 2)
            _closeup_cell(page, layout, group_views[g], g, _MARGIN_MM + col * (cell_w + 6.0),
                          y + row * (cell_h + 4.0), cell_w, cell_h)
        figures.append(page.fig)

    for t, rows in enumerate(table_pages):
        page = _Page(paper)
        y = _header(page, info, 2 + n_closeup_pages + t, total)
        _draw_table(page, layout, rows, y + 2.0, first=t == 0, continued=t > 0)
        figures.append(page.fig)
    return figures


def _check_paper(paper) -> str:
    key = str(paper).lower()
    if key not in PAPER_SIZES_MM:
        raise SheetError(f"paper: expected one of {sorted(PAPER_SIZES_MM)}, got {paper!r}")
    return key


def _stack_png(figures, path: Path, dpi: float) -> None:
    images = []
    for fig in figures:
        fig.set_dpi(dpi)
        fig.canvas.draw()
        images.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
    gap = np.full((int(dpi / 8), images[0].shape[1], 3), 160, dtype=np.uint8)
    parts = []
    for k, im in enumerate(images):
        if k:
            parts.append(gap)
        parts.append(im)
    matplotlib.image.imsave(path, np.vstack(parts))


def make_sheet(layout, body, path, *, paper: str = "a4", name: str | None = None,
               body_views: Sequence[str] = ("front", "back", "left", "right"), png_pages: str = "all",
               dpi: float = 150.0) -> Path:
    """Write the placement sheet: a multi-page PDF, or a PNG.

    Parameters
    ----------
    layout : layoutopt.layout_file.Layout
    body : body_models.mesh.Body
        The body the layout was designed on.
    path : str or Path
        ``.pdf`` (every page) or ``.png``.
    paper : {'a4', 'letter'}
        Landscape pages.
    name : str, optional
        Layout name in the title (default: the output file's stem).
    body_views : sequence of str
        Whole-body views on page 1.
    png_pages : {'all', 'first'}
        For a PNG: every page stacked top to bottom, or page 1 only.
    dpi : float
        Resolution of a PNG (a PDF keeps text as vector).

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    SheetError
        Unknown paper, output type or ``png_pages``.
    """
    path = Path(path)
    kind = path.suffix.lower()
    if kind not in (".pdf", ".png"):
        raise SheetError(f"path: expected a .pdf or .png file, got {str(path)!r}")
    if png_pages not in ("all", "first"):
        raise SheetError(f"png_pages: expected 'all' or 'first', got {png_pages!r}")
    paper = _check_paper(paper)
    if not (isinstance(dpi, (int, float)) and 0 < dpi <= MAX_SHEET_DPI):
        raise SheetError(f"dpi: expected a resolution above 0 and at most {MAX_SHEET_DPI:g}, got {dpi!r}")
    figures = sheet_figures(layout, body, paper=paper, name=name or path.stem, body_views=body_views,
                            closeups=not (kind == ".png" and png_pages == "first"))
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_output(path, option="sheet") as tmp:
        if kind == ".pdf":
            with PdfPages(tmp, metadata={"Title": f"{name or path.stem}: marker placement sheet",
                                         "Creator": f"asymmark {layout.software_version}"}) as pdf:
                for fig in figures:
                    pdf.savefig(fig)
        else:
            _stack_png(figures[:1] if png_pages == "first" else figures, tmp, dpi)
    _log.info("wrote %s (%d pages)", path, len(figures))
    return path
