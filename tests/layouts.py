"""Small layouts and design problems shared by the tests.

:func:`small_layout`: a layout on the default body (the tests of the sheet, the views and
the landmarks). :func:`full_layout`: random places on all 11 groups (the tests of the export
and of the check's limit). :func:`cylinder_problem`: a design problem on analytic shapes (the tests
of the optimizer and of its clock).

Ten markers on three groups, placed by their chart coordinates: the thorax's
``v = 0`` is the front and ``v = pi`` the back; the thigh's ``v > 0`` is lateral.
"""
import math

import numpy as np

from layoutopt.layout_file import build_layout
from layoutopt.margins import build_layout_structure
from layoutopt.objective import LayoutProblem, ObjectiveSettings
from layoutopt.optimize import CylinderParameterization, GroupShape
from layoutopt.surface import SurfaceParameterization, SurfaceProjection, place_markers

GROUPS = ("head", "thorax", "thigh_l")
MARKER_GROUP = np.array([0, 0, 0, 1, 1, 1, 1, 2, 2, 2])
UV = [(0.2, 0.0), (0.3, 1.4), (0.1, -1.6),
      (0.55, 0.0), (0.7, 0.4), (0.5, np.pi), (0.75, np.pi - 0.5),
      (0.3, 0.0), (0.5, 1.5), (0.7, -0.9)]
"""(u, v) per marker."""
FRONT_THORAX, BACK_THORAX = [3, 4], [5, 6]


def small_layout(body, **options):
    """The layout of :data:`UV` on ``body`` (7 mm off the skin); ``options`` go to ``build_layout``."""
    par = SurfaceParameterization(body, MARKER_GROUP, group_names=GROUPS, offset_mm=7.0)
    placed = place_markers(body, par, np.asarray(UV, dtype=float).ravel())
    surface = SurfaceProjection(placed.surface_face, placed.surface_barycentric, placed.surface_normal,
                                placed.surface_point)
    return build_layout(body, GROUPS, MARKER_GROUP, placed.positions, surface=surface, created=None, **options)



ALL_GROUPS = ("head", "thorax", "pelvis", "upperarm_l", "upperarm_r", "forearm_l", "forearm_r",
              "thigh_l", "thigh_r", "shank_l", "shank_r")
"""The 11 groups of the default body."""


def full_layout(body, per_group=4, seed=0):
    """A quick ``11 * per_group``-marker layout on :data:`ALL_GROUPS` (random places on the skin, not optimized)."""
    rng = np.random.default_rng(seed)
    group = np.repeat(np.arange(len(ALL_GROUPS)), per_group)
    uv = np.column_stack([rng.uniform(0.25, 0.75, len(group)), rng.uniform(-np.pi, np.pi, len(group))])
    par = SurfaceParameterization(body, group, group_names=ALL_GROUPS, offset_mm=7.0)
    placed = place_markers(body, par, uv.ravel())
    surface = SurfaceProjection(placed.surface_face, placed.surface_barycentric, placed.surface_normal,
                                placed.surface_point)
    return build_layout(body, ALL_GROUPS, group, placed.positions, surface=surface, created=None,
                        settings={"seed": seed})

CYLINDER_SHAPES = [GroupShape.limb(60.0, 400.0), GroupShape.limb(60.0, 400.0),
                   GroupShape("sphere", (95.0, 95.0), (-math.pi, math.pi), (-0.3, 1.2), (0.0, 0.0, 120.0))]
"""Two thigh cylinders and a head sphere."""
CYLINDER_MARKER_GROUP = np.array([0] * 4 + [1] * 4 + [2] * 3)


def cylinder_problem():
    """The design problem of :data:`CYLINDER_SHAPES`: thighs 200 mm apart, the head 500 mm up, spacing 40 mm."""
    x = np.stack([np.eye(4)] * 3)
    x[0, :3, 3], x[1, :3, 3], x[2, :3, 3] = [100.0, 0, 0], [-100.0, 0, 0], [0, 0, 500.0]
    structure = build_layout_structure(["thigh_l", "thigh_r", "head"], CYLINDER_MARKER_GROUP,
                                       neighbour_pairs=[("thigh_l", "thigh_r")], group_to_world=x,
                                       spread_mm=[3.0, 3.0, 1.0])
    return LayoutProblem(structure, CylinderParameterization.from_shapes(CYLINDER_SHAPES, CYLINDER_MARKER_GROUP),
                         ObjectiveSettings(min_spacing_mm=40.0))
