"""A small layout on the default body, shared by the tests of the sheet, the views and the landmarks.

Ten markers on three groups, placed by their chart coordinates: the thorax's
``v = 0`` is the front and ``v = pi`` the back; the thigh's ``v > 0`` is lateral.
"""
import numpy as np

from layoutopt.layout_file import build_layout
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
