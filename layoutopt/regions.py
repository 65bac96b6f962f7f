"""Where markers may go: allowed chart ranges, excluded zones and weights, as editable data.

The package's ``layoutopt/data/regions.yaml`` (or a user's copy, read with
:func:`load_regions`) gives, per group, in the chart parameters of
:mod:`layoutopt.surface`:

- ``along`` (limbs, thorax, pelvis: fraction of the chart's axis) or
  ``elevation_deg`` (head): the allowed range of ``u``;
- ``angle_deg``: the allowed range of the angle ``v`` (0 anterior; positive
  toward lateral on limbs, toward the subject's left on thorax, pelvis and
  head), as one interval that may pass 180 (e.g. ``[-40, 220]`` leaves out the
  medial side ``[220, 320]``);
- ``joint_band_mm``: on limbs, skin within this distance **along the bone**
  of the proximal and distal joint centres is excluded (a number, or
  ``[proximal, distal]``); on thorax, pelvis and head, skin within this
  straight-line distance of a joint centre (its own, its children's);
- ``fold_band_mm``: skin within this straight-line distance of a neighbouring
  group's skin (parent or child segment, hands, feet) is excluded, all groups;
- ``exclude``: named zones hidden in common poses (armpit, crotch, face...),
  each ``{name, along | elevation_deg: [lo, hi], angle_deg: [lo, hi]}``;
- ``weights``: named Gaussian bumps ``{name, kind: bony | soft, along |
  elevation_deg, angle_deg, sigma_along | sigma_elevation_deg, sigma_deg,
  weight}``; positive weights favour bony landmarks, negative ones mark soft
  tissue.
- ``same_as: other_group`` copies another group's entry (keys given beside it
  override it); limb angles are measured toward lateral, so a right limb can
  reuse its left twin.

``defaults`` holds the bands' defaults, ``exclude_weight`` (the weight inside
excluded places), the softening widths and ``min_incidence`` (chart nodes
whose ray grazes the skin are left out).

Use
---
- :func:`bounds_for_group` gives the box the optimizer searches: the allowed
  ``u`` and ``v`` ranges, with the limb joint bands taken out of ``u``.
- :func:`region_weight` is the smooth weight map ``w(u, v)`` with its
  gradient: the bumps plus ``exclude_weight`` (negative) inside each excluded
  zone, with edges softened over ``edge_along`` / ``edge_deg``. An optimizer
  can add ``-w`` as a soft penalty; higher ``w`` is better.
- :func:`allowed_mask` is the exact test (box, joint and fold bands, zones,
  chart coverage) on a chart's grid or at given parameters.
- :func:`region_margin` is a smooth version of that test for a hard
  constraint (``>= 0`` inside), since a box cannot hold the zones and bands.

Examples
--------
>>> regions = load_regions()
>>> lower, upper = regions.groups["thigh_l"].u_range
>>> bool(0.0 < lower < upper < 1.0)
True
>>> w, dw_du, dw_dv = region_weight(regions, "shank_l", [0.5], [-0.3])
>>> w.shape
(1,)
"""
from __future__ import annotations

import functools
import logging
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from scipy import ndimage
from scipy.interpolate import RectBivariateSpline

from body_models.groups import GROUP_NAMES
from body_models.yamlfiles import load_yaml_data, load_yaml_file
from layoutopt.errors import LayoutoptError

__all__ = [
    "RegionError",
    "chart_kind",
    "Zone",
    "Bump",
    "GroupRegion",
    "Regions",
    "load_regions",
    "parse_regions",
    "bounds_for_group",
    "region_weight",
    "allowed_mask",
    "region_margin",
]

_log = logging.getLogger(__name__)


def chart_kind(group: str) -> str:
    """The chart type of a group: ``"sphere"`` (head), ``"trunk"`` or ``"cylinder"``.

    The chart (:class:`layoutopt.surface.SurfaceChart`) gives the meaning of the
    ``u`` and ``v`` ranges this module reads for the group.

    >>> chart_kind("head"), chart_kind("thorax"), chart_kind("shank_r")
    ('sphere', 'trunk', 'cylinder')
    """
    if group == "head":
        return "sphere"
    if group in ("thorax", "pelvis"):
        return "trunk"
    return "cylinder"

REGIONS_VERSION = 1
"""The ``version`` a regions file must declare."""


class RegionError(LayoutoptError):
    """A regions file or argument is malformed (names the file, key, expected and got)."""


@dataclass(frozen=True)
class Zone:
    """An excluded rectangle in chart parameters: ``u`` (2,) and ``v`` (2,) rad."""

    name: str
    u: tuple[float, float]
    v: tuple[float, float]


@dataclass(frozen=True)
class Bump:
    """A Gaussian weight bump at ``(u, v)`` with widths ``sigma_u``, ``sigma_v`` (rad)."""

    name: str
    kind: str
    u: float
    v: float
    sigma_u: float
    sigma_v: float
    weight: float


@dataclass(frozen=True)
class GroupRegion:
    """The allowed region and weight map of one group, in chart parameters.

    Attributes
    ----------
    group : str
    u_range : (2,) float
        Allowed ``u`` (fraction along the axis, or elevation in rad for the head).
    v_range : (2,) float, rad
        Allowed angle, ``v_range[0] < v_range[1] <= v_range[0] + 2 pi``.
    joint_band_mm : (2,) float, mm
        Limb bands along the bone at the proximal and distal joints.
    fold_band_mm : float, mm
        Band against neighbouring groups' skin.
    exclude : tuple of Zone
    bumps : tuple of Bump
    """

    group: str
    u_range: tuple[float, float]
    v_range: tuple[float, float]
    joint_band_mm: tuple[float, float]
    fold_band_mm: float
    exclude: tuple[Zone, ...]
    bumps: tuple[Bump, ...]


@dataclass(frozen=True, eq=False)
class Regions:
    """Allowed regions of all groups, from a regions file.

    Attributes
    ----------
    groups : dict of str -> GroupRegion
    exclude_weight : float
        Weight inside an excluded zone (negative) in :func:`region_weight`.
    edge_along : float
        Softening of zone edges in ``u`` (fraction; for the head the same in rad).
    edge_v : float, rad
        Softening of zone edges in ``v``.
    mask_edge_mm : float, mm
        Blur of the allowed mask in the chart-based weight and in
        :func:`region_margin`.
    min_incidence : float
        Chart nodes whose ray meets the skin with ``|cos| <`` this (grazing,
        so the chart is stretched and least accurate) are not allowed.
    source : str
        The file read.
    """

    groups: dict
    exclude_weight: float
    edge_along: float
    edge_v: float
    mask_edge_mm: float
    min_incidence: float
    source: str


# --------------------------------------------------------------------------- reading


def _err(source: str, where: str, expected: str, got) -> RegionError:
    return RegionError(f"{source}: {where}: expected {expected}, got {got!r}")


def _number(value, source, where, *, positive=False, nonneg=False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise _err(source, where, "a finite number", value)
    if positive and not value > 0:
        raise _err(source, where, "a number > 0", value)
    if nonneg and value < 0:
        raise _err(source, where, "a number >= 0", value)
    return float(value)


def _pair(value, source, where, *, increasing=True) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise _err(source, where, "a list [low, high] of two numbers", value)
    lo, hi = (_number(v, source, where) for v in value)
    if increasing and not lo < hi:
        raise _err(source, where, "low < high", value)
    return lo, hi


def _check_keys(spec: dict, allowed: set, source: str, where: str) -> None:
    unknown = sorted(set(spec) - allowed)
    if unknown:
        raise _err(source, where, f"keys among {sorted(allowed)}", f"unknown {unknown}")


def _u_key(group: str) -> tuple[str, str, float]:
    """Key of u in the file, key of its sigma, and the file-to-chart factor."""
    if chart_kind(group) == "sphere":
        return "elevation_deg", "sigma_elevation_deg", np.pi / 180.0
    return "along", "sigma_along", 1.0


def _parse_group(group: str, spec: dict, defaults: dict, source: str) -> GroupRegion:
    where = f"groups.{group}"
    u_key, su_key, scale = _u_key(group)
    allowed = {u_key, "angle_deg", "joint_band_mm", "fold_band_mm", "exclude", "weights", "same_as"}
    _check_keys(spec, allowed, source, where)
    default_u = (-30.0, 80.0) if chart_kind(group) == "sphere" else (0.0, 1.0)
    u_lo, u_hi = _pair(spec.get(u_key, list(default_u)), source, f"{where}.{u_key}")
    v_lo, v_hi = _pair(spec.get("angle_deg", [-180.0, 180.0]), source, f"{where}.angle_deg")
    if v_hi - v_lo > 360.0:
        raise _err(source, f"{where}.angle_deg", "an interval of at most 360 degrees", [v_lo, v_hi])
    band = spec.get("joint_band_mm", defaults["joint_band_mm"])
    if isinstance(band, (list, tuple)):
        band = _pair(band, source, f"{where}.joint_band_mm", increasing=False)
        if min(band) < 0:
            raise _err(source, f"{where}.joint_band_mm", "distances >= 0", list(band))
    else:
        band = (_number(band, source, f"{where}.joint_band_mm", nonneg=True),) * 2
    fold = _number(spec.get("fold_band_mm", defaults["fold_band_mm"]), source,
                   f"{where}.fold_band_mm", nonneg=True)
    zones = []
    for i, z in enumerate(spec.get("exclude") or []):
        zw = f"{where}.exclude[{i}]"
        if not isinstance(z, dict):
            raise _err(source, zw, "a mapping {name, " + u_key + ", angle_deg}", z)
        _check_keys(z, {"name", u_key, "angle_deg"}, source, zw)
        name = z.get("name")
        if not isinstance(name, str):
            raise _err(source, f"{zw}.name", "a name", name)
        zu = _pair(z.get(u_key, list(default_u)), source, f"{zw}.{u_key}")
        zv = _pair(z.get("angle_deg", [-180.0, 180.0]), source, f"{zw}.angle_deg")
        zones.append(Zone(name, (zu[0] * scale, zu[1] * scale), tuple(np.deg2rad(zv))))
    bumps = []
    for i, b in enumerate(spec.get("weights") or []):
        bw = f"{where}.weights[{i}]"
        if not isinstance(b, dict):
            raise _err(source, bw, "a mapping {name, kind, " + u_key + ", angle_deg, ...}", b)
        _check_keys(b, {"name", "kind", u_key, "angle_deg", su_key, "sigma_deg", "weight"}, source, bw)
        for key in ("name", "kind", u_key, "angle_deg", su_key, "sigma_deg", "weight"):
            if key not in b:
                raise _err(source, bw, f"a key {key!r}", sorted(b))
        if not isinstance(b["name"], str):
            raise _err(source, f"{bw}.name", "a name", b["name"])
        if b["kind"] not in ("bony", "soft"):
            raise _err(source, f"{bw}.kind", "'bony' or 'soft'", b["kind"])
        bumps.append(Bump(
            name=b["name"], kind=b["kind"],
            u=_number(b[u_key], source, f"{bw}.{u_key}") * scale,
            v=float(np.deg2rad(_number(b["angle_deg"], source, f"{bw}.angle_deg"))),
            sigma_u=_number(b[su_key], source, f"{bw}.{su_key}", positive=True) * scale,
            sigma_v=float(np.deg2rad(_number(b["sigma_deg"], source, f"{bw}.sigma_deg", positive=True))),
            weight=_number(b["weight"], source, f"{bw}.weight")))
    return GroupRegion(group=group, u_range=(u_lo * scale, u_hi * scale),
                       v_range=(float(np.deg2rad(v_lo)), float(np.deg2rad(v_hi))),
                       joint_band_mm=tuple(float(x) for x in band), fold_band_mm=fold,
                       exclude=tuple(zones), bumps=tuple(bumps))


def parse_regions(data, source: str = "<regions>", *, group_names=GROUP_NAMES) -> Regions:
    """Check and convert a parsed regions mapping (see ``layoutopt/data/regions.yaml``).

    Parameters
    ----------
    data : dict
        The mapping read from a regions YAML file.
    source : str
        The file's name, for messages.
    group_names : sequence of str
        The groups a file may name (default: the 11 groups).

    Raises
    ------
    RegionError
        Naming the file and key, what was expected and what arrived.
    """
    if not isinstance(data, dict):
        raise _err(source, "top level", "a mapping with keys version, defaults, groups", type(data).__name__)
    _check_keys(data, {"version", "defaults", "groups"}, source, "top level")
    if data.get("version") != REGIONS_VERSION:
        raise _err(source, "version", f"{REGIONS_VERSION}", data.get("version"))
    defaults = data.get("defaults") or {}
    if not isinstance(defaults, dict):
        raise _err(source, "defaults", "a mapping", defaults)
    _check_keys(defaults, {"joint_band_mm", "fold_band_mm", "exclude_weight", "edge_along", "edge_deg",
                           "mask_edge_mm", "min_incidence"}, source, "defaults")
    defaults = {"joint_band_mm": 40.0, "fold_band_mm": 25.0, "exclude_weight": -2.0,
                "edge_along": 0.03, "edge_deg": 8.0, "mask_edge_mm": 5.0, "min_incidence": 0.3, **defaults}
    min_incidence = _number(defaults["min_incidence"], source, "defaults.min_incidence", nonneg=True)
    if min_incidence >= 1:
        raise _err(source, "defaults.min_incidence", "a cosine in [0, 1)", min_incidence)
    groups = data.get("groups")
    if not isinstance(groups, dict) or not groups:
        raise _err(source, "groups", "a mapping group -> region", groups)
    names = [str(g) for g in group_names]
    unknown = sorted(set(groups) - set(names))
    if unknown:
        raise _err(source, "groups", f"group names among {names}", f"unknown {unknown}")
    out = {}
    for group in names:
        spec = groups.get(group, {}) or {}
        if not isinstance(spec, dict):
            raise _err(source, f"groups.{group}", "a mapping", spec)
        seen = [group]
        while "same_as" in spec:
            other = spec["same_as"]
            if other not in groups or other in seen:
                raise _err(source, f"groups.{seen[-1]}.same_as",
                           "another group of the file (no cycle)", other)
            if chart_kind(other) != chart_kind(group):
                raise _err(source, f"groups.{seen[-1]}.same_as", f"a group with a {chart_kind(group)} chart", other)
            seen.append(other)
            base = groups[other] or {}
            spec = {**base, **{k: v for k, v in spec.items() if k != "same_as"}}
            if "same_as" not in base:
                break
        out[group] = _parse_group(group, spec, defaults, source)
    return Regions(groups=out,
                   exclude_weight=_number(defaults["exclude_weight"], source, "defaults.exclude_weight"),
                   edge_along=_number(defaults["edge_along"], source, "defaults.edge_along", positive=True),
                   edge_v=float(np.deg2rad(_number(defaults["edge_deg"], source, "defaults.edge_deg",
                                                   positive=True))),
                   mask_edge_mm=_number(defaults["mask_edge_mm"], source, "defaults.mask_edge_mm", positive=True),
                   min_incidence=min_incidence, source=source)


def load_regions(path: str | Path | None = None, *, group_names=GROUP_NAMES) -> Regions:
    """Read and check a regions YAML file (default: the package's ``data/regions.yaml``).

    Raises
    ------
    RegionError
        The file is unreadable, not YAML (the message gives the line), or a key
        is missing, unknown or of the wrong type (the message names it).
    """
    syntax = "{source}: expected valid YAML, got a parse error at line {line}: {problem}"
    if path is None:
        source = "layoutopt/data/regions.yaml"
        text = resources.files("layoutopt").joinpath("data/regions.yaml").read_text(encoding="utf-8")
        data, _ = load_yaml_data(text, source=source, error=RegionError, syntax_message=syntax)
    else:
        source = str(Path(path))
        data, _ = load_yaml_file(path, error=RegionError, what="regions YAML file", syntax_message=syntax)
    return parse_regions(data, source, group_names=group_names)


# --------------------------------------------------------------------------- use


def _region(regions: Regions, group: str) -> GroupRegion:
    if not isinstance(regions, Regions):
        raise RegionError(f"regions: expected a Regions (from load_regions), got {type(regions).__name__}")
    if group not in regions.groups:
        raise RegionError(f"group: expected one of {sorted(regions.groups)}, got {group!r}")
    return regions.groups[group]


def bounds_for_group(regions: Regions, group: str, chart=None) -> tuple[np.ndarray, np.ndarray]:
    """Box bounds of one marker's chart parameters ``(u, v)``.

    Parameters
    ----------
    regions : Regions
    group : str
    chart : layoutopt.surface.SurfaceChart, optional
        The group's chart: needed for limb joint bands (its ``length_mm``)
        and clips ``u`` to the chart's domain. Without it the bands are not
        applied.

    Returns
    -------
    lower, upper : (2,) float64
        ``u`` then ``v`` (rad, an unwrapped interval).

    Raises
    ------
    RegionError
        The band leaves no room along the bone.
    """
    region = _region(regions, group)
    lo, hi = region.u_range
    if chart is not None:
        if chart.group != group:
            raise RegionError(f"chart: expected the chart of {group!r}, got that of {chart.group!r}")
        if chart.kind == "cylinder":
            lo = max(lo, region.joint_band_mm[0] / chart.length_mm)
            hi = min(hi, 1.0 - region.joint_band_mm[1] / chart.length_mm)
        lo, hi = max(lo, chart.u_range[0]), min(hi, chart.u_range[1])
        if not lo < hi:
            raise RegionError(f"{regions.source}: groups.{group}: expected room between the joint bands "
                              f"along a {chart.length_mm:.0f} mm bone, got u range [{lo:.3f}, {hi:.3f}]")
    return np.array([lo, region.v_range[0]]), np.array([hi, region.v_range[1]])


def _sigmoid(x):
    return 0.5 * (1.0 + np.tanh(0.5 * x))


def _dsigmoid(x):
    s = _sigmoid(x)
    return s * (1.0 - s)


def region_weight(regions: Regions, group: str, u, v, *, chart=None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smooth weight map of a group and its gradient (higher is better).

    ``w = sum_k a_k exp(-((u - u_k) / s_uk)^2 / 2 - (2 sin((v - v_k) / 2) / s_vk)^2 / 2)
    + exclude_weight * outside(u, v)``. Without a chart, ``outside`` sums the
    excluded zones, each a product of logistic steps across its edges
    (periodic in ``v``). With the group's chart, ``outside`` is ``1 -`` a
    smoothed :func:`allowed_mask` of the chart (bicubic spline of the mask,
    eroded by a node and blurred over ``mask_edge_mm``), so it also covers the
    joint and fold bands and the parts the chart's rays missed or grazed (the
    box itself is left to the optimizer's bounds, as in :func:`region_margin`).

    Parameters
    ----------
    regions : Regions
    group : str
    u, v : (N,) float
        Chart parameters (``v`` in rad, any turn).
    chart : layoutopt.surface.SurfaceChart, optional

    Returns
    -------
    w, dw_du, dw_dv : (N,) float64
    """
    region = _region(regions, group)
    u = np.atleast_1d(np.asarray(u, dtype=np.float64))
    v = np.atleast_1d(np.asarray(v, dtype=np.float64))
    if u.shape != v.shape or u.ndim != 1:
        raise RegionError(f"u, v: expected two arrays of one shape (N,), got {u.shape} and {v.shape}")
    w = np.zeros_like(u)
    w_u = np.zeros_like(u)
    w_v = np.zeros_like(u)
    for b in region.bumps:
        du = (u - b.u) / b.sigma_u
        dv = v - b.v
        g = b.weight * np.exp(-0.5 * du ** 2 - 2.0 * np.sin(0.5 * dv) ** 2 / b.sigma_v ** 2)
        w += g
        w_u += g * (-du / b.sigma_u)
        w_v += g * (-np.sin(dv) / b.sigma_v ** 2)
    if chart is not None:
        if chart.group != group:
            raise RegionError(f"chart: expected the chart of {group!r}, got that of {chart.group!r}")
        spline = _mask_spline(regions, chart)
        uc = np.clip(u, chart.u_range[0], chart.u_range[1])
        vw = np.mod(v + np.pi, 2.0 * np.pi) - np.pi
        w += regions.exclude_weight * (1.0 - spline.ev(uc, vw))
        w_u += -regions.exclude_weight * spline.ev(uc, vw, dx=1)
        w_v += -regions.exclude_weight * spline.ev(uc, vw, dy=1)
        return w, w_u, w_v
    eu, ev = regions.edge_along, regions.edge_v
    for z in region.exclude:
        a1 = (u - z.u[0]) / eu
        a2 = (z.u[1] - u) / eu
        centre = 0.5 * (z.v[0] + z.v[1])
        half = 0.5 * (z.v[1] - z.v[0])
        delta = np.angle(np.exp(1j * (v - centre)))  # wrapped to (-pi, pi]
        smooth_abs = np.sqrt(delta ** 2 + (0.1 * ev) ** 2)
        a3 = (half - smooth_abs) / ev
        s1, s2, s3 = _sigmoid(a1), _sigmoid(a2), _sigmoid(a3)
        inside = s1 * s2 * s3
        w += regions.exclude_weight * inside
        w_u += regions.exclude_weight * (_dsigmoid(a1) / eu * s2 - s1 * _dsigmoid(a2) / eu) * s3
        w_v += regions.exclude_weight * s1 * s2 * _dsigmoid(a3) * (-delta / smooth_abs / ev)
    return w, w_u, w_v


def region_margin(regions: Regions, chart, u, v) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smooth signed measure of being inside the allowed region, for a hard constraint.

    ``a(u, v) - 0.5``, where ``a`` is the bicubic spline of the allowed mask
    (eroded by one grid node, then blurred over ``mask_edge_mm`` on the skin):
    about +0.5 well inside, about -0.5 well outside, >= 0 only inside
    :func:`allowed_mask` (up to the blur on very small islands) when ``u, v``
    are within :func:`bounds_for_group`. The box itself is left to the
    bounds: the field covers what a box cannot (zones, joint and fold bands,
    the chart's missed or grazing rays and jumps). An optimizer can require
    ``region_margin >= 0`` for every marker.

    Parameters
    ----------
    regions : Regions
    chart : layoutopt.surface.SurfaceChart
    u, v : (N,) float

    Returns
    -------
    value, d_du, d_dv : (N,) float64
    """
    _region(regions, chart.group)
    u = np.atleast_1d(np.asarray(u, dtype=np.float64))
    v = np.atleast_1d(np.asarray(v, dtype=np.float64))
    if u.shape != v.shape or u.ndim != 1:
        raise RegionError(f"u, v: expected two arrays of one shape (N,), got {u.shape} and {v.shape}")
    spline = _mask_spline(regions, chart)
    uc = np.clip(u, chart.u_range[0], chart.u_range[1])
    vw = np.mod(v + np.pi, 2.0 * np.pi) - np.pi
    return spline.ev(uc, vw) - 0.5, spline.ev(uc, vw, dx=1), spline.ev(uc, vw, dy=1)


@functools.lru_cache(maxsize=64)
def _mask_spline(regions: Regions, chart):
    # One node inside the mask, so that the field's 0.5 level stays within it.
    # The box is left out: the optimizer's bounds hold it exactly.
    mask = _mask(regions, chart, None, None, body=None, box=False)
    wide = np.concatenate([mask[:, -1:], mask, mask[:, :1]], axis=1)
    mask = ndimage.binary_erosion(wide, np.ones((3, 3), bool), border_value=0)[:, 1:-1].astype(np.float64)
    du = chart.u_grid[1] - chart.u_grid[0]
    dv = chart.v_grid[1] - chart.v_grid[0]
    r = float(np.median(chart.radius))
    step_u = du * (r if chart.kind == "sphere" else chart.length_mm)
    sigma = (regions.mask_edge_mm / step_u, regions.mask_edge_mm / (dv * r))
    blurred = ndimage.gaussian_filter(mask, sigma=sigma, mode=("nearest", "wrap"))
    pad = 8
    v = np.concatenate([chart.v_grid[-pad:] - 2 * np.pi, chart.v_grid, chart.v_grid[:pad] + 2 * np.pi])
    values = np.concatenate([blurred[:, -pad:], blurred, blurred[:, :pad]], axis=1)
    return RectBivariateSpline(chart.u_grid, v, values, kx=3, ky=3, s=0)


def _in_interval(v, lo, hi):
    return np.mod(v - lo, 2.0 * np.pi) <= (hi - lo) + 1e-12


def allowed_mask(regions: Regions, chart, u=None, v=None, *, body=None) -> np.ndarray:
    """Where markers may go: the box, minus the joint and fold bands and the excluded zones.

    Parameters
    ----------
    regions : Regions
    chart : layoutopt.surface.SurfaceChart
    u, v : (N,) float, optional
        Chart parameters to test; default the chart's grid nodes.
    body : body_models.mesh.Body, optional
        Also exclude nodes whose hit face touches a vertex of
        ``body.vertex_joint_band`` (grid only).

    Returns
    -------
    mask : (NU, NV) bool, or (N,) bool at the given parameters
        Parameters off the chart's ray-cast coverage, where its rays graze the
        skin (``Regions.min_incidence``) or next to a jump of the chart
        (``SurfaceChart.continuous``) are not allowed.
    """
    return _mask(regions, chart, u, v, body=body, box=True)


def _mask(regions, chart, u, v, *, body, box):
    region = _region(regions, chart.group)
    grid = u is None and v is None
    if grid:
        uu, vv = np.meshgrid(chart.u_grid, chart.v_grid, indexing="ij")
        u, v = uu.ravel(), vv.ravel()
    else:
        u = np.atleast_1d(np.asarray(u, dtype=np.float64))
        v = np.atleast_1d(np.asarray(v, dtype=np.float64))
        if u.shape != v.shape or u.ndim != 1:
            raise RegionError(f"u, v: expected two arrays of one shape (N,), got {u.shape} and {v.shape}")
    (ulo, vlo), (uhi, vhi) = bounds_for_group(regions, chart.group, chart)
    if box:
        mask = (u >= ulo - 1e-12) & (u <= uhi + 1e-12) & _in_interval(v, vlo, vhi)
    else:
        mask = np.ones(len(u), dtype=bool)
    for z in region.exclude:
        mask &= ~((u >= z.u[0]) & (u <= z.u[1]) & _in_interval(v, z.v[0], z.v[1]))
    # Nearest grid node: coverage and fold band.
    iu = np.clip(np.rint((u - chart.u_grid[0]) / (chart.u_grid[1] - chart.u_grid[0])), 0,
                 len(chart.u_grid) - 1).astype(np.int64)
    step = chart.v_grid[1] - chart.v_grid[0]
    iv = np.rint((np.mod(v + np.pi, 2 * np.pi)) / step).astype(np.int64) % len(chart.v_grid)
    mask &= chart.valid[iu, iv]
    mask &= chart.incidence[iu, iv] >= regions.min_incidence
    mask &= chart.continuous[iu, iv]
    mask &= chart.neighbour_distance_mm[iu, iv] >= region.fold_band_mm
    if chart.kind != "cylinder" and len(chart.joint_centres):
        points = chart.points(u, v)
        distance = np.linalg.norm(points[:, None, :] - chart.joint_centres[None], axis=2).min(axis=1)
        mask &= distance >= max(region.joint_band_mm)
    if grid:
        mask = mask.reshape(len(chart.u_grid), len(chart.v_grid))
        if body is not None:
            band = np.asarray(body.vertex_joint_band, dtype=bool)
            faces = np.asarray(body.faces, dtype=np.int64)
            hit = chart.face_index >= 0
            touched = np.zeros_like(mask)
            touched[hit] = band[faces[chart.face_index[hit]]].any(axis=1)
            mask &= ~touched
    return mask
