"""Baseline layouts an optimized layout is measured against.

- :func:`symmetric_layout`: the classic marker set habit, left limbs carrying
  the mirror image of the right limbs' markers (head, thorax and pelvis as in
  the given layout);
- :func:`best_random_params`: the best of N random layouts, judged by the same
  exact objective, at the optimizer's number of objective evaluations.
"""
from __future__ import annotations

import numpy as np

from layoutopt.errors import LayoutoptError
from layoutopt.layout_file import Layout, build_layout
from layoutopt.objective import evaluate_problem
from layoutopt.surface import SurfaceProjection, face_groups, project_to_surface

__all__ = ["BaselineError", "best_random_params", "symmetric_layout"]


class BaselineError(LayoutoptError):
    """A layout that cannot be turned into its baseline (names what was expected and what arrived)."""


def _to_group_frames(body, group_names, marker_group, world):
    segment = list(body.skeleton.segment_names)
    rest = np.asarray(body.skeleton.rest_transforms, dtype=float)
    X = rest[[segment.index(group_names[g]) for g in marker_group]]
    return np.einsum("mji,mj->mi", X[:, :3, :3], world - X[:, :3, 3])


def symmetric_layout(layout: Layout, body) -> Layout:
    """The layout with every left limb group replaced by the mirror image of its right twin.

    Each right-limb marker's rest-pose centre is reflected in the body's
    sagittal plane (x = 0 for the default body, which stands on it), put back
    on the skin of the left group (closest point), and lifted off the skin by
    the same offset. The result is what classic symmetric marker sets do; the
    labeler can then tell left from right only from the neighbouring groups.

    Parameters
    ----------
    layout : Layout
        With surface records (a designed layout).
    body : body_models.mesh.Body

    Returns
    -------
    Layout
    """
    if not np.all(layout.has_surface):
        raise BaselineError("layout: expected surface records for every marker (a designed layout), "
                            f"got {int((~layout.has_surface).sum())} markers without")
    world = layout.surface_centres_world().copy()
    point = layout.surface_point.copy()
    normal = layout.surface_normal.copy()
    face = layout.surface_face.copy()
    bary = layout.surface_barycentric.copy()
    fg = face_groups(body)
    body_groups = [str(g) for g in body.group_names]
    for g in layout.group_names:
        if not g.endswith("_l") or g[:-2] + "_r" not in layout.group_names:
            continue
        left, right = layout.group_members(g), layout.group_members(g[:-2] + "_r")
        if len(left) != len(right):
            raise BaselineError(f"layout: expected as many markers on {g} as on its right twin, "
                                f"got {len(left)} and {len(right)}")
        mirrored = world[right] * np.array([-1.0, 1.0, 1.0])
        proj = project_to_surface(body, mirrored, faces_mask=fg == body_groups.index(g))
        offset = layout.surface_offset_mm[right]
        world[left] = proj.points + offset[:, None] * proj.normal
        point[left], normal[left], face[left], bary[left] = proj.points, proj.normal, proj.face_index, proj.barycentric
    positions = _to_group_frames(body, layout.group_names, layout.marker_group, world)
    surface = SurfaceProjection(face, bary, normal, point)
    settings = dict(layout.settings, baseline="symmetric: left limbs mirrored from right")
    return build_layout(body, layout.group_names, layout.marker_group, positions, surface=surface,
                        names=layout.names, group_parents=layout.group_parents,
                        marker_diameter_mm=layout.marker_diameter_mm,
                        group_tolerance_mm=layout.group_tolerance_mm,
                        neighbour_pairs=layout.neighbour_pairs, settings=settings,
                        body_name=layout.body.name, created=None)


#: Random layouts per evaluation task of :func:`best_random_params` on a runner.
_RANDOM_CHUNK = 250


def _evaluate_chunk(problem, xs) -> list:
    """(score, violation_mm) of each parameter vector of ``xs`` (a task of :func:`best_random_params`)."""
    out = []
    for x in xs:
        v = evaluate_problem(problem, x, with_jacobian=False)
        out.append((float(v.score), float(v.violation_mm)))
    return out


def best_random_params(problem, n_evals: int, *, rng=None, runner=None):
    """The best of ``n_evals`` random layouts by the exact objective, feasible ones first.

    The draws are made in this process, one after the other from ``rng`` (so the
    layouts do not depend on the runner); their evaluations are independent
    tasks of :data:`_RANDOM_CHUNK` layouts each on ``runner``, each submitted as
    soon as it is drawn.

    Parameters
    ----------
    problem : layoutopt.objective.LayoutProblem
    n_evals : int
        Objective evaluations allowed (the optimizer's count, for a fair comparison).
    rng : Generator, int or None
    runner : layoutopt.tasks.TaskRunner, optional
        Runs the evaluations (default: in this process). The result does not depend on it.

    Returns
    -------
    x : (n_params,) float
    score : float, mm
    violation_mm : float
    """
    rng = np.random.default_rng(rng)
    param = problem.parameterization
    xs = []

    def chunks():   # drawn in order; on a runner, each chunk is evaluated while the next is drawn
        for _ in range(int(n_evals)):
            xs.append(param.random_params(rng) if hasattr(param, "random_params") else rng.uniform(*param.bounds))
            if len(xs) % _RANDOM_CHUNK == 0:
                yield xs[-_RANDOM_CHUNK:]
        if len(xs) % _RANDOM_CHUNK:
            yield xs[-(len(xs) % _RANDOM_CHUNK):]

    if runner is None:
        values = [_evaluate_chunk(problem, c) for c in chunks()]
    else:
        values = runner.map(_evaluate_chunk, chunks(), shared=problem)
    best = (-np.inf, np.inf, None)
    for x, (score, violation) in zip(xs, (v for chunk in values for v in chunk)):
        feasible = violation <= 1e-2
        key = (feasible, score if feasible else -violation)
        best_key = (best[1] <= 1e-2, best[0] if best[1] <= 1e-2 else -best[1])
        if best[2] is None or key > best_key:
            best = (score, violation, x)
    return best[2], best[0], best[1]
