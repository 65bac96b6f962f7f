"""3D views of layouts (layoutopt.viz): geometry of the views, visibility, renders that show the markers."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from body_models.meshqueries import body_mesh
from layoutopt import viz
from layoutopt.surface import face_groups
from layouts import BACK_THORAX, FRONT_THORAX, small_layout


@pytest.fixture(scope="module")
def layout(body):
    return small_layout(body)


@pytest.fixture(scope="module")
def mesh(body):
    return body_mesh(body)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).filter(lambda d: np.linalg.norm(d) > 1e-2))
def test_view_basis_is_a_right_handed_orthonormal_frame(direction):
    d, right, up = viz.view_basis(direction)
    frame = np.stack([right, up, d])
    np.testing.assert_allclose(frame @ frame.T, np.eye(3), atol=1e-9)
    assert np.linalg.det(frame) == pytest.approx(1.0)
    np.testing.assert_allclose(d, np.asarray(direction) / np.linalg.norm(direction), atol=1e-12)
    # world up stays up in the picture; near a vertical view up is made from a vector of norm
    # down to 1e-6, so its rounding reaches 1e-16 / 1e-6 (hypothesis found -3.1e-12)
    assert up[2] >= -1e-9


def test_projection_is_linear_and_centred():
    focal = np.array([10.0, 20.0, 900.0])
    xy = viz.project_parallel([focal, focal + [0, 0, 50.0], focal + [-30.0, 0, 0]], focal, (0, -1, 0), 2.0, (200, 400))
    np.testing.assert_allclose(xy, [[100, 200], [100, 175], [85, 200]])  # the subject's right is image left


def test_marker_centres_sit_on_the_skin_also_when_enlarged(body, layout):
    centres, radius = viz.marker_display_centres(layout, body, marker_scale=2.0)
    np.testing.assert_allclose(radius, 14.0)
    gap = np.linalg.norm(centres - layout.surface_point, axis=1)
    np.testing.assert_allclose(gap, radius, atol=1e-9)
    np.testing.assert_allclose(viz.marker_world_centres(layout, body), layout.surface_centres_world())
    with pytest.raises(viz.VizError, match=r"marker_scale: expected a positive number, got 0"):
        viz.marker_display_centres(layout, body, marker_scale=0)


def test_the_body_hides_the_back_in_a_front_view(body, layout, mesh):
    centres, radius = viz.marker_display_centres(layout, body)
    front = viz.visible_points(mesh, centres, viz.VIEW_DIRECTIONS["front"], radius=radius)
    back = viz.visible_points(mesh, centres, viz.VIEW_DIRECTIONS["back"], radius=radius)
    assert front[FRONT_THORAX].all() and not front[BACK_THORAX].any()
    assert back[BACK_THORAX].all() and not back[FRONT_THORAX].any()
    # a point buried 20 mm under the skin is never seen
    buried = layout.surface_point[3] - 20.0 * layout.surface_normal[3]
    assert not viz.visible_points(mesh, buried[None], viz.VIEW_DIRECTIONS["front"])[0]


def test_cutaway_removes_the_arm_in_front_of_the_thorax_only(body):
    keep = viz.cutaway_face_mask(body, "thorax", viz.VIEW_DIRECTIONS["left"])
    fg = face_groups(body)
    groups = list(body.group_names)
    assert keep[fg == groups.index("thorax")].all()
    assert not keep[fg == groups.index("upperarm_l")].all()  # the left arm hides the thorax's left side
    assert keep[fg == groups.index("upperarm_r")].all()  # the right arm is behind it
    assert keep[fg == groups.index("head")].all()
    with pytest.raises(viz.VizError, match=r"group: expected one of \['head', .*\], got 'tail'"):
        viz.cutaway_face_mask(body, "tail", (1, 0, 0))


def test_highlight_shapes_reads_worst_cases_and_names_bad_markers(layout):
    worst = [{"kind": "congruence", "markers": ["HEAD1", "HEAD2", "HEAD3", "TRX1", "TRX2", "TRX3"]},
             {"kind": "mirror", "markers": ["TRX1", "TRX2", "TRX3", "TRX4"]},
             ("LTHI1", "LTHI2")]
    shapes = viz.highlight_shapes(layout, worst)
    assert [k for k, _ in shapes] == [0, 1, 2]
    assert [s.tolist() for s in shapes[0][1]] == [[0, 1, 2], [3, 4, 5]]
    assert [s.tolist() for s in shapes[1][1]] == [[3, 4, 5], [3, 6]]
    assert [s.tolist() for s in shapes[2][1]] == [[7, 8]]
    with pytest.raises(viz.VizError, match=r"highlight_pairs\[0\]: expected marker names of the layout, got unknown \['XX1'\]"):
        viz.highlight_shapes(layout, [["XX1", "HEAD1", "HEAD2"]])


def test_unknown_view_is_named(body, layout):
    with pytest.raises(viz.VizError, match=r"views: expected names among \['front', .*\], got \['top'\]"):
        viz.render_layout_views(body, layout, None, views=("front", "top"))


def _pixel_colour_error(view, layout, index):
    colours = viz._layout_colours(layout)[layout.marker_group] * 255
    xy = np.round(view.marker_xy[index]).astype(int)
    return np.linalg.norm(view.image[xy[:, 1], xy[:, 0]].astype(float) - colours[index], axis=1)


@pytest.mark.render
def test_views_show_the_markers_where_they_project(body, layout, tmp_path):
    views = viz.render_layout_views(body, layout, tmp_path / "views.png", window_size=(300, 700), marker_scale=2.0)
    assert [v.name for v in views] == ["front", "back", "left", "right"]
    assert len({v.mm_per_px for v in views}) == 1 and all(v.image.shape == (700, 300, 3) for v in views)
    front, back = views[0], views[1]
    assert front.marker_visible[FRONT_THORAX].all() and not front.marker_visible[BACK_THORAX].any()
    # the marker's own colour is drawn where its centre projects (lighting shifts it a little)
    assert (_pixel_colour_error(front, layout, FRONT_THORAX) < 90).all()
    assert (_pixel_colour_error(back, layout, BACK_THORAX) < 90).all()
    assert (tmp_path / "views.png").stat().st_size > 10_000


@pytest.mark.render
def test_group_close_ups_see_every_marker_of_the_group(body, layout):
    views = viz.render_group_views(body, layout, "thorax", n_views=2, height_px=300)
    assert len(views) == 2 and {v.group for v in views} == {"thorax"}
    assert {v.name for v in views} == {"front", "back"}  # markers on the chest and on the back
    seen = np.zeros(layout.n_markers, dtype=bool)
    for v in views:
        assert not v.marker_visible[layout.marker_group != 1].any()
        seen |= v.marker_visible
    assert seen[layout.marker_group == 1].all()
    with pytest.raises(viz.VizError, match=r"group: expected one of \['head', 'thorax', 'thigh_l'\], got 'pelvis'"):
        viz.render_group_views(body, layout, "pelvis")


@pytest.mark.render
def test_3d_plot_draws_highlights_and_numbers(body, layout):
    worst = [{"kind": "congruence", "markers": ["TRX1", "TRX2", "TRX3", "TRX2", "TRX3", "TRX4"]}]
    plotter = viz.plot_layout_3d(body, layout, highlight_pairs=worst, off_screen=True, window_size=(300, 400),
                                 view="left")
    plain = viz.plot_layout_3d(body, layout, off_screen=True, window_size=(300, 400), view="left")
    try:
        assert {"body", "markers", "halo0", "worst0_0", "worst0_1", "edges0_0"} <= set(plotter.actors)
        assert any(name.startswith("numbers") for name in plotter.actors)
        image = plotter.screenshot(return_img=True)
        assert image.shape[:2] == (400, 300)

        def magenta(rgb):
            rgb = rgb[..., :3].astype(int)
            return int(((rgb[..., 0] > 150) & (rgb[..., 2] > 150) & (rgb[..., 1] < 110)).sum())

        assert magenta(image) > 30  # the highlighted triangles show through the see-through body
        assert magenta(plain.screenshot(return_img=True)) == 0
    finally:
        plotter.close()
        plain.close()


def test_notebook_backend_is_static_off_screen(monkeypatch):
    pv = pytest.importorskip("pyvista")
    monkeypatch.setattr(pv, "OFF_SCREEN", True)
    before = pv.global_theme.jupyter_backend
    try:
        assert viz.use_notebook_backend() == "static"
    finally:
        pv.set_jupyter_backend(before)


def test_layouts_without_surface_records_are_placed_with_the_body(body, layout, mesh):
    import dataclasses

    bare = dataclasses.replace(layout, surface_face=None, surface_barycentric=None, surface_point=None,
                               surface_normal=None, surface_offset_mm=None)
    np.testing.assert_allclose(viz.marker_world_centres(bare, body), layout.surface_centres_world(), atol=1e-6)
    centres, radius = viz.marker_display_centres(bare, body)
    front = viz.visible_points(mesh, centres, viz.VIEW_DIRECTIONS["front"], radius=radius)
    assert front[FRONT_THORAX].all() and not front[BACK_THORAX].any()
    quality, _, partly = viz._group_view_quality(mesh, body, bare, "thorax", ["front", "back"], marker_scale=1.0)
    assert quality.shape == partly.shape == (2, 4) and (quality.max(axis=0) > 0).all()
