"""body_models.meshqueries: the one place for mesh queries (ray casts, closest points, normals, occlusion)."""
import numpy as np
import pytest
import trimesh

from body_models.mesh import load_default_body
from body_models.meshqueries import body_mesh, cast_rays, closest_points, segments_blocked, surface_normals, triangle_mesh


@pytest.fixture(scope="module")
def box():
    """A 200 mm cube centred on the origin."""
    b = trimesh.creation.box(extents=(200.0, 200.0, 200.0))
    return triangle_mesh(b.vertices, b.faces)


@pytest.mark.parametrize("scale_to_box", [True, False])
def test_cast_rays_hits_the_box_where_geometry_says(box, scale_to_box):
    origins = np.array([[0.0, 0.0, 500.0], [30.0, -40.0, -500.0], [500.0, 500.0, 500.0]])
    directions = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    loc, ray, tri = cast_rays(box, origins, directions, multiple_hits=False, scale_to_box=scale_to_box)
    order = np.argsort(ray)
    np.testing.assert_array_equal(np.asarray(ray)[order], [0, 1])  # the third ray misses
    np.testing.assert_allclose(np.asarray(loc)[order], [[0, 0, 100], [30, -40, -100]], atol=1e-3)
    loc_all, ray_all, _ = cast_rays(box, origins[:1], directions[:1], multiple_hits=True, scale_to_box=scale_to_box)
    np.testing.assert_allclose(np.sort(np.asarray(loc_all)[:, 2]), [-100, 100], atol=1e-3)


def test_closest_points_and_normals_on_a_face(box):
    closest, distance, face = closest_points(box, [[10.0, 20.0, 150.0]])
    np.testing.assert_allclose(closest, [[10, 20, 100]], atol=1e-9)
    np.testing.assert_allclose(distance, [50.0])
    corners = box.triangles[np.asarray(face)]
    bary = trimesh.triangles.points_to_barycentric(corners, closest)
    normal = surface_normals(box, face, bary)
    assert normal.shape == (1, 3)
    np.testing.assert_allclose(np.linalg.norm(normal, axis=1), 1.0)
    assert normal[0, 2] > 0.5  # outward, smoothed towards the box's edges by the vertex normals


def test_segments_blocked_stops_at_the_segment_end(box):
    origins = np.array([[0.0, 0.0, 300.0], [0.0, 0.0, 300.0], [0.0, 300.0, 300.0]])
    directions = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, -1.0], [0.0, 0.0, -1.0]])
    lengths = np.array([250.0, 150.0, 1000.0])  # through the top face; short of it; beside the box
    np.testing.assert_array_equal(segments_blocked(box.vertices, box.faces, origins, directions, lengths), [True, False, False])


def test_body_mesh_is_built_once_per_body():
    body = load_default_body()
    assert body_mesh(body) is body_mesh(body)
    assert body_mesh(body) is not body.to_trimesh()
