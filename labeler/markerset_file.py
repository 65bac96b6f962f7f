"""Marker-set YAML files, and layout files read as marker sets.

Marker-set file (schema ``asymmark-markerset/1``, written by ``labeler fit``)::

    schema: asymmark-markerset/1
    groups:
    - {name: pelvis, parent: null}
    - {name: thigh_l, parent: pelvis}
    markers:
    - {name: LASI, group: pelvis, position_mm: [12.5, -80.1, 3.0]}
    - {name: LTHI, group: thigh_l, position_mm: null}     # frame unknown (< 3 markers)
    pairs:
    - {a: LASI, b: RASI, mean: 231.2, std: 1.9, min: 226.0, max: 236.1}
    joints:                                              # optional
    - {group: thorax, in_parent_mm: [0.4, 20.1, 160.2], in_group_mm: [1.0, -3.2, -95.7], spread_mm: 3.5}

``joints`` (optional) gives, for a rigid group and its rigid parent, the
centre of the joint between them in the parent's frame and in the group's
frame, and their RMS disagreement over the fitting frames (learned by
``labeler fit``; the labeler drops answers whose poses disagree about it).
``pairs`` lists every pair whose distance is known (mm); any other pair is
unknown (NaN). A within-group pair missing from ``pairs`` is taken from the
positions (std 0), so a hand-written file may give positions only.

Layout file (schema ``asymmark-layout/1``, written by layoutopt)::

    schema: asymmark-layout/1
    groups:
    - {name: thigh_l, parent: pelvis, tolerance_mm: 6.0}
    markers:
    - {name: TL1, group: thigh_l, position_mm: [x, y, z], ...}

read as :func:`labeler.markerset.markerset_from_positions` with a distance
spread per group of ``tolerance_mm / DEFAULT_TOLERANCE_SCALE`` (so the
labeler's default tolerance equals ``tolerance_mm``), or the default spread
when the group gives none. Extra keys in marker or group entries are
ignored (layoutopt stores more there).

Errors are :class:`MarkerSetFileError` naming the file and the YAML line.
"""
from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Mapping

import numpy as np

from body_models.files import write_text_atomic
from body_models.yamlfiles import Flow, FlowMapping, Scalar, dump_yaml, line_of, load_yaml_file, node_at
from labeler.errors import LabelerError

from .markerset import DEFAULT_TOLERANCE_SCALE, MarkerSet, MarkerSetError, markerset_from_positions

MAX_MARKERS = 1000
"""Most markers a marker-set or layout file may hold for the labeler."""

__all__ = ["MarkerSetFileError", "markerset_from_layout", "markerset_to_yaml", "read_markerset", "write_markerset", "MARKERSET_SCHEMA", "LAYOUT_SCHEMA"]

_log = logging.getLogger(__name__)

MARKERSET_SCHEMA = "asymmark-markerset/1"
LAYOUT_SCHEMA = "asymmark-layout/1"
"""Schema tag of a layout file (written by :mod:`layoutopt.layout_file`, read here too): its one home."""


class MarkerSetFileError(LabelerError):
    """A marker-set or layout file is malformed (the message names file and line)."""


def _num(v: float) -> Scalar:
    """A float rounded to 6 decimals, as YAML reads it back (YAML 1.1 needs a dot: never ``1e-06``)."""
    if not math.isfinite(v):
        return Scalar(".nan")
    return Scalar(np.format_float_positional(round(float(v), 6), precision=6, trim="0"))


def _vec_text(v) -> Flow:
    """A flow-style YAML list of numbers."""
    return Flow(_num(x) for x in v)


def _number(v):
    """A YAML value as a float (numbers, or strings such as '1e-6' that YAML 1.1 leaves as text); None if not."""
    if isinstance(v, bool):
        return None
    if isinstance(v, (int, float)):
        return float(v)
    if isinstance(v, str):
        try:
            return float(v)
        except ValueError:
            return None
    return None


def write_markerset(path, markerset: MarkerSet) -> None:
    """Write a marker set as YAML (schema ``asymmark-markerset/1``).

    Parameters
    ----------
    path : str or Path
    markerset : MarkerSet

    Raises
    ------
    body_models.files.FileWriteError
        The file cannot be written (it is written atomically and checked).

    Examples
    --------
    >>> import tempfile, os
    >>> from labeler.markerset import markerset_from_positions
    >>> ms = markerset_from_positions(["a", "b", "c"], {"g": ["a", "b", "c"]},
    ...                               [[0, 0, 0], [100, 0, 0], [0, 50, 0]])
    >>> p = os.path.join(tempfile.mkdtemp(), "ms.yaml")
    >>> write_markerset(p, ms)
    >>> read_markerset(p).names
    ('a', 'b', 'c')
    """
    if not isinstance(markerset, MarkerSet):
        raise MarkerSetFileError(f"markerset: expected a MarkerSet, got {type(markerset).__name__}")
    write_text_atomic(path, markerset_to_yaml(markerset), option="marker set")


def markerset_to_yaml(markerset: MarkerSet) -> str:
    """The YAML text of a marker set (schema ``asymmark-markerset/1``), numbers rounded to 6 decimals.

    One flow-style line per group, marker, known pair and known joint.
    """
    ms = markerset
    groups = [FlowMapping(name=str(g), parent=None if p is None else str(p))
              for g, p in zip(ms.group_names, ms.group_parents)]
    markers = []
    for i, n in enumerate(ms.names):
        pos = ms.positions[i]
        markers.append(FlowMapping(name=str(n), group=str(ms.group_names[ms.marker_group[i]]),
                                   position_mm=_vec_text(pos) if np.all(np.isfinite(pos)) else None))
    pairs = []
    m = ms.n_markers
    for i in range(m):
        for j in range(i + 1, m):
            mu = ms.distance_mean[i, j]
            if np.isfinite(mu):
                pairs.append(FlowMapping(a=str(ms.names[i]), b=str(ms.names[j]), mean=_num(mu),
                                         std=_num(ms.distance_std[i, j]), min=_num(ms.distance_min[i, j]),
                                         max=_num(ms.distance_max[i, j])))
    doc = {"schema": MARKERSET_SCHEMA, "groups": groups, "markers": markers, "pairs": pairs}
    known = np.flatnonzero(np.isfinite(ms.joint_spread_mm))
    if len(known):
        doc["joints"] = [FlowMapping(group=str(ms.group_names[gi]), in_parent_mm=_vec_text(ms.joint_in_parent[gi]),
                                     in_group_mm=_vec_text(ms.joint_in_group[gi]), spread_mm=_num(ms.joint_spread_mm[gi]))
                         for gi in known.tolist()]
    return dump_yaml(doc, allow_unicode=False)


class _Doc:
    """A YAML document read through :mod:`body_models.yamlfiles`: its data and node tree, for error lines."""

    def __init__(self, path: Path):
        self.path = path
        self.data, self.node = load_yaml_file(path, error=MarkerSetFileError, what="marker-set or layout file",
                                              syntax_message="{source}, line {line}: not valid YAML ({problem})")

    def fail(self, node, msg: str):
        line = line_of(node)
        raise MarkerSetFileError(f"{self.path}{'' if line is None else f', line {line}'}: {msg}")

    def child(self, node, key):
        """Value node of ``key`` in a mapping node (or item ``key`` of a sequence node)."""
        return node_at(node, key)


def _entries(doc: _Doc, key: str, required: tuple, *, allow_empty=False):
    data = doc.data
    node = doc.child(doc.node, key)
    if key not in data:
        doc.fail(doc.node, f"expected a top-level {key!r} list, got keys {sorted(map(str, data))}")
    seq = data[key]
    if seq is None and allow_empty:
        return []
    if not isinstance(seq, list):
        doc.fail(node, f"{key}: expected a list of mappings, got {type(seq).__name__}")
    out = []
    for k, item in enumerate(seq):
        inode = doc.child(node, k)
        if not isinstance(item, Mapping):
            doc.fail(inode, f"{key}[{k}]: expected a mapping with keys {list(required)}, got {item!r}")
        missing = [r for r in required if r not in item]
        if missing:
            doc.fail(inode, f"{key}[{k}]: expected keys {list(required)}, missing {missing}")
        out.append((item, inode))
    return out


def _vec3(doc, node, v, what, allow_null):
    if v is None and allow_null:
        return [np.nan] * 3
    ok = isinstance(v, list) and len(v) == 3 and all(_number(x) is not None for x in v)
    if not ok:
        doc.fail(node, f"{what}: expected [x, y, z] numbers in mm{' or null' if allow_null else ''}, got {v!r}")
    return [_number(x) for x in v]


def _groups(doc: _Doc):
    names, parents, tol = [], [], {}
    for item, node in _entries(doc, "groups", ("name",)):
        g = str(item["name"])
        if g in names:
            doc.fail(node, f"groups: expected unique group names, got {g!r} twice")
        names.append(g)
        parents.append(None if item.get("parent") is None else str(item["parent"]))
        if item.get("tolerance_mm") is not None:
            t = _number(item["tolerance_mm"])
            if t is None or not (t >= 0 and math.isfinite(t)):
                doc.fail(node, f"group {g!r}: tolerance_mm: expected a non-negative number, got {item['tolerance_mm']!r}")
            tol[g] = t
    for g, p, (_, node) in zip(names, parents, _entries(doc, "groups", ("name",))):
        if p is not None and p not in names:
            doc.fail(node, f"group {g!r}: parent: expected one of {names} or null, got {p!r}")
    return names, parents, tol


def _markers(doc: _Doc, group_names, allow_null):
    names, groups, pos, nodes = [], [], [], []
    for item, node in _entries(doc, "markers", ("name", "group", "position_mm")):
        n = str(item["name"])
        if n in names:
            doc.fail(node, f"markers: expected unique marker names, got {n!r} twice")
        g = str(item["group"])
        if g not in group_names:
            doc.fail(node, f"marker {n!r}: group: expected one of {group_names}, got {g!r}")
        names.append(n)
        groups.append(group_names.index(g))
        pos.append(_vec3(doc, doc.child(node, "position_mm") or node, item["position_mm"], f"marker {n!r}: position_mm", allow_null))
        nodes.append(node)
    return names, np.asarray(groups, dtype=np.int64), np.asarray(pos, dtype=np.float64).reshape(-1, 3), nodes


def _read_markerset_doc(doc: _Doc) -> MarkerSet:
    gnames, parents, _ = _groups(doc)
    names, mg, pos, _ = _markers(doc, gnames, allow_null=True)
    m = len(names)
    index = {n: i for i, n in enumerate(names)}
    mats = {k: np.full((m, m), np.nan) for k in ("mean", "std", "min", "max")}
    for k in mats:
        np.fill_diagonal(mats[k], 0.0)
    for item, node in _entries(doc, "pairs", ("a", "b", "mean", "std", "min", "max"), allow_empty=True):
        a, b = str(item["a"]), str(item["b"])
        for x in (a, b):
            if x not in index:
                doc.fail(node, f"pair ({a!r}, {b!r}): expected marker names of 'markers', got unknown {x!r}")
        i, j = index[a], index[b]
        for k in mats:
            v = _number(item[k])
            if v is None or not (math.isnan(v) or v >= 0):
                doc.fail(node, f"pair ({a!r}, {b!r}): {k}: expected a non-negative number in mm, got {item[k]!r}")
            mats[k][i, j] = mats[k][j, i] = v
    same = mg[:, None] == mg[None, :]
    fill = same & np.isnan(mats["mean"])
    if fill.any():
        d = np.linalg.norm(pos[:, None] - pos[None, :], axis=2)
        if np.any(fill & ~np.isfinite(d)):
            i, j = np.argwhere(fill & ~np.isfinite(d))[0]
            doc.fail(doc.child(doc.node, "pairs") or doc.node,
                     f"pairs: expected the within-group pair ({names[i]!r}, {names[j]!r}) "
                     "(their positions are null), got none")
        for k in ("mean", "min", "max"):
            mats[k][fill] = d[fill]
        mats["std"][fill] = 0.0
    g = len(gnames)
    jp, jc, js = np.full((g, 3), np.nan), np.full((g, 3), np.nan), np.full(g, np.nan)
    if doc.data.get("joints") is not None:
        for item, node in _entries(doc, "joints", ("group", "in_parent_mm", "in_group_mm", "spread_mm")):
            name = str(item["group"])
            if name not in gnames:
                doc.fail(node, f"joint: group: expected one of {gnames}, got {name!r}")
            gi = gnames.index(name)
            jp[gi] = _vec3(doc, doc.child(node, "in_parent_mm") or node, item["in_parent_mm"],
                           f"joint of {name!r}: in_parent_mm", False)
            jc[gi] = _vec3(doc, doc.child(node, "in_group_mm") or node, item["in_group_mm"],
                           f"joint of {name!r}: in_group_mm", False)
            v = _number(item["spread_mm"])
            if v is None or not (v >= 0 and math.isfinite(v)):
                doc.fail(node, f"joint of {name!r}: spread_mm: expected a non-negative number in mm, "
                               f"got {item['spread_mm']!r}")
            js[gi] = v
    try:
        return MarkerSet(tuple(names), tuple(gnames), tuple(parents), mg, pos,
                         mats["mean"], mats["std"], mats["min"], mats["max"], jp, jc, js)
    except MarkerSetError as exc:
        raise MarkerSetFileError(f"{doc.path}: {exc}") from None


def _read_layout_doc(doc: _Doc) -> MarkerSet:
    gnames, parents, tol = _groups(doc)
    names, mg, pos, nodes = _markers(doc, gnames, allow_null=False)
    for gi, g in enumerate(gnames):
        if not np.any(mg == gi):
            doc.fail(doc.child(doc.node, "groups"), f"group {g!r}: expected at least one marker, got none")
    try:
        return markerset_from_layout(names, gnames, parents, mg, pos, [tol.get(g, np.nan) for g in gnames])
    except MarkerSetError as exc:
        raise MarkerSetFileError(f"{doc.path}: {exc}") from None


def markerset_from_layout(names, group_names, group_parents, marker_group, positions,
                          group_tolerance_mm) -> MarkerSet:
    """The labeler's marker set of a layout: the one rule, for layout files and ``layoutopt`` alike.

    Each group's distance spread is its tolerance over
    :data:`labeler.markerset.DEFAULT_TOLERANCE_SCALE` (so the labeler's
    default tolerance is the layout's), or 1 mm when the group gives none.

    Parameters
    ----------
    names : (M,) sequence of str
    group_names : (G,) sequence of str
    group_parents : (G,) sequence of str or None
    marker_group : (M,) int
        Index into ``group_names`` of each marker.
    positions : (M, 3) float, mm
        Marker centres in their group's frame.
    group_tolerance_mm : (G,) float, mm
        NaN where the layout gives no tolerance.

    Raises
    ------
    labeler.markerset.MarkerSetError
        Inconsistent input (see :func:`labeler.markerset.markerset_from_positions`).
    """
    mg = np.asarray(marker_group)
    groups = {g: [names[i] for i in np.flatnonzero(mg == gi)] for gi, g in enumerate(group_names)}
    spread = {g: float(t) / DEFAULT_TOLERANCE_SCALE if math.isfinite(t) else 1.0
              for g, t in zip(group_names, np.asarray(group_tolerance_mm, dtype=float))}
    return markerset_from_positions(names, groups, positions, parents=dict(zip(group_names, group_parents)),
                                    spread_mm=spread)


def read_markerset(path) -> MarkerSet:
    """Read a marker-set file or a layout file (by its ``schema``) as a MarkerSet.

    Parameters
    ----------
    path : str or Path
        YAML with ``schema: asymmark-markerset/1`` or ``asymmark-layout/1``.

    Returns
    -------
    MarkerSet

    Raises
    ------
    MarkerSetFileError
        Missing file, bad YAML, unknown schema, missing or malformed entries
        (the message names the line).
    """
    path = Path(path)
    if path.is_dir():
        raise MarkerSetFileError(f"{path}: expected a marker-set or layout file, got a directory")
    if not path.is_file():
        raise MarkerSetFileError(f"{path}: no such file")
    doc = _Doc(path)
    if not isinstance(doc.data, Mapping):
        doc.fail(doc.node, f"expected a mapping with a 'schema' key, got {type(doc.data).__name__}")
    schema = doc.data.get("schema")
    markers = doc.data.get("markers")
    if isinstance(markers, list) and len(markers) > MAX_MARKERS:
        doc.fail(doc.child(doc.node, "markers") or doc.node,
                 f"markers: expected at most {MAX_MARKERS} markers (the labeler's distance tables must fit "
                 f"in memory), got {len(markers)}")
    if schema == MARKERSET_SCHEMA:
        return _read_markerset_doc(doc)
    if schema == LAYOUT_SCHEMA:
        return _read_layout_doc(doc)
    doc.fail(doc.child(doc.node, "schema") or doc.node,
             f"schema: expected {MARKERSET_SCHEMA!r} or {LAYOUT_SCHEMA!r}, got {schema!r}")
