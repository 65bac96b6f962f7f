"""Off-screen rendering of bodies (body_models.viz)."""
import numpy as np
import pytest

from body_models import viz
from body_models.mesh import BodyModelError, load_default_body
from body_models.skeleton import forward_kinematics


@pytest.fixture(scope="module")
def body():
    return load_default_body()


def test_vertex_colours_follow_groups_and_bands(body):
    colours = viz.vertex_colours(body)
    assert colours.shape == (body.n_vertices, 3) and colours.dtype == np.uint8
    head = viz.group_colours(["head"])[0] * 255
    plain_head = body.group_mask("head") & ~body.vertex_joint_band
    np.testing.assert_allclose(colours[plain_head], np.broadcast_to(np.round(head), (plain_head.sum(), 3)))
    banded = body.group_mask("head") & body.vertex_joint_band
    assert np.all(colours[banded].astype(int).sum(axis=1) < colours[plain_head][0].astype(int).sum())
    assert len({tuple(c) for c in viz.group_colours(body.group_names)}) == body.n_groups  # all distinct


def test_posed_vertices_at_rest_are_the_rest_vertices(body):
    q = np.zeros((2, len(body.skeleton.dof_names)))
    transforms = forward_kinematics(body.skeleton, q)
    np.testing.assert_allclose(viz.posed_vertices(body, transforms[0]), body.vertices, atol=1e-6)
    assert viz.posed_vertices(body, transforms).shape == (2, body.n_vertices, 3)


def test_unknown_view_is_named(body, tmp_path):
    with pytest.raises(BodyModelError, match=r"views: expected names among \['front', .*\], got \['top'\]"):
        viz.render_body(body, tmp_path / "x.png", views=("front", "top"))


@pytest.mark.render
def test_render_posed_body_and_strip(body, tmp_path):
    import matplotlib.image

    q = np.zeros((30, len(body.skeleton.dof_names)))
    q[:, body.skeleton.dof_index("knee_l_flexion")] = np.linspace(0, 1.2, 30)
    transforms = forward_kinematics(body.skeleton, q)
    out = viz.render_body(body, tmp_path / "posed.png", transforms=transforms[-1], views=("left",), window_size=(500, 400))
    image = matplotlib.image.imread(str(out))
    assert image.shape[:2] == (400, 500)
    assert image[..., :3].std() > 0.05  # not a blank picture
    strip = viz.render_pose_strip(body, transforms, tmp_path / "strip.png", n_poses=3, views=("front",), window_size=(600, 300))
    assert matplotlib.image.imread(str(strip)).shape[:2] == (300, 600)
