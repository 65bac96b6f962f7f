"""Layouts and their versioned YAML file, ``asymmark-layout/1``.

A :class:`Layout` is the product of a design: which marker goes on which
rigid group, where (in the group's frame, mm), where that is on the body's
skin (face, barycentric coordinates, point and normal in the world rest pose),
the marker diameter, and a description a suit maker can follow; plus what is
needed to reproduce and judge it (the body model and its scale, the groups,
the settings and seed, the margins, the software version).

:func:`write_layout` and :func:`read_layout` store it as YAML. Every float is
written with Python's shortest round-trip ``repr``, so reading a written file
gives back the same layout exactly, bit for bit. A bad file is refused with a
:class:`LayoutFileError` naming the file, the line and the field::

    layout.yaml line 12: markers[3].group: unknown group 'thigh_x'
    (expected one of head, thorax, ...)

The full schema, with units and frames, is in ``docs/layout-format.md``.

Marker names
------------
:func:`marker_names_for_groups` gives the default names: a side letter
(``L``/``R``, the subject's left/right, only for ``*_l``/``*_r`` groups), a
short segment code and a 1-based number within the group, e.g. ``HEAD1``,
``TRX2``, ``PEL3``, ``LUPA1``, ``RFRA2``, ``LTHI1``, ``RSHN4``.

Marker centre and skin
----------------------
``positions`` are marker *centres*. The skin point under a marker is
``surface_point`` (world rest pose, mm) with outward unit normal
``surface_normal``; the centre sits ``surface_offset_mm`` along the normal::

    centre_world = surface_point + surface_offset_mm * surface_normal
    centre_world = R_g @ position + t_g      (rest transform of the group)

``surface_offset_mm`` is 0 when positions are skin points, and typically the
marker radius plus its base when they are centres.
"""
from __future__ import annotations

import datetime as _dt
import logging
import math
import re
import struct
import types
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from body_models.commandline import software_version
from body_models.files import write_text_atomic
from body_models.mesh import load_default_body
from body_models.meshqueries import body_mesh, closest_points
from body_models.yamlfiles import Flow, YamlReader, dump_yaml, line_of, load_yaml
from labeler.markerset_file import LAYOUT_SCHEMA
from layoutopt.describe import describe_layout_markers
from layoutopt.errors import LayoutoptError

__all__ = [
    "SCHEMA",
    "BodyInfo",
    "build_layout",
    "Layout",
    "LayoutError",
    "LayoutFileError",
    "layout_body",
    "layout_from_yaml",
    "layout_to_yaml",
    "marker_names_for_groups",
    "now_utc_iso",
    "read_layout",
    "software_version",
    "validate_layout_on_body",
    "write_layout",
]

_log = logging.getLogger(__name__)

SCHEMA = LAYOUT_SCHEMA
"""The schema tag written as the file's top-level ``schema`` field (its home: ``labeler.markerset_file``)."""

_SEGMENT_CODES = {
    "head": "HEAD",
    "thorax": "TRX",
    "pelvis": "PEL",
    "upperarm": "UPA",
    "forearm": "FRA",
    "thigh": "THI",
    "shank": "SHN",
    "foot": "FOOT",
    "hand": "HAND",
}
_SURFACE_NORMAL_TOL = 1e-3
_BARYCENTRIC_TOL = 1e-6


class LayoutError(LayoutoptError):
    """A layout, or the arguments building one, are inconsistent."""


class LayoutFileError(LayoutError):
    """A layout file is malformed; the message names the file, line and field."""


def _fail(what: str, expected: str, got) -> None:
    raise LayoutError(f"{what}: expected {expected}, got {got}")


def marker_names_for_groups(group_names: Sequence[str], marker_group) -> tuple[str, ...]:
    """Default short marker names: side letter, segment code, number in the group.

    Parameters
    ----------
    group_names : (G,) str
        Group names; ``*_l`` / ``*_r`` are the subject's left / right.
    marker_group : (M,) int
        Group index of each marker. Markers are numbered from 1 within their
        group, in the order they appear.

    Returns
    -------
    names : (M,) tuple of str

    Examples
    --------
    >>> marker_names_for_groups(["head", "thigh_l", "shank_r"], [0, 1, 1, 2, 0])
    ('HEAD1', 'LTHI1', 'LTHI2', 'RSHN1', 'HEAD2')
    >>> marker_names_for_groups(["upperarm_l", "my_group"], [0, 1])
    ('LUPA1', 'MY_GROUP1')
    """
    group_names = [str(g) for g in group_names]
    prefixes = []
    for g in group_names:
        base, side = g, ""
        m = re.fullmatch(r"(.+)_([lr])", g)
        if m:
            base, side = m.group(1), m.group(2).upper()
        prefixes.append(side + _SEGMENT_CODES.get(base, base.upper()))
    counts = [0] * len(group_names)
    names = []
    for gi in np.asarray(marker_group, dtype=np.int64).tolist():
        if not 0 <= gi < len(group_names):
            _fail("marker_group", f"group indices in 0..{len(group_names) - 1}", gi)
        counts[gi] += 1
        names.append(f"{prefixes[gi]}{counts[gi]}")
    return tuple(names)


def _readonly(a, dtype, shape, what: str) -> np.ndarray:
    try:
        arr = np.array(a, dtype=dtype, copy=True)
    except (TypeError, ValueError) as exc:
        raise LayoutError(f"{what}: expected {dtype.__name__} values of shape {shape}, got {exc}") from None
    want = tuple(shape)
    if arr.shape != want:
        _fail(what, f"shape {want}", f"shape {arr.shape}")
    arr.flags.writeable = False
    return arr


def _is_scalar(v) -> bool:
    return v is None or isinstance(v, (bool, int, float, str))


def _float_key(v):
    """A key that compares floats bit for bit (NaN equal to NaN)."""
    if isinstance(v, float):
        return ("f", b"nan" if math.isnan(v) else struct.pack("<d", v))
    return (type(v).__name__, v)


def _arrays_identical(a: np.ndarray, b: np.ndarray) -> bool:
    if a.shape != b.shape or a.dtype != b.dtype:
        return False
    if a.dtype.kind == "f":
        na, nb = np.isnan(a), np.isnan(b)
        return bool(np.array_equal(na, nb)) and a[~na].tobytes() == b[~nb].tobytes()
    return a.tobytes() == b.tobytes()


@dataclass(frozen=True, eq=False)
class BodyInfo:
    """The body model a layout was designed on.

    Attributes
    ----------
    name : str
        ``'default'`` for the embedded MakeHuman body, else a user's name for it
        (e.g. the mesh file's name).
    source : str
        Where it came from (a path or a description); informative.
    height_mm : float, mm
        Standing height of the body the layout was designed on.
    scale : mapping of str to float
        Scale factors applied to the source body (e.g. ``{'height': 1.0}``, or
        per-segment length/girth factors); unitless.
    """

    name: str
    source: str
    height_mm: float
    scale: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            _fail("BodyInfo.name", "a non-empty string", repr(self.name))
        if not isinstance(self.source, str):
            _fail("BodyInfo.source", "a string", repr(self.source))
        h = self.height_mm
        if isinstance(h, bool) or not isinstance(h, (int, float, np.floating, np.integer)) or not (
            math.isfinite(float(h)) and float(h) > 0
        ):
            _fail("BodyInfo.height_mm", "a positive finite number (mm)", repr(h))
        object.__setattr__(self, "height_mm", float(h))
        object.__setattr__(self, "name", str(self.name))
        object.__setattr__(self, "source", str(self.source))
        scale = {}
        for k, v in dict(self.scale).items():
            if not isinstance(k, str):
                _fail("BodyInfo.scale", "string keys", repr(k))
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
                _fail(f"BodyInfo.scale[{k!r}]", "a number", repr(v))
            scale[str(k)] = float(v)
        object.__setattr__(self, "scale", types.MappingProxyType(scale))

    def __eq__(self, other):
        if not isinstance(other, BodyInfo):
            return NotImplemented
        return (
            self.name == other.name
            and self.source == other.source
            and _float_key(self.height_mm) == _float_key(other.height_mm)
            and list(self.scale) == list(other.scale)
            and all(_float_key(self.scale[k]) == _float_key(other.scale[k]) for k in self.scale)
        )

    __hash__ = None


@dataclass(frozen=True, eq=False)
class Layout:
    """A marker layout: markers on rigid groups, on the skin, with provenance.

    Attributes
    ----------
    names : (M,) tuple of str
        Unique marker names (see :func:`marker_names_for_groups`).
    group_names : (G,) tuple of str
        The rigid groups, e.g. the 11 of the default body.
    group_parents : (G,) tuple of str or None
        Parent group name of each group (informative for the labeler), or None.
    marker_group : (M,) int64
        Group index of each marker; every group has at least one marker.
    positions : (M, 3) float64, mm
        Marker centres in their group's frame (finite).
    body : BodyInfo
        The body model and its scale.
    surface_face : (M,) int64
        Mesh face under each marker, -1 when unknown. Default all -1.
    surface_barycentric : (M, 3) float64
        Barycentric coordinates in that face (sum 1); NaN when unknown.
    surface_point : (M, 3) float64, mm
        The skin point under the marker, world rest pose; NaN when unknown.
    surface_normal : (M, 3) float64
        Outward unit skin normal there, world rest pose; NaN when unknown.
    surface_offset_mm : (M,) float64, mm
        Distance from the skin point to the marker centre along the normal;
        NaN when unknown.
    marker_diameter_mm : (M,) float64, mm
        Marker sphere diameter. Default 14 mm.
    descriptions : (M,) tuple of str
        Where to put each marker, in words (see :mod:`layoutopt.describe`).
    group_tolerance_mm : (G,) float64, mm
        Distance tolerance of each group for the labeler (its expected
        distance spread times ``labeler.markerset.DEFAULT_TOLERANCE_SCALE``);
        NaN when not given (the labeler's default). Default all NaN.
    neighbour_pairs : tuple of (str, str)
        Pairs of groups whose markers keep ``min_spacing_mm`` in the rest pose
        (the design's cross-group spacing constraint); each pair sorted by
        group index. Default none.
    settings : mapping of str to scalar
        Design settings (``min_spacing_mm``, ``seed``, ``algorithm``, ...):
        values are None, bool, int, float or str.
    margins : mapping of str to float, mm
        Margins of the design (``congruence_margin_mm``, ...).
    software_version : str
        ``asymmark`` version that made it; default the installed one.
    created : str or None
        ISO 8601 UTC time of creation, or None.
    schema : str
        Always :data:`SCHEMA`.

    Equality compares every field exactly (floats bit for bit, NaN equal to NaN).

    Examples
    --------
    >>> lay = Layout(names=("HEAD1", "HEAD2", "HEAD3"), group_names=("head",),
    ...              group_parents=(None,), marker_group=[0, 0, 0],
    ...              positions=[[0, 90, 100], [60, 40, 120], [-50, -20, 150]],
    ...              body=BodyInfo("default", "embedded MakeHuman", 1666.0))
    >>> lay.n_markers, lay.group_members("head").tolist()
    (3, [0, 1, 2])
    >>> layout_from_yaml(layout_to_yaml(lay)) == lay
    True
    """

    names: Sequence[str]
    group_names: Sequence[str]
    group_parents: Sequence[str | None]
    marker_group: Any
    positions: Any
    body: BodyInfo
    surface_face: Any = None
    surface_barycentric: Any = None
    surface_point: Any = None
    surface_normal: Any = None
    surface_offset_mm: Any = None
    marker_diameter_mm: Any = None
    descriptions: Sequence[str] | None = None
    group_tolerance_mm: Any = None
    neighbour_pairs: Sequence[tuple[str, str]] = ()
    settings: Mapping[str, Any] = field(default_factory=dict)
    margins: Mapping[str, float] = field(default_factory=dict)
    software_version: str | None = None
    created: str | None = None
    schema: str = SCHEMA

    def __post_init__(self):
        for key, value in _check_layout(self).items():
            object.__setattr__(self, key, value)

    @property
    def n_markers(self) -> int:
        """Number of markers M."""
        return len(self.names)

    @property
    def n_groups(self) -> int:
        """Number of groups G."""
        return len(self.group_names)

    @property
    def has_surface(self) -> np.ndarray:
        """(M,) bool: the marker has a surface record (``surface_face >= 0``)."""
        return self.surface_face >= 0

    def group_index(self, group: str) -> int:
        """Index of a group by name."""
        try:
            return self.group_names.index(group)
        except ValueError:
            raise LayoutError(f"group: expected one of {list(self.group_names)}, got {group!r}") from None

    def group_members(self, group: str | int) -> np.ndarray:
        """(n,) int64 indices of the markers of a group (by name or index)."""
        gi = self.group_index(group) if isinstance(group, str) else int(group)
        return np.flatnonzero(self.marker_group == gi)

    def group_counts(self) -> np.ndarray:
        """(G,) int64 number of markers per group."""
        return np.bincount(self.marker_group, minlength=self.n_groups).astype(np.int64)

    def surface_centres_world(self) -> np.ndarray:
        """(M, 3) float64, mm: rest-pose world centres from the surface record.

        ``surface_point + surface_offset_mm * surface_normal``; NaN rows for
        markers without a surface record.
        """
        return self.surface_point + self.surface_offset_mm[:, None] * self.surface_normal

    def __eq__(self, other):
        if not isinstance(other, Layout):
            return NotImplemented
        for name in ("names", "group_names", "group_parents", "descriptions", "neighbour_pairs",
                     "software_version", "created", "schema", "body"):
            if getattr(self, name) != getattr(other, name):
                return False
        for name in ("marker_group", "positions", "surface_face", "surface_barycentric", "surface_point",
                     "surface_normal", "surface_offset_mm", "marker_diameter_mm", "group_tolerance_mm"):
            if not _arrays_identical(getattr(self, name), getattr(other, name)):
                return False
        for name in ("settings", "margins"):
            a, b = getattr(self, name), getattr(other, name)
            if list(a) != list(b) or any(_float_key(a[k]) != _float_key(b[k]) for k in a):
                return False
        return True

    __hash__ = None


def _check_layout(lay: Layout) -> dict:
    """Coerce and validate every field of a layout; return the coerced fields."""
    names = tuple(lay.names) if not isinstance(lay.names, str) else (lay.names,)
    for i, n in enumerate(names):
        if not isinstance(n, str) or not n:
            _fail(f"Layout.names[{i}]", "a non-empty string", repr(n))
    names = tuple(str(n) for n in names)  # plain str (numpy strings do not dump as YAML)
    m = len(names)
    if m == 0:
        _fail("Layout.names", "at least one marker", "none")
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        _fail("Layout.names", "unique marker names", f"duplicates {dup}")
    group_names = tuple(lay.group_names)
    for i, g in enumerate(group_names):
        if not isinstance(g, str) or not g:
            _fail(f"Layout.group_names[{i}]", "a non-empty string", repr(g))
    group_names = tuple(str(g) for g in group_names)
    n_groups = len(group_names)
    dup = sorted({g for g in group_names if group_names.count(g) > 1})
    if dup:
        _fail("Layout.group_names", "unique group names", f"duplicates {dup}")
    parents = tuple(None if p is None else (str(p) if isinstance(p, str) else p) for p in lay.group_parents)
    if len(parents) != n_groups:
        _fail("Layout.group_parents", f"{n_groups} entries (one per group)", len(parents))
    for gi, p in enumerate(parents):
        if p is not None and (p not in group_names or p == group_names[gi]):
            _fail(f"Layout.group_parents[{group_names[gi]!r}]", f"None or another group of {list(group_names)}",
                  repr(p))
    for gi in range(n_groups):
        cur, steps = gi, 0
        while parents[cur] is not None:
            cur = group_names.index(parents[cur])
            steps += 1
            if steps > n_groups:
                _fail("Layout.group_parents", "a tree (no cycles)", f"a cycle through {group_names[gi]!r}")
    mg_raw = np.asarray(lay.marker_group)
    if mg_raw.shape != (m,) or mg_raw.dtype.kind not in "iu":
        _fail("Layout.marker_group", f"shape ({m},) int", f"shape {mg_raw.shape} dtype {mg_raw.dtype}")
    mg = _readonly(mg_raw, np.int64, (m,), "Layout.marker_group")
    if mg.min() < 0 or mg.max() >= n_groups:
        _fail("Layout.marker_group", f"group indices in 0..{n_groups - 1}", int(mg[(mg < 0) | (mg >= n_groups)][0]))
    counts = np.bincount(mg, minlength=n_groups)
    for gi in np.flatnonzero(counts == 0):
        _fail(f"group {group_names[gi]!r}", "at least one marker", "none")
    positions = _readonly(lay.positions, np.float64, (m, 3), "Layout.positions")
    if not np.isfinite(positions).all():
        _fail("Layout.positions", "finite values (mm)", f"non-finite in row {int(np.flatnonzero(~np.isfinite(positions).all(1))[0])}")
    if not isinstance(lay.body, BodyInfo):
        _fail("Layout.body", "a BodyInfo", type(lay.body).__name__)

    def opt(value, dtype, shape, fill, what):
        return _readonly(np.full(shape, fill, dtype) if value is None else value, dtype, shape, what)

    face_raw = lay.surface_face
    if face_raw is not None and np.asarray(face_raw).dtype.kind not in "iu":
        _fail("Layout.surface_face", f"shape ({m},) int", f"dtype {np.asarray(face_raw).dtype}")
    face = opt(face_raw, np.int64, (m,), -1, "Layout.surface_face")
    bary = opt(lay.surface_barycentric, np.float64, (m, 3), np.nan, "Layout.surface_barycentric")
    point = opt(lay.surface_point, np.float64, (m, 3), np.nan, "Layout.surface_point")
    normal = opt(lay.surface_normal, np.float64, (m, 3), np.nan, "Layout.surface_normal")
    offset = opt(lay.surface_offset_mm, np.float64, (m,), np.nan, "Layout.surface_offset_mm")
    for i in range(m):
        if face[i] < -1:
            _fail(f"Layout.surface_face[{i}]", "a face index >= 0, or -1 for unknown", int(face[i]))
        if face[i] == -1:
            continue
        b = bary[i]
        if not (np.isfinite(b).all() and abs(b.sum() - 1.0) <= _BARYCENTRIC_TOL and (b >= -_BARYCENTRIC_TOL).all()):
            _fail(f"Layout.surface_barycentric[{i}]", "3 numbers >= 0 summing to 1", b.tolist())
        if not np.isfinite(point[i]).all():
            _fail(f"Layout.surface_point[{i}]", "3 finite numbers (mm)", point[i].tolist())
        nrm = normal[i]
        if not (np.isfinite(nrm).all() and abs(np.linalg.norm(nrm) - 1.0) <= _SURFACE_NORMAL_TOL):
            _fail(f"Layout.surface_normal[{i}]", "a unit vector", nrm.tolist())
        if not (math.isfinite(offset[i]) and offset[i] >= 0):
            _fail(f"Layout.surface_offset_mm[{i}]", "a finite number >= 0 (mm)", float(offset[i]))
    diameter = opt(lay.marker_diameter_mm, np.float64, (m,), 14.0, "Layout.marker_diameter_mm")
    if not (np.isfinite(diameter) & (diameter > 0)).all():
        _fail("Layout.marker_diameter_mm", "positive finite values (mm)", diameter.tolist())
    tolerance = opt(lay.group_tolerance_mm, np.float64, (n_groups,), np.nan, "Layout.group_tolerance_mm")
    if np.any(tolerance[np.isfinite(tolerance)] < 0) or np.isinf(tolerance).any():
        _fail("Layout.group_tolerance_mm", "finite values >= 0 (mm) or NaN", tolerance.tolist())
    pairs = []
    for k, pair in enumerate(lay.neighbour_pairs):
        pair = tuple(pair)
        if len(pair) != 2 or not all(p in group_names for p in pair) or pair[0] == pair[1]:
            _fail(f"Layout.neighbour_pairs[{k}]", f"two different groups of {list(group_names)}", repr(pair))
        a, b = sorted((str(p) for p in pair), key=group_names.index)
        if (a, b) not in pairs:
            pairs.append((a, b))
    descriptions = ("",) * m if lay.descriptions is None else tuple(lay.descriptions)
    if len(descriptions) != m or not all(isinstance(d, str) for d in descriptions):
        _fail("Layout.descriptions", f"{m} strings", repr(descriptions)[:80])
    descriptions = tuple(str(d) for d in descriptions)
    settings = {}
    for k, v in dict(lay.settings).items():
        if not isinstance(k, str):
            _fail("Layout.settings", "string keys", repr(k))
        if isinstance(v, (np.floating, np.integer, np.bool_)):
            v = v.item()
        if not _is_scalar(v):
            _fail(f"Layout.settings[{k!r}]", "None, a bool, a number or a string", type(v).__name__)
        settings[str(k)] = str(v) if isinstance(v, str) else v
    margins = {}
    for k, v in dict(lay.margins).items():
        if not isinstance(k, str):
            _fail("Layout.margins", "string keys", repr(k))
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
            _fail(f"Layout.margins[{k!r}]", "a number (mm)", repr(v))
        margins[str(k)] = float(v)
    version = software_version() if lay.software_version is None else lay.software_version
    if not isinstance(version, str):
        _fail("Layout.software_version", "a string", repr(version))
    if lay.created is not None and not isinstance(lay.created, str):
        _fail("Layout.created", "an ISO 8601 string or None", repr(lay.created))
    created = None if lay.created is None else str(lay.created)
    version = str(version)
    if lay.schema != SCHEMA:
        _fail("Layout.schema", repr(SCHEMA), repr(lay.schema))
    return dict(
        names=names, group_names=group_names, group_parents=parents, marker_group=mg, positions=positions,
        surface_face=face, surface_barycentric=bary, surface_point=point, surface_normal=normal,
        surface_offset_mm=offset, marker_diameter_mm=diameter, descriptions=descriptions,
        group_tolerance_mm=tolerance, neighbour_pairs=tuple(pairs), settings=types.MappingProxyType(settings), margins=types.MappingProxyType(margins),
        software_version=version, created=created,
    )


def now_utc_iso() -> str:
    """The current UTC time as ``YYYY-MM-DDTHH:MM:SSZ`` (for ``Layout.created``)."""
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def _group_parents_from_skeleton(skeleton, group_names) -> tuple:
    """Nearest ancestor segment of each group that is itself a group, or None."""
    seg = [str(n) for n in skeleton.segment_names]
    parents = np.asarray(skeleton.segment_parents, dtype=np.int64)
    out = []
    for g in group_names:
        found = None
        if g in seg:
            s = int(parents[seg.index(g)])
            while s >= 0 and found is None:
                if seg[s] in group_names:
                    found = seg[s]
                s = int(parents[s])
        out.append(found)
    return tuple(out)


def build_layout(body, group_names: Sequence[str], marker_group, positions, *, surface=None,
                 names: Sequence[str] | None = None, group_parents: Sequence[str | None] | None = None,
                 marker_diameter_mm=14.0, group_tolerance_mm=None, neighbour_pairs=(),
                 settings: Mapping[str, Any] | None = None, margins: Mapping[str, float] | None = None,
                 body_name: str = "default", body_scale: Mapping[str, float] | None = None,
                 created: str | None = "now", surface_tol_mm: float = 1.0) -> Layout:
    """A layout on a body, with names, parents, descriptions and surface records filled in.

    Parameters
    ----------
    body : body_models.mesh.Body
        The body designed on (its skeleton gives rest frames, parents and bone
        lengths; ``source`` and ``height_mm`` are recorded).
    group_names : (G,) str
    marker_group : (M,) int
    positions : (M, 3) float, mm
        Marker centres in their group frames.
    surface : SurfaceProjection, optional
        ``face_index (M,)``, ``barycentric (M, 3)``, ``normal (M, 3)`` and
        ``points (M, 3)`` (world rest pose) of the skin under each marker, as
        :func:`layoutopt.surface.project_to_surface` returns. The offset of each
        centre along the normal is measured (``surface_offset_mm``); a centre
        farther than ``surface_tol_mm`` from that normal line is refused.
    names : (M,) str, optional
        Default :func:`marker_names_for_groups`.
    group_parents : (G,) str or None, optional
        Default: the nearest ancestor in the skeleton that is a group.
    marker_diameter_mm : float or (M,) float, mm
    group_tolerance_mm, neighbour_pairs, settings, margins
        As in :class:`Layout`.
    body_name : str
        ``'default'`` for the embedded body.
    body_scale : mapping, optional
        Scale factors of the body (keys ``height``, ``segment_scale.<segment>``,
        ``girth_scale.<segment>``).
    created : str or None
        ``'now'`` (default) records the current UTC time.

    Returns
    -------
    Layout
    """
    group_names = tuple(str(g) for g in group_names)
    mg = np.asarray(marker_group, dtype=np.int64)
    positions = np.asarray(positions, dtype=np.float64)
    m = len(mg)
    if positions.shape != (m, 3):
        _fail("positions", f"shape ({m}, 3)", positions.shape)
    if group_parents is None:
        group_parents = _group_parents_from_skeleton(body.skeleton, group_names)
    surface_fields = {}
    if surface is not None:
        seg = [str(n) for n in body.skeleton.segment_names]
        missing = [g for g in group_names if g not in seg]
        if missing:
            _fail("group_names", f"segments of the body {seg}", f"unknown {missing}")
        rest = np.asarray(body.skeleton.rest_transforms, dtype=np.float64)[[seg.index(g) for g in group_names]][mg]
        world = np.einsum("mij,mj->mi", rest[:, :3, :3], positions) + rest[:, :3, 3]
        point = np.asarray(surface.points, dtype=np.float64)
        normal = np.asarray(surface.normal, dtype=np.float64)
        if point.shape != (m, 3) or normal.shape != (m, 3):
            _fail("surface", f"points and normal of shape ({m}, 3)", f"{point.shape} and {normal.shape}")
        offset = np.einsum("mi,mi->m", world - point, normal)
        off_line = np.linalg.norm(world - point - offset[:, None] * normal, axis=1)
        if (off_line > surface_tol_mm).any() or (offset < -surface_tol_mm).any():
            i = int(np.argmax(np.maximum(off_line, -offset)))
            _fail(f"surface[{i}]", f"the marker centre on the skin normal, outside (within {surface_tol_mm:g} mm)",
                  f"{off_line[i]:.2f} mm off the normal line at offset {offset[i]:.2f} mm")
        surface_fields = dict(surface_face=np.asarray(surface.face_index, dtype=np.int64),
                              surface_barycentric=surface.barycentric, surface_point=point, surface_normal=normal,
                              surface_offset_mm=np.maximum(offset, 0.0))
    scale = {"height": 1.0} if body_scale is None else dict(body_scale)
    return Layout(
        names=marker_names_for_groups(group_names, mg) if names is None else tuple(names),
        group_names=group_names, group_parents=tuple(group_parents), marker_group=mg, positions=positions,
        body=BodyInfo(body_name, str(getattr(body, "source", "")), float(body.height_mm), scale),
        marker_diameter_mm=np.broadcast_to(np.asarray(marker_diameter_mm, dtype=np.float64), (m,)),
        descriptions=describe_layout_markers(group_names, mg, positions, skeleton=body.skeleton),
        group_tolerance_mm=group_tolerance_mm, neighbour_pairs=tuple(neighbour_pairs),
        settings={} if settings is None else settings, margins={} if margins is None else margins,
        created=now_utc_iso() if created == "now" else created, **surface_fields,
    )


# --------------------------------------------------------------------------- writing


def _vec(a) -> Flow:
    return Flow(float(x) for x in a)


def layout_to_yaml(layout: Layout) -> str:
    """The YAML text of a layout (schema ``asymmark-layout/1``).

    Floats are written with their shortest round-trip representation, so
    :func:`layout_from_yaml` gives back an identical layout.
    """
    if not isinstance(layout, Layout):
        _fail("layout", "a Layout", type(layout).__name__)
    counts = layout.group_counts()
    groups = []
    for gi, g in enumerate(layout.group_names):
        entry = {"name": g}
        if layout.group_parents[gi] is not None:
            entry["parent"] = layout.group_parents[gi]
        entry["n_markers"] = int(counts[gi])
        if math.isfinite(layout.group_tolerance_mm[gi]):
            entry["tolerance_mm"] = float(layout.group_tolerance_mm[gi])
        groups.append(entry)
    markers = []
    for i, name in enumerate(layout.names):
        entry = {
            "name": name,
            "group": layout.group_names[layout.marker_group[i]],
            "position_mm": _vec(layout.positions[i]),
            "marker_diameter_mm": float(layout.marker_diameter_mm[i]),
        }
        if layout.surface_face[i] >= 0:
            entry["surface"] = {
                "face": int(layout.surface_face[i]),
                "barycentric": _vec(layout.surface_barycentric[i]),
                "point_mm": _vec(layout.surface_point[i]),
                "normal": _vec(layout.surface_normal[i]),
                "offset_mm": float(layout.surface_offset_mm[i]),
            }
        entry["description"] = layout.descriptions[i]
        markers.append(entry)
    doc = {
        "schema": SCHEMA,
        "software_version": layout.software_version,
        "created": layout.created,
        "body": {
            "name": layout.body.name,
            "source": layout.body.source,
            "height_mm": layout.body.height_mm,
            "scale": dict(layout.body.scale),
        },
        "groups": groups,
        "neighbour_pairs": [Flow(p) for p in layout.neighbour_pairs],
        "settings": dict(layout.settings),
        "margins": dict(layout.margins),
        "markers": markers,
    }
    header = (
        f"# asymmark marker layout ({SCHEMA}): {layout.n_markers} markers on {layout.n_groups} groups.\n"
        "# Units mm; position_mm in the group frame; surface in the world rest pose. See docs/layout-format.md.\n"
    )
    return dump_yaml(doc, header=header)


def write_layout(path, layout: Layout) -> Path:
    """Write a layout to a YAML file; returns the path.

    The file is written to a temporary name beside it, checked and renamed
    (:func:`body_models.files.write_text_atomic`), so an interrupted write
    never leaves a half file, and a failed one raises
    :class:`body_models.files.FileWriteError`.
    """
    path = Path(path)
    text = layout_to_yaml(layout)
    write_text_atomic(path, text, option="layout")
    _log.info("wrote layout %s (%d markers)", path, layout.n_markers)
    return path


# --------------------------------------------------------------------------- reading

_TOP_REQUIRED = ("schema", "body", "groups", "markers")
_TOP_OPTIONAL = ("software_version", "created", "neighbour_pairs", "settings", "margins")


def layout_from_yaml(text: str, *, source: str = "<string>", body=None, tol_mm: float = 2.0) -> Layout:
    """Read a layout from YAML text.

    Parameters
    ----------
    text : str
        The YAML document.
    source : str
        Name used in error messages (a file name).
    body : body_models.mesh.Body, optional
        When given, every marker is checked to lie on this body's surface
        (:func:`validate_layout_on_body`) and the error names the marker's line.
    tol_mm : float, mm
        Tolerance of that check.

    Raises
    ------
    LayoutFileError
        On a YAML syntax error, a missing or unknown field, a wrong type, an
        unknown group, or a marker off the body; the message names the line.
    """
    reader = YamlReader(source, LayoutFileError)
    root = load_yaml(text, source=source, error=LayoutFileError)
    if root is None:
        raise LayoutFileError(f"{source} line 1: expected a layout ({SCHEMA}), got an empty document")
    top = reader.mapping(root, "", _TOP_REQUIRED, _TOP_OPTIONAL)
    schema = reader.string(top["schema"], "schema")
    if schema != SCHEMA:
        reader.fail(top["schema"], "schema", f"unsupported schema {schema!r} (expected {SCHEMA!r})")
    version = "unknown"  # not recorded in the file: do not claim this version
    if "software_version" in top:
        version = reader.string(top["software_version"], "software_version", allow_empty=True)
    created = _read_created(reader, top["created"]) if "created" in top else None
    body_info = _read_body_info(reader, top["body"])
    groups = _read_groups(reader, top["groups"])
    neighbours = _read_neighbour_pairs(reader, top.get("neighbour_pairs"), groups.names)
    settings = _read_settings(reader, top.get("settings"))
    margins = {}
    if not reader.is_null(top.get("margins"), "margins"):
        for k, vnode in reader.mapping_any(top["margins"], "margins").items():
            margins[k] = reader.number(vnode, f"margins.{k}", "a number (mm)")
    marker_nodes = reader.sequence(top["markers"], "markers", "markers {name, group, position_mm, ...}")
    if not marker_nodes:
        reader.fail(top["markers"], "markers", "expected at least one marker, got an empty list")
    markers, name_lines = [], {}
    for i, mnode in enumerate(marker_nodes):
        markers.append(_read_marker(reader, mnode, f"markers[{i}]", groups.names, name_lines))
    mgroup = [m["group"] for m in markers]
    _check_group_counts(reader, groups, mgroup)

    def column(key, dtype):
        return np.asarray([m[key] for m in markers], dtype=dtype)

    try:
        layout = Layout(
            names=tuple(m["name"] for m in markers), group_names=tuple(groups.names),
            group_parents=tuple(groups.parents), marker_group=column("group", np.int64),
            positions=column("position", np.float64), body=body_info, surface_face=column("face", np.int64),
            surface_barycentric=column("barycentric", np.float64), surface_point=column("point", np.float64),
            surface_normal=column("normal", np.float64), surface_offset_mm=column("offset", np.float64),
            marker_diameter_mm=column("diameter", np.float64), descriptions=tuple(m["description"] for m in markers),
            group_tolerance_mm=np.asarray(groups.tolerances, dtype=np.float64), neighbour_pairs=tuple(neighbours),
            settings=settings, margins=margins, software_version=version, created=created,
        )
    except LayoutFileError:
        raise
    except LayoutError as exc:  # consistency across fields (e.g. a parent cycle)
        raise LayoutFileError(f"{source} line {line_of(root)}: {exc}") from None
    if body is not None:
        problems = _surface_problems(layout, body, tol_mm)
        if problems:
            i, message = problems[0]
            more = f" ({len(problems) - 1} more markers off the surface)" if len(problems) > 1 else ""
            raise LayoutFileError(f"{source} line {line_of(marker_nodes[i])}: markers[{i}] ({layout.names[i]}): "
                                  f"{message}{more}")
    return layout


def _read_created(reader: YamlReader, node) -> str | None:
    v = reader.value(node, "created")
    if isinstance(v, _dt.datetime):
        return v.isoformat()
    if v is None or isinstance(v, str):
        return v
    reader.fail(node, "created", f"expected an ISO 8601 time string, got {reader.kind(node)}")


def _read_body_info(reader: YamlReader, node) -> BodyInfo:
    b = reader.mapping(node, "body", ("name", "height_mm"), ("source", "scale"))
    scale = {}
    if "scale" in b:
        for k, vnode in reader.mapping_any(b["scale"], "body.scale").items():
            scale[k] = reader.number(vnode, f"body.scale.{k}")
    height = reader.number(b["height_mm"], "body.height_mm", "a positive number (mm)")
    if not (math.isfinite(height) and height > 0):
        reader.fail(b["height_mm"], "body.height_mm", f"expected a positive number (mm), got {height!r}")
    return BodyInfo(
        name=reader.string(b["name"], "body.name"),
        source=reader.string(b["source"], "body.source", allow_empty=True) if "source" in b else "",
        height_mm=height,
        scale=scale,
    )


@dataclass(frozen=True)
class _FileGroups:
    names: list
    parents: list
    tolerances: list
    nodes: list
    count_nodes: list


def _read_groups(reader: YamlReader, node) -> _FileGroups:
    group_nodes = reader.sequence(node, "groups", "groups {name, parent?}")
    if not group_nodes:
        reader.fail(node, "groups", "expected at least one group, got an empty list")
    names, parent_nodes, count_nodes, tolerances = [], [], [], []
    for gi, gnode in enumerate(group_nodes):
        path = f"groups[{gi}]"
        g = reader.mapping(gnode, path, ("name",), ("parent", "n_markers", "tolerance_mm"))
        name = reader.string(g["name"], f"{path}.name")
        if name in names:
            reader.fail(g["name"], f"{path}.name", f"duplicate group {name!r}")
        names.append(name)
        parent_nodes.append(g.get("parent"))
        tol = np.nan
        if "tolerance_mm" in g:
            tol = reader.number(g["tolerance_mm"], f"{path}.tolerance_mm", "a number >= 0 (mm)")
            if not (math.isfinite(tol) and tol >= 0):
                reader.fail(g["tolerance_mm"], f"{path}.tolerance_mm", f"expected a number >= 0 (mm), got {tol!r}")
        tolerances.append(tol)
        count_nodes.append(g.get("n_markers"))
    parents = []
    for gi, pnode in enumerate(parent_nodes):
        path = f"groups[{gi}].parent"
        if reader.is_null(pnode, path):
            parents.append(None)
            continue
        p = reader.string(pnode, path)
        if p not in names or p == names[gi]:
            reader.fail(pnode, path, f"unknown parent group {p!r} (expected another of {', '.join(names)})")
        parents.append(p)
    return _FileGroups(names, parents, tolerances, group_nodes, count_nodes)


def _read_neighbour_pairs(reader: YamlReader, node, group_names) -> list[tuple[str, str]]:
    if reader.is_null(node, "neighbour_pairs"):
        return []
    pairs = []
    for k, pnode in enumerate(reader.sequence(node, "neighbour_pairs", "group pairs [a, b]")):
        path = f"neighbour_pairs[{k}]"
        items = reader.sequence(pnode, path, "2 group names")
        if len(items) != 2:
            reader.fail(pnode, path, f"expected 2 group names [a, b], got {len(items)} items")
        pair = tuple(reader.string(item, f"{path}[{j}]") for j, item in enumerate(items))
        for j, name in enumerate(pair):
            if name not in group_names:
                reader.fail(items[j], f"{path}[{j}]",
                            f"unknown group {name!r} (expected one of {', '.join(group_names)})")
        if pair[0] == pair[1]:
            reader.fail(pnode, path, f"expected two different groups, got {pair[0]!r} twice")
        pairs.append(pair)
    return pairs


def _read_settings(reader: YamlReader, node) -> dict:
    settings = {}
    if reader.is_null(node, "settings"):
        return settings
    for k, vnode in reader.mapping_any(node, "settings").items():
        v = reader.value(vnode, f"settings.{k}")
        if not _is_scalar(v):
            reader.fail(vnode, f"settings.{k}", f"expected a number, string, bool or null, got {reader.kind(vnode)}")
        settings[k] = v
    return settings


def _read_marker(reader: YamlReader, node, path: str, group_names, name_lines: dict) -> dict:
    """One entry of ``markers``: its fields, the group as an index, NaN/-1 where no surface."""
    mk = reader.mapping(node, path, ("name", "group", "position_mm"), ("marker_diameter_mm", "surface", "description"))
    name = reader.string(mk["name"], f"{path}.name")
    if name in name_lines:
        reader.fail(mk["name"], f"{path}.name", f"duplicate marker name {name!r} (first on line {name_lines[name]})")
    name_lines[name] = line_of(mk["name"])
    group = reader.string(mk["group"], f"{path}.group")
    if group not in group_names:
        reader.fail(mk["group"], f"{path}.group", f"unknown group {group!r} (expected one of {', '.join(group_names)})")
    p = reader.vector(mk["position_mm"], f"{path}.position_mm", "3 numbers (mm)")
    if not all(math.isfinite(x) for x in p):
        reader.fail(mk["position_mm"], f"{path}.position_mm", f"expected 3 finite numbers (mm), got {p}")
    d = 14.0
    if "marker_diameter_mm" in mk:
        d = reader.number(mk["marker_diameter_mm"], f"{path}.marker_diameter_mm", "a positive number (mm)")
        if not (math.isfinite(d) and d > 0):
            reader.fail(mk["marker_diameter_mm"], f"{path}.marker_diameter_mm", f"expected a positive number (mm), got {d!r}")
    description = ""
    if "description" in mk:
        description = reader.string(mk["description"], f"{path}.description", allow_empty=True)
    out = dict(name=name, group=group_names.index(group), position=p, diameter=d, description=description,
               face=-1, barycentric=[np.nan] * 3, point=[np.nan] * 3, normal=[np.nan] * 3, offset=np.nan)
    if "surface" in mk and not reader.is_null(mk["surface"], f"{path}.surface"):
        out.update(_read_surface(reader, mk["surface"], f"{path}.surface"))
    return out


def _read_surface(reader: YamlReader, node, sp: str) -> dict:
    s = reader.mapping(node, sp, ("face", "barycentric", "point_mm", "normal", "offset_mm"))
    f = reader.integer(s["face"], f"{sp}.face", "a face index >= 0")
    if f < 0:
        reader.fail(s["face"], f"{sp}.face", f"expected a face index >= 0, got {f}")
    bc = reader.vector(s["barycentric"], f"{sp}.barycentric", "3 barycentric coordinates")
    if not (all(math.isfinite(x) and x >= -_BARYCENTRIC_TOL for x in bc) and abs(sum(bc) - 1.0) <= _BARYCENTRIC_TOL):
        reader.fail(s["barycentric"], f"{sp}.barycentric", f"expected 3 numbers >= 0 summing to 1, got {bc}")
    pt = reader.vector(s["point_mm"], f"{sp}.point_mm", "3 numbers (mm)")
    if not all(math.isfinite(x) for x in pt):
        reader.fail(s["point_mm"], f"{sp}.point_mm", f"expected 3 finite numbers (mm), got {pt}")
    nm = reader.vector(s["normal"], f"{sp}.normal", "a unit vector of 3 numbers")
    if not (all(math.isfinite(x) for x in nm) and abs(math.sqrt(sum(x * x for x in nm)) - 1) <= _SURFACE_NORMAL_TOL):
        reader.fail(s["normal"], f"{sp}.normal", f"expected a unit vector of 3 numbers, got {nm}")
    off = reader.number(s["offset_mm"], f"{sp}.offset_mm", "a number >= 0 (mm)")
    if not (math.isfinite(off) and off >= 0):
        reader.fail(s["offset_mm"], f"{sp}.offset_mm", f"expected a number >= 0 (mm), got {off!r}")
    return dict(face=f, barycentric=bc, point=pt, normal=nm, offset=off)


def _check_group_counts(reader: YamlReader, groups: _FileGroups, marker_group) -> None:
    counts = np.bincount(np.asarray(marker_group, dtype=np.int64), minlength=len(groups.names))
    for gi, cnode in enumerate(groups.count_nodes):
        if counts[gi] == 0:
            reader.fail(groups.nodes[gi], f"groups[{gi}]", f"group {groups.names[gi]!r} has no markers "
                                                           "(expected at least one)")
        if cnode is not None:
            n = reader.integer(cnode, f"groups[{gi}].n_markers")
            if n != counts[gi]:
                reader.fail(cnode, f"groups[{gi}].n_markers",
                            f"says {n} markers but the file lists {counts[gi]} in group {groups.names[gi]!r}")


def layout_body(layout: Layout, *, height_mm: float | None = None):
    """The default body of a layout: the one place a layout's body is rebuilt.

    The embedded MakeHuman body scaled to the layout's ``body.height_mm``
    (or ``height_mm``), and by its ``body.scale`` entries
    ``segment_scale.<segment>`` and ``girth_scale.<segment>`` when it has any
    (layoutopt writes only ``height``). The caller decides what to do with a
    layout designed on another body (``body.name`` not ``default``).

    Parameters
    ----------
    layout : Layout
    height_mm : float, optional, mm
        Overrides the layout's height.

    Returns
    -------
    body_models.mesh.Body
    """
    scale = layout.body.scale
    segment = {k.split(".", 1)[1]: v for k, v in scale.items() if k.startswith("segment_scale.")}
    girth = {k.split(".", 1)[1]: v for k, v in scale.items() if k.startswith("girth_scale.")}
    return load_default_body(layout.body.height_mm if height_mm is None else height_mm,
                             segment_scale=segment or None, girth_scale=girth or None)


def read_layout(path, *, body=None, tol_mm: float = 2.0) -> Layout:
    """Read a layout file (``asymmark-layout/1``).

    Parameters
    ----------
    path : str or Path
        The YAML file.
    body : body_models.mesh.Body, optional
        When given, markers off this body's surface are refused (see
        :func:`validate_layout_on_body`).
    tol_mm : float, mm
        Tolerance of the surface check.

    Raises
    ------
    LayoutFileError
        Naming the file and line: YAML syntax errors, missing or unknown
        fields, wrong types, unknown groups, markers off the surface.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise LayoutFileError(f"{path}: no such layout file") from None
    except IsADirectoryError:
        raise LayoutFileError(f"{path}: expected a layout file, got a directory") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise LayoutFileError(f"{path}: cannot read layout file: {exc}") from None
    return layout_from_yaml(text, source=str(path), body=body, tol_mm=tol_mm)


# --------------------------------------------------------------------------- body check


def _closest_points(body, points: np.ndarray):
    """Closest point on the body's skin, its signed distance (outward positive) and its face."""
    vertices = np.asarray(body.vertices, dtype=np.float64)
    faces = np.asarray(body.faces, dtype=np.int64)
    closest, distance, face = closest_points(body_mesh(body), points)
    tri = vertices[faces[face]]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    sign = np.where(np.einsum("ij,ij->i", points - closest, n) < 0, -1.0, 1.0)
    return closest, sign * distance, face


def _surface_problems(layout: Layout, body, tol_mm: float) -> list[tuple[int, str]]:
    if not (isinstance(tol_mm, (int, float)) and not isinstance(tol_mm, bool) and tol_mm > 0):
        _fail("tol_mm", "a positive number (mm)", repr(tol_mm))
    skeleton = body.skeleton
    seg_names = [str(s) for s in skeleton.segment_names]
    rest = np.asarray(skeleton.rest_transforms, dtype=np.float64)
    problems: list[tuple[int, str]] = []
    seg_of_group = []
    for g in layout.group_names:
        if g not in seg_names:
            _fail("layout.group_names", f"groups among the body's segments {seg_names}", repr(g))
        seg_of_group.append(seg_names.index(g))
    seg = np.asarray(seg_of_group)[layout.marker_group]
    world = np.einsum("mij,mj->mi", rest[seg, :3, :3], layout.positions) + rest[seg, :3, 3]
    vertices = np.asarray(body.vertices, dtype=np.float64)
    faces = np.asarray(body.faces, dtype=np.int64)
    _, signed, _ = _closest_points(body, world)
    known = layout.has_surface
    expected = np.where(known, layout.surface_offset_mm, 0.0)
    # Floating (farther out than its offset) or buried markers are refused. A centre nearer the
    # skin than its offset is accepted when its surface record is consistent (checked below): in
    # a concave place (beside the ear, in a fold) other skin comes closer than the skin under it.
    off = (signed > expected + tol_mm) | (signed < -tol_mm) | (~known & (np.abs(signed - expected) > tol_mm))
    for i in range(layout.n_markers):
        if off[i]:
            where = "outside" if signed[i] >= 0 else "inside"
            problems.append((i, f"marker centre is {abs(signed[i]):.1f} mm {where} the body surface of "
                                f"{body.source if hasattr(body, 'source') else 'the body'} (expected "
                                f"{expected[i]:.1f} mm outside, within {tol_mm:g} mm)"))
            continue
        if not known[i]:
            continue
        f = int(layout.surface_face[i])
        if f >= len(faces):
            problems.append((i, f"surface.face {f} does not exist (expected 0..{len(faces) - 1})"))
            continue
        skin = layout.surface_barycentric[i] @ vertices[faces[f]]
        gap = float(np.linalg.norm(skin - layout.surface_point[i]))
        if gap > tol_mm:
            problems.append((i, f"surface.point_mm is {gap:.1f} mm from face {f} at the recorded barycentric "
                                f"coordinates (expected within {tol_mm:g} mm)"))
            continue
        centre = layout.surface_point[i] + layout.surface_offset_mm[i] * layout.surface_normal[i]
        gap = float(np.linalg.norm(centre - world[i]))
        if gap > tol_mm:
            problems.append((i, f"surface.point_mm + offset_mm * normal is {gap:.1f} mm from position_mm "
                                f"placed with the group's rest transform (expected within {tol_mm:g} mm)"))
    return problems


def validate_layout_on_body(layout: Layout, body, tol_mm: float = 2.0) -> None:
    """Refuse a layout whose markers are not on a body's surface.

    Each marker centre, placed in the world with its group's rest transform
    (``body.skeleton.rest_transforms``), must lie ``surface_offset_mm``
    outside the skin (0 when the marker has no surface record), within
    ``tol_mm``. When the marker has a surface record, its face and barycentric
    coordinates must give ``surface_point`` on this body, and ``surface_point
    + surface_offset_mm * surface_normal`` must be the placed centre, both
    within ``tol_mm``.

    Parameters
    ----------
    layout : Layout
    body : body_models.mesh.Body
        Needs ``vertices (V, 3)`` mm, ``faces (F, 3)``, and ``skeleton`` with
        ``segment_names (S,)`` (containing every group) and
        ``rest_transforms (S, 4, 4)`` world-from-segment.
    tol_mm : float, mm

    Raises
    ------
    LayoutError
        Naming the first marker off the surface and how far off it is.
    """
    problems = _surface_problems(layout, body, tol_mm)
    if problems:
        i, message = problems[0]
        more = f" ({len(problems) - 1} more markers off the surface)" if len(problems) > 1 else ""
        raise LayoutError(f"markers[{i}] ({layout.names[i]}): {message}{more}")
