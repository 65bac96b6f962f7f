"""Queries on triangle meshes: the one place that builds trimesh objects and casts rays.

trimesh keeps its lookup structures (the ray intersector, embree's BVH when
``embreex`` is installed, the proximity tree) on the mesh object, so a
body's mesh is built once and kept: :func:`body_mesh` returns the same
object for the same :class:`~body_models.mesh.Body` while the body lives.
Other meshes (a group's faces in its own frame, a posed or decimated frame)
go through :func:`triangle_mesh`. Queries:

- :func:`cast_rays`: hits of rays (first, or all along each ray);
- :func:`closest_points`: the closest surface point, its distance and face;
- :func:`surface_normals`: smooth unit normals at surface points (vertex
  normals interpolated by barycentric coordinates);
- :func:`segments_blocked`: whether each segment crosses a mesh (occlusion;
  one embree scene per call, for meshes posed anew every frame).

Every function takes and returns millimetres (whatever unit the mesh is in).
"""
from __future__ import annotations

import functools
import weakref

import numpy as np
import trimesh

try:  # the one guard of embreex: a dependency on x86_64 only (trimesh's numpy ray cast elsewhere)
    from embreex import rtcore, rtcore_scene
    from embreex.mesh_construction import TriangleMesh
except ImportError:
    rtcore = rtcore_scene = TriangleMesh = None

__all__ = ["body_mesh", "cast_rays", "closest_points", "segments_blocked", "surface_normals", "triangle_mesh"]

_BODY_MESHES: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()
_UNSCALED_INTERSECTORS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def triangle_mesh(vertices, faces) -> trimesh.Trimesh:
    """A trimesh of ``vertices (V, 3)`` mm and ``faces (F, 3)``, as given (not processed, not merged).

    >>> float(triangle_mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]]).area)
    0.5
    """
    return trimesh.Trimesh(np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64), process=False)


def body_mesh(body) -> trimesh.Trimesh:
    """The rest-pose mesh of ``body``, built once per body and kept while the body lives.

    ``body`` is a :class:`~body_models.mesh.Body` or any object with
    ``vertices (V, 3)`` mm and ``faces (F, 3)`` (one that cannot be weakly
    referenced gets a new mesh each call).

    The object is shared: read it, do not modify it (use
    :meth:`body_models.mesh.Body.to_trimesh` for a copy of your own).

    >>> from body_models.mesh import load_default_body
    >>> body = load_default_body()
    >>> body_mesh(body) is body_mesh(body)
    True
    """
    try:
        mesh = _BODY_MESHES.get(body)
    except TypeError:  # a stand-in that cannot be weakly referenced (any object with vertices and faces)
        return triangle_mesh(body.vertices, body.faces)
    if mesh is None:
        mesh = _BODY_MESHES[body] = triangle_mesh(body.vertices, body.faces)
    return mesh


def cast_rays(mesh: trimesh.Trimesh, origins, directions, *, multiple_hits: bool, scale_to_box: bool = True):
    """Hits of rays ``origins + t * directions`` (t > 0) on ``mesh``.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    origins, directions : (R, 3) float, mm
    multiple_hits : bool
        Every hit along each ray, or only the first.
    scale_to_box : bool
        With embree, cast in a copy of the mesh scaled to a unit box
        (trimesh's ``mesh.ray``, the default); False casts in the mesh's own
        millimetres (embree's float32 there; its intersector is kept per mesh
        like ``mesh.ray``). Without embree both are trimesh's numpy ray cast.

    Returns
    -------
    locations : (H, 3) float64, mm
    index_ray : (H,) int64
        The ray of each hit.
    index_tri : (H,) int64
        The face of each hit.
    """
    intersector = mesh.ray if scale_to_box or not trimesh.ray.has_embree else _unscaled_intersector(mesh)
    locations, index_ray, index_tri = intersector.intersects_location(origins, directions, multiple_hits=multiple_hits)
    return locations, index_ray, index_tri


def _unscaled_intersector(mesh: trimesh.Trimesh):
    """Embree's intersector on ``mesh`` in its own units, built once per mesh (its scene is cached on it)."""
    intersector = _UNSCALED_INTERSECTORS.get(mesh)
    if intersector is None:
        intersector = _UNSCALED_INTERSECTORS[mesh] = trimesh.ray.ray_pyembree.RayMeshIntersector(mesh, scale_to_box=False)
    return intersector


def closest_points(mesh: trimesh.Trimesh, points):
    """Closest surface point of each point: ``(closest (P, 3) mm, distance (P,) mm, face (P,) int64)``."""
    return trimesh.proximity.closest_point(mesh, points)


def surface_normals(mesh: trimesh.Trimesh, face_index, barycentric) -> np.ndarray:
    """Smooth unit normals at surface points: the vertex normals interpolated.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    face_index : (P,) int
        The face of each point.
    barycentric : (P, 3) float
        The point's barycentric coordinates in its face.

    Returns
    -------
    (P, 3) float64
        Outward unit normals; the face normal where the interpolated one
        vanishes (opposite vertex normals).
    """
    face_index = np.asarray(face_index, dtype=np.int64)
    n = np.einsum("pk,pkj->pj", barycentric, mesh.vertex_normals[mesh.faces[face_index]])
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    bad = norm[:, 0] < 1e-9
    n[bad] = mesh.face_normals[face_index[bad]]
    norm[bad] = 1.0
    return n / norm


@functools.lru_cache(maxsize=1)
def _embree_device():
    """One embree device for every scene (creating a device per frame costs milliseconds)."""
    return rtcore.EmbreeDevice()


def segments_blocked(vertices: np.ndarray, faces: np.ndarray, origins: np.ndarray, directions: np.ndarray,
                     lengths: np.ndarray) -> np.ndarray:
    """Whether each segment ``origin + s * direction``, ``0 < s < length``, crosses the mesh.

    Parameters
    ----------
    vertices : (V, 3) float, mm
    faces : (F, 3) int
    origins, directions : (R, 3) float, mm (``directions`` unit length)
    lengths : (R,) float, mm

    Returns
    -------
    (R,) bool

    Embree (``embreex``) when it is installed (one scene per call: the mesh
    is posed anew every frame), trimesh's numpy ray cast otherwise.
    """
    if len(faces) == 0 or len(origins) == 0:
        return np.zeros(len(origins), dtype=bool)
    if rtcore_scene is None:  # no embreex: trimesh's numpy ray cast
        locations, ray_index, _ = cast_rays(triangle_mesh(vertices, faces), origins, directions, multiple_hits=False)
        out = np.zeros(len(origins), dtype=bool)
        ray_index = np.asarray(ray_index, dtype=np.int64)
        locations = np.asarray(locations, dtype=np.float64).reshape(-1, 3)
        hit = np.linalg.norm(locations - origins[ray_index], axis=1) < lengths[ray_index]
        out[ray_index[hit]] = True
        return out
    scene = rtcore_scene.EmbreeScene(_embree_device())
    TriangleMesh(scene, np.ascontiguousarray(vertices, dtype=np.float32), np.ascontiguousarray(faces, dtype=np.int32))
    result = scene.run(
        np.ascontiguousarray(origins, dtype=np.float32),
        np.ascontiguousarray(directions, dtype=np.float32),
        dists=np.ascontiguousarray(lengths, dtype=np.float32),
        query="OCCLUDED",
    )
    return np.asarray(result) != -1
