"""Tests of labeler.simulation and labeler.cameras: placing markers, simulating camera output."""
from __future__ import annotations

import sys
from types import SimpleNamespace

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from body_models.mesh import Body
from body_models.skinning import skin_points
from labeler.cameras import CameraRing, OccluderMesh, SimulationError, cluster_mesh, count_seeing_cameras
from labeler.markerset import markerset_from_positions
from labeler.simulation import (
    Observations,
    PlacedMarkers,
    place_markers,
    simulate_from_transforms,
    simulate_observations,
)

# --------------------------------------------------------------------------- a two-box body

PELVIS_Z = 900.0  # pelvis origin; the pelvis box spans z 850..1050
HIP = np.array([0.0, 0.0, 820.0])  # thigh origin; the thigh box spans z 420..800


def _rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _transform(rotation, translation):
    x = np.eye(4)
    x[:3, :3] = rotation
    x[:3, 3] = translation
    return x


def _box(extents, centre, subdivisions=2):
    box = trimesh.creation.box(extents=extents)
    for _ in range(subdivisions):
        box = box.subdivide()
    box.apply_translation(centre)
    return box


def _box_body():
    """A pelvis box over a thigh box, each weighted rigidly to its segment."""
    pelvis = _box((300, 200, 200), (0, 0, 950))
    thigh = _box((160, 160, 380), (0, 0, 610))
    vertices = np.concatenate([pelvis.vertices, thigh.vertices])
    faces = np.concatenate([pelvis.faces, thigh.faces + len(pelvis.vertices)])
    segment = np.r_[np.zeros(len(pelvis.vertices), int), np.ones(len(thigh.vertices), int)]
    skin_index = np.zeros((len(vertices), 4), dtype=np.int64)
    skin_index[:, 0] = segment
    skin_weight = np.zeros((len(vertices), 4))
    skin_weight[:, 0] = 1.0
    # thigh frame: z down the bone, y anterior (-Y world), x = y cross z
    rest = np.stack([_transform(np.eye(3), (0, 0, PELVIS_Z)), _transform(np.diag([1.0, -1.0, -1.0]), HIP)])
    skeleton = SimpleNamespace(segment_names=("pelvis", "thigh_l"), segment_parents=np.array([-1, 0]), rest_transforms=rest)
    return Body(
        vertices=vertices,
        faces=faces,
        skeleton=skeleton,
        group_names=("pelvis", "thigh_l"),
        vertex_group=segment,
        vertex_joint_band=np.zeros(len(vertices), dtype=bool),
        skin_index=skin_index,
        skin_weight=skin_weight,
        height_mm=1050.0,
        source="test: two boxes",
    )


def _box_motion(n_frames, rate_hz=100.0):
    """Pelvis walking along -Y and turning; thigh swinging about the hip."""
    body = _box_body()
    rest = body.skeleton.rest_transforms
    t = np.arange(n_frames) / rate_hz
    out = np.empty((n_frames, 2, 4, 4))
    for i, ti in enumerate(t):
        pelvis = _transform(_rot_z(0.3 * np.sin(ti)), (20 * ti, -1000 * ti, PELVIS_Z + 10 * np.sin(6 * ti)))
        hip_local = np.linalg.inv(rest[0]) @ rest[1]  # thigh frame in the pelvis frame, at rest
        out[i, 0] = pelvis
        out[i, 1] = pelvis @ hip_local @ _transform(_rot_x(0.6 * np.sin(2 * np.pi * ti)), (0, 0, 0))
    return out


def _box_markers():
    """Markers on the skin of the boxes, in group frames (positions given on the skin)."""
    body = _box_body()
    rest = body.skeleton.rest_transforms
    world = {
        # away from the box edges, where the smooth normals of a box bend
        "pelvis": [[-60, -100, 980], [50, -100, 920], [150, 20, 950], [0, 100, 960]],
        "thigh_l": [[-30, -80, 700], [20, -80, 560], [80, 20, 650], [-80, 0, 600], [0, 80, 620]],
    }
    names, groups, positions = [], {}, []
    for gi, (group, pts) in enumerate(world.items()):
        inv = np.linalg.inv(rest[gi])
        groups[group] = []
        for j, p in enumerate(pts):
            name = f"{group}{j}"
            names.append(name)
            groups[group].append(name)
            positions.append((inv @ np.r_[p, 1.0])[:3])
    return markerset_from_positions(names, groups, positions)


@pytest.fixture(scope="module")
def box_body():
    return _box_body()


@pytest.fixture(scope="module")
def box_placed(box_body):
    return place_markers(box_body, _box_markers())


def _quiet(**kw):
    """Simulation options with every effect off, updated by kw."""
    opts = dict(rate_hz=100.0, noise_mm=0.0, sta_mm=0.0, dropout=0.0, cameras=None, ghosts=0, shuffle=False, rng=0)
    opts.update(kw)
    return opts


# --------------------------------------------------------------------------- placing markers


def test_markers_on_the_skin_sit_one_radius_off_it(box_body, box_placed):
    p = box_placed.rest_positions
    # pelvis0 was on the front face (y = -100): centre 7 mm in front of it, normal -Y
    assert np.allclose(p[0], [-60, -107, 980], atol=1e-6)
    assert np.allclose(box_placed.normals[0], [0, -1, 0], atol=1e-6)
    # thigh_l2 on the +X face of the thigh (x = 80)
    assert np.allclose(p[6], [87, 20, 650], atol=1e-6)
    assert box_placed.segment_index.tolist() == [0, 0, 0, 0, 1, 1, 1, 1, 1]
    assert np.allclose(box_placed.skin_weight.sum(axis=1), 1.0)


def test_marker_given_as_a_centre_off_the_skin_is_kept(box_body):
    rest = box_body.skeleton.rest_transforms
    world = np.array([[0, -130, 950], [50, -100, 950], [-50, -100, 1000]])  # the first 30 mm off the front face
    local = (np.linalg.inv(rest[0]) @ np.c_[world, np.ones(3)].T).T[:, :3]
    placed = place_markers(box_body, markerset_from_positions(list("abc"), {"pelvis": list("abc")}, local), marker_radius_mm=5)
    assert np.allclose(placed.rest_positions[0], world[0], atol=1e-9)
    assert np.allclose(placed.rest_positions[1], [50, -105, 950], atol=1e-6)


def test_rigid_skinning_weights_the_group_segment_only(box_body):
    placed = place_markers(box_body, _box_markers(), skinning="rigid")
    assert isinstance(placed, PlacedMarkers) and placed.names[0] == "pelvis0"
    assert placed.skin_index[:, 0].tolist() == placed.segment_index.tolist()
    assert np.all(placed.skin_weight[:, 0] == 1.0)
    assert np.all(placed.skin_index[:, 1:] == -1) and np.all(placed.skin_weight[:, 1:] == 0)
    np.testing.assert_array_equal(placed.segment_weight, 1.0)


def test_place_markers_refuses_unknown_groups_and_options(box_body):
    ms = markerset_from_positions(list("abc"), {"wing": list("abc")}, np.eye(3) * 50)
    with pytest.raises(SimulationError, match=r"place_markers\(markerset\) group: expected a group of the body.*got 'wing'"):
        place_markers(box_body, ms)
    with pytest.raises(SimulationError, match=r"skinning.*'surface' or 'rigid', got 'soft'"):
        place_markers(box_body, _box_markers(), skinning="soft")
    with pytest.raises(SimulationError, match=r"marker_radius_mm.*got -1"):
        place_markers(box_body, _box_markers(), marker_radius_mm=-1)


# --------------------------------------------------------------------------- the simulation itself


def test_rest_pose_without_effects_reproduces_the_placed_positions(box_body, box_placed):
    rest = np.broadcast_to(box_body.skeleton.rest_transforms, (4, 2, 4, 4))
    obs = simulate_from_transforms(box_body, box_placed, rest, **_quiet())
    assert isinstance(obs, Observations)
    assert obs.points.shape == (4, box_placed.n_markers, 3)
    np.testing.assert_allclose(obs.points, np.broadcast_to(box_placed.rest_positions, obs.points.shape), atol=1e-9)
    assert obs.true_labels.tolist() == [list(range(box_placed.n_markers))] * 4
    assert obs.visible.all() and not obs.occluded.any()
    assert obs.rate_hz == 100.0


def test_a_rigidly_weighted_marker_follows_its_segment(box_body, box_placed):
    x = _box_motion(50)
    rest = box_body.skeleton.rest_transforms
    obs = simulate_from_transforms(box_body, box_placed, x, **_quiet())
    for m in range(box_placed.n_markers):
        s = box_placed.segment_index[m]
        local = np.linalg.inv(rest[s]) @ np.r_[box_placed.rest_positions[m], 1.0]
        expected = np.einsum("tij,j->ti", x[:, s], local)[:, :3]
        np.testing.assert_allclose(obs.true_positions[:, m], expected, atol=1e-9)
    np.testing.assert_allclose(obs.points, obs.true_positions, atol=1e-9)


@pytest.mark.parametrize("rate", [0.05, 0.2, 0.5])
def test_dropout_rate_and_bursts(box_body, box_placed, rate):
    x = np.broadcast_to(box_body.skeleton.rest_transforms, (6000, 2, 4, 4))
    obs = simulate_from_transforms(box_body, box_placed, x, **_quiet(dropout=rate, rng=1))
    missing = ~obs.visible
    assert abs(missing.mean() - rate) < 0.03 + 0.1 * rate
    # mean burst (run of missing frames) length: within the requested range of means, well above 1
    runs = []
    for m in range(missing.shape[1]):
        edges = np.diff(np.r_[0, missing[:, m].astype(int), 0])
        runs.extend(np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1))
    assert 3 <= np.mean(runs) <= 15
    # a dropped marker is simply absent: as many points as visible markers
    assert np.array_equal(np.sum(~np.isnan(obs.points[..., 0]), axis=1), obs.visible.sum(axis=1))


def test_dropout_rate_holds_when_bursts_are_too_short_for_it(box_body, box_placed):
    x = np.broadcast_to(box_body.skeleton.rest_transforms, (4000, 2, 4, 4))
    obs = simulate_from_transforms(box_body, box_placed, x, **_quiet(dropout=0.95, burst_frames=(1, 2), rng=2))
    assert abs((~obs.visible).mean() - 0.95) < 0.02


def test_noise_std_is_noise_mm(box_body, box_placed):
    x = _box_motion(600)
    obs = simulate_from_transforms(box_body, box_placed, x, **_quiet(noise_mm=2.0))
    err = obs.points - obs.true_positions
    assert abs(err.std() - 2.0) < 0.05
    assert abs(err.mean()) < 0.05


def test_soft_tissue_artifact_size_smoothness_and_thigh(box_body, box_placed):
    x = _box_motion(400)
    obs = simulate_from_transforms(box_body, box_placed, x, **_quiet(sta_mm=5.0))
    rigid = simulate_from_transforms(box_body, box_placed, x, **_quiet())
    disp = obs.true_positions - rigid.true_positions
    rms = np.sqrt(np.mean(np.sum(disp**2, axis=2), axis=0))
    assert np.median(rms) == pytest.approx(5.0, rel=1e-6)
    thigh = box_placed.segment_index == 1
    assert rms[thigh].mean() > 1.5 * rms[~thigh].mean()
    # smooth: the frame-to-frame change is a small part of the displacement
    step = np.linalg.norm(np.diff(disp, axis=0), axis=2)
    assert step.max() < 0.2 * rms.max()


def test_soft_tissue_artifact_has_no_jump_when_a_joint_passes_180_degrees(box_body, box_placed):
    # the thigh turns steadily about the hip through a whole circle: its rotation vector flips by
    # 2 pi at 180 degrees, the skin must not
    n = 400
    x = _box_motion(n)
    rest = box_body.skeleton.rest_transforms
    hip_local = np.linalg.inv(rest[0]) @ rest[1]
    for i, a in enumerate(np.linspace(0.0, 2 * np.pi, n)):
        x[i, 1] = x[i, 0] @ hip_local @ _transform(_rot_x(a), (0, 0, 0))
    obs = simulate_from_transforms(box_body, box_placed, x, **_quiet(sta_mm=5.0))
    rigid = simulate_from_transforms(box_body, box_placed, x, **_quiet())
    disp = obs.true_positions - rigid.true_positions
    step = np.linalg.norm(np.diff(disp, axis=0), axis=2)
    rms = np.sqrt(np.mean(np.sum(disp**2, axis=2), axis=0))
    assert step.max() < 0.2 * rms.max()


def test_later_frames_of_a_recording_keep_its_skin_motion(box_body, box_placed):
    x = _box_motion(300)
    whole = simulate_from_transforms(box_body, box_placed, x, **_quiet(sta_mm=5.0, rng=4))
    later = simulate_from_transforms(box_body, box_placed, x, **_quiet(sta_mm=5.0, rng=4, dropout=0.3),
                                     deliver_from=200)
    assert later.points.shape[0] == 100
    np.testing.assert_array_equal(later.true_positions, whole.true_positions[200:])
    # alone, the same 100 frames get a skin motion scaled over them only
    alone = simulate_from_transforms(box_body, box_placed, x[200:], **_quiet(sta_mm=5.0, rng=4))
    assert not np.allclose(alone.true_positions, later.true_positions)
    with pytest.raises(SimulationError, match="deliver_from"):
        simulate_from_transforms(box_body, box_placed, x, **_quiet(), deliver_from=300)


def test_ghosts_inside_are_inside_and_strays_in_the_volume(box_body, box_placed):
    x = _box_motion(40)
    obs = simulate_from_transforms(box_body, box_placed, x, **_quiet(ghosts=4, ghosts_inside_fraction=1.0, shuffle=True))
    verts = np.asarray(box_body.vertices)
    posed = skin_points(x, box_body.skeleton.rest_transforms, verts, box_body.skin_index, box_body.skin_weight)
    n_ghosts = 0
    for t in range(len(x)):
        ghost = obs.points[t][(obs.true_labels[t] == -1) & ~np.isnan(obs.points[t, :, 0])]
        n_ghosts += len(ghost)
        if len(ghost):
            assert trimesh.Trimesh(posed[t], box_body.faces, process=False).contains(ghost).all()
    assert 100 < n_ghosts < 220  # Poisson(4) over 40 frames
    stray = simulate_from_transforms(box_body, box_placed, x, **_quiet(ghosts=4, ghosts_inside_fraction=0.0))
    pts = stray.points[(stray.true_labels == -1) & ~np.isnan(stray.points[..., 0])]
    assert len(pts) > 100
    assert pts[:, 2].min() >= 0 and pts[:, 2].max() <= 2500
    assert np.mean(pts[:, 2] <= 20) > 0.3  # about half near the floor


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), dropout=st.sampled_from([0.0, 0.3]), ghosts=st.sampled_from([0.0, 3.0]))
def test_shuffling_keeps_the_truth_consistent(seed, dropout, ghosts):
    body, placed = _box_body(), place_markers(_box_body(), _box_markers())
    x = _box_motion(12)
    kw = _quiet(dropout=dropout, ghosts=ghosts, rng=seed)
    kw.pop("shuffle")
    shuffled = simulate_from_transforms(body, placed, x, shuffle=True, **kw)
    ordered = simulate_from_transforms(body, placed, x, shuffle=False, **kw)
    assert np.array_equal(shuffled.visible, ordered.visible)
    for t in range(len(x)):
        lab, pts = shuffled.true_labels[t], shuffled.points[t]
        real = shuffled.point_mask[t]
        assert np.array_equal(real, ~np.isnan(pts).any(axis=1))
        assert np.all(real[: real.sum()])  # padding comes last
        assert np.all(lab[~real] == -1)
        marker = lab >= 0
        np.testing.assert_allclose(pts[marker], shuffled.true_positions[t, lab[marker]], atol=1e-9)
        assert sorted(lab[marker]) == np.flatnonzero(shuffled.visible[t]).tolist()
        # the same set of points as unshuffled
        a = pts[real][np.lexsort(pts[real].T)]
        b = ordered.points[t][real][np.lexsort(ordered.points[t][real].T)]
        np.testing.assert_array_equal(a, b)


def test_occlusion_hides_the_back_from_a_front_camera(box_body, box_placed):
    rest = np.broadcast_to(box_body.skeleton.rest_transforms, (3, 2, 4, 4))
    front = CameraRing(n=1, radius_mm=4000, heights_mm=(900,))  # on -Y, facing the body's front
    obs = simulate_from_transforms(box_body, box_placed, rest, **_quiet(cameras=front, min_cameras=1))
    normals_y = box_placed.normals[:, 1]
    assert np.all(obs.visible[:, normals_y < -0.9])  # front faces seen
    assert not np.any(obs.visible[:, normals_y > 0.9])  # back faces hidden
    assert not np.any(obs.visible[:, np.abs(box_placed.normals[:, 0]) > 0.9])  # side faces: 90 deg > 80 deg
    ring = simulate_from_transforms(box_body, box_placed, rest, **_quiet(cameras=8, min_cameras=2))
    assert ring.visible.all()


def test_occlusion_by_another_part_of_the_body(box_body):
    """A marker on the top of the thigh box, under the pelvis box, is hidden from a high front camera."""
    rest = box_body.skeleton.rest_transforms
    world = np.array([[0.0, 0.0, 800.0], [30.0, -80.0, 700.0], [-30.0, -80.0, 560.0]])
    local = (np.linalg.inv(rest[1]) @ np.c_[world, np.ones(3)].T).T[:, :3]
    placed = place_markers(box_body, markerset_from_positions(list("abc"), {"thigh_l": list("abc")}, local))
    assert np.allclose(placed.normals[0], [0, 0, 1], atol=1e-6)
    high = CameraRing(n=1, radius_mm=3000, heights_mm=(3000,), centre_xy_mm=(0, 0))
    obs = simulate_from_transforms(box_body, placed, rest[None], **_quiet(cameras=high, min_cameras=1))
    assert obs.visible[0].tolist() == [False, True, True]
    assert obs.occluded[0].tolist() == [True, False, False]


def test_occlusion_every_n_frames_interpolates(box_body, box_placed):
    x = _box_motion(60)
    kw = _quiet(cameras=CameraRing(n=3), min_cameras=2)
    every1 = simulate_from_transforms(box_body, box_placed, x, occlusion_every=1, **kw)
    every4 = simulate_from_transforms(box_body, box_placed, x, occlusion_every=4, **kw)
    assert np.array_equal(every1.occluded[::4], every4.occluded[::4])
    assert np.mean(every1.occluded == every4.occluded) > 0.95


def test_same_seed_same_result_and_no_global_rng(box_body, box_placed):
    x = _box_motion(30)
    kw = dict(rate_hz=100.0, noise_mm=1.0, sta_mm=4.0, dropout=0.2, cameras=4, ghosts=3)
    state = np.random.get_state()[1].copy()
    a = simulate_from_transforms(box_body, box_placed, x, rng=7, **kw)
    b = simulate_from_transforms(box_body, box_placed, x, rng=np.random.default_rng(7), **kw)
    c = simulate_from_transforms(box_body, box_placed, x, rng=8, **kw)
    assert np.array_equal(np.random.get_state()[1], state)
    for field in ("points", "true_labels", "true_positions", "visible", "occluded"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    assert not np.array_equal(a.true_positions, c.true_positions)
    # switching ghosts off leaves the markers' own randomness unchanged
    d = simulate_from_transforms(box_body, box_placed, x, rng=7, **{**kw, "ghosts": 0})
    np.testing.assert_array_equal(a.true_positions, d.true_positions)
    np.testing.assert_array_equal(a.visible, d.visible)


def test_a_reused_occlusion_mask_gives_the_same_answers(box_body, box_placed):
    # occlusion depends on the motion, the markers and the cameras, not on noise, soft tissue or dropout
    x = _box_motion(30)
    kw = dict(rate_hz=100.0, noise_mm=1.0, sta_mm=4.0, dropout=0.2, cameras=4, ghosts=3, rng=7)
    first = simulate_from_transforms(box_body, box_placed, x, **kw)
    assert first.occluded.any()
    again = simulate_from_transforms(box_body, box_placed, x, occluded=first.occluded, **kw)
    for field in ("points", "true_labels", "true_positions", "visible", "occluded"):
        np.testing.assert_array_equal(getattr(first, field), getattr(again, field))
    harsher = {**kw, "sta_mm": 8.0, "dropout": 0.3}
    np.testing.assert_array_equal(simulate_from_transforms(box_body, box_placed, x, **harsher).visible,
                                  simulate_from_transforms(box_body, box_placed, x, occluded=first.occluded,
                                                           **harsher).visible)
    with pytest.raises(SimulationError, match=r"occluded: expected a bool array of shape \(30, 9\)"):
        simulate_from_transforms(box_body, box_placed, x, occluded=first.occluded[:5], **kw)


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"dropout": 1.5}, r"dropout: expected a finite number in \[0.0, 1.0\], got 1.5"),
        ({"noise_mm": float("nan")}, r"noise_mm: expected a finite number"),
        ({"cameras": "eight"}, r"cameras: expected a CameraRing, a camera count >= 0 or None, got 'eight'"),
        ({"cameras": 2, "min_cameras": 3}, r"min_cameras: expected at most the number of cameras \(2\), got 3"),
        ({"burst_frames": (0, 4)}, r"burst_frames: expected \(low, high\)"),
        ({"occlusion_every": 0}, r"occlusion_every: expected an int >= 1, got 0"),
        ({"rng": "seed"}, r"rng: expected a numpy Generator, an int seed or None, got str"),
    ],
)
def test_bad_options_are_refused(box_body, box_placed, kw, match):
    x = _box_motion(3)
    with pytest.raises(SimulationError, match=match):
        simulate_from_transforms(box_body, box_placed, x, **{**_quiet(), **kw})


def test_bad_transforms_are_refused(box_body, box_placed):
    with pytest.raises(SimulationError, match=r"transforms: expected shape \(T, 2, 4, 4\) with T >= 1, got shape \(3, 4, 4\)"):
        simulate_from_transforms(box_body, box_placed, np.zeros((3, 4, 4)), rate_hz=100)


# --------------------------------------------------------------------------- cameras


def test_camera_ring_layout_and_validation():
    ring = CameraRing(n=8, radius_mm=4000, heights_mm=(2000, 800))
    pos = ring.positions_mm(centre_xy_mm=(100, 200))
    assert pos.shape == (8, 3)
    np.testing.assert_allclose(np.linalg.norm(pos[:, :2] - [100, 200], axis=1), 4000)
    assert pos[:, 2].tolist() == [2000, 800] * 4
    np.testing.assert_allclose(pos[0], [100, -3800, 2000], atol=1e-9)
    with pytest.raises(SimulationError, match=r"CameraRing.n: expected an int >= 1, got 0"):
        CameraRing(n=0)
    with pytest.raises(SimulationError, match=r"CameraRing.radius_mm: expected a finite number > 0"):
        CameraRing(radius_mm=-5)


def test_cluster_mesh_decimates_without_merging_labels():
    a = _box((100, 100, 100), (0, 0, 0), subdivisions=3)
    b = _box((100, 100, 100), (0, 0, 101), subdivisions=3)  # touching a, 1 mm apart
    v = np.concatenate([a.vertices, b.vertices])
    f = np.concatenate([a.faces, b.faces + len(a.vertices)])
    label = np.r_[np.zeros(len(a.vertices), int), np.ones(len(b.vertices), int)]
    occ = cluster_mesh(v, f, label, cell_mm=30)
    assert isinstance(occ, OccluderMesh)
    assert 0 < occ.n_faces < len(f) / 4
    face_label = label[occ.vertex_index][occ.faces]
    assert np.all(face_label == face_label[:, :1])
    unlabelled = cluster_mesh(v, f, None, cell_mm=30)
    ul = label[unlabelled.vertex_index][unlabelled.faces]
    assert np.any(ul != ul[:, :1])  # without labels the boxes would be welded
    assert cluster_mesh(v, f, label, cell_mm=0).n_faces == len(f)
    with pytest.raises(SimulationError, match=r"cluster_mesh\(faces\): expected shape \(F, 3\) int"):
        cluster_mesh(v, f.astype(float))


def _wall_scene():
    """A sphere with points 7 mm off it, a wall in front of it, and six cameras (one behind the wall)."""
    rng = np.random.default_rng(3)
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=100)
    blocker = trimesh.creation.box(extents=(300, 40, 300))
    blocker.apply_translation((0, -250, 0))
    scene = trimesh.util.concatenate([mesh, blocker])
    pts = mesh.sample(60, seed=1)
    nrm = pts / np.linalg.norm(pts, axis=1, keepdims=True)
    pts = pts + 7 * nrm
    cams = np.r_[rng.normal(size=(5, 3)), [[0.1, -1.0, 0.2]]]
    cams = 3000 * cams / np.linalg.norm(cams, axis=1, keepdims=True)
    return scene, pts, nrm, cams


def test_count_seeing_cameras_matches_a_naive_ray_cast():
    scene, pts, nrm, cams = _wall_scene()
    fast = count_seeing_cameras(scene.vertices, scene.faces, pts, nrm, cams, ray_offset_mm=2)
    naive = np.zeros(len(pts), int)
    facing = np.zeros(len(pts), int)
    ray = trimesh.ray.ray_triangle.RayMeshIntersector(scene)  # trimesh's pure-numpy ray cast
    for i in range(len(pts)):
        o = pts[i] + 2 * nrm[i]
        for c in cams:
            d = c - o
            if np.dot(d, nrm[i]) < np.cos(np.radians(80)) * np.linalg.norm(d):
                continue
            facing[i] += 1
            naive[i] += not ray.intersects_any([o], [d / np.linalg.norm(d)])[0]
    assert naive.sum() < facing.sum()  # the wall hides some points that face a camera
    assert fast.tolist() == naive.tolist()


def test_count_seeing_cameras_without_embree(monkeypatch):
    scene, pts, nrm, cams = _wall_scene()
    fast = count_seeing_cameras(scene.vertices, scene.faces, pts, nrm, cams, ray_offset_mm=2)
    for name in ("embreex", "embreex.rtcore_scene", "embreex.mesh_construction"):
        monkeypatch.setitem(sys.modules, name, None)  # import of embreex fails
    slow = count_seeing_cameras(scene.vertices, scene.faces, pts, nrm, cams, ray_offset_mm=2)
    assert slow.tolist() == fast.tolist()
    assert 0 < fast.sum() < len(pts) * len(cams)


# --------------------------------------------------------------------------- the default body


@pytest.fixture(scope="module")
def default_body():
    from body_models.mesh import load_default_body

    return load_default_body()


def _default_markerset(body):
    """Four markers per group on the skin: the most anterior, posterior, left and right vertex at mid-segment."""
    rest = body.skeleton.rest_transforms
    names, groups, positions = [], {}, []
    for gi, group in enumerate(body.group_names):
        inv = np.linalg.inv(rest[body.group_segment[gi]])
        vid = np.flatnonzero((body.vertex_group == gi) & ~body.vertex_joint_band)
        local = (inv[:3, :3] @ body.vertices[vid].T).T + inv[:3, 3]
        mid = np.abs(local[:, 2] - np.median(local[:, 2])) < 0.15 * np.ptp(local[:, 2])
        local = local[mid]
        groups[group] = []
        for j, pick in enumerate((np.argmax(local[:, 1]), np.argmin(local[:, 1]), np.argmax(local[:, 0]), np.argmin(local[:, 0]))):
            names.append(f"{group}{j}")
            groups[group].append(names[-1])
            positions.append(local[pick])
    return markerset_from_positions(names, groups, positions)


@pytest.fixture(scope="module")
def default_setup(default_body):
    from body_models.motion import synthetic_motion

    ms = _default_markerset(default_body)
    placed = place_markers(default_body, ms)
    walk = synthetic_motion("walk", default_body.skeleton, duration_s=1.5, rate_hz=60.0, rng=0)
    return ms, placed, walk


def test_default_body_rest_pose_reproduces_the_placed_positions(default_body, default_setup):
    ms, placed, _ = default_setup
    assert placed.n_markers == 44
    assert np.all((placed.segment_weight > 0) & (placed.segment_weight <= 1 + 1e-12))
    assert np.median(placed.segment_weight) > 0.9  # mid-segment markers move mostly with their segment
    rest = default_body.skeleton.rest_transforms[None]
    obs = simulate_from_transforms(default_body, placed, rest, **_quiet())
    np.testing.assert_allclose(obs.points[0], placed.rest_positions, atol=1e-9)
    # every centre is one marker radius (7 mm) off the skin
    closest, dist, _ = trimesh.proximity.closest_point(default_body.to_trimesh(), placed.rest_positions)
    np.testing.assert_allclose(dist, 7.0, atol=0.5)


def test_default_body_walk_with_every_effect(default_body, default_setup):
    ms, placed, walk = default_setup
    obs = simulate_observations(
        default_body, placed, walk, noise_mm=1, sta_mm=5, dropout=0.1, ghosts=4, cameras=8, frames=60, rng=0
    )
    assert obs.true_positions.shape == (60, 44, 3) and obs.rate_hz == 60.0
    assert 0.1 <= 1 - obs.visible.mean() < 0.5
    assert obs.occluded.mean() < 0.3
    real = ~np.isnan(obs.points[..., 0])
    marker = obs.true_labels >= 0
    err = obs.points[marker] - obs.true_positions[np.nonzero(marker)[0], obs.true_labels[marker]]
    assert 0.8 < err.std() < 1.2
    assert 2.0 < np.sum(real & ~marker) / 60 < 6.0
    index = simulate_observations(default_body, placed, walk, frames=np.array([5, 6]), cameras=None, rng=0)
    first = simulate_observations(default_body, placed, walk, frames=7, cameras=None, rng=0)
    np.testing.assert_allclose(index.true_positions, first.true_positions[5:7], atol=1e-9)
    with pytest.raises(SimulationError, match=r"frames: expected a frame count in 1..90 \(the motion's length\), got 91"):
        simulate_observations(default_body, placed, walk, frames=91)


def test_default_body_rigid_markers_follow_their_segment(default_body, default_setup):
    from body_models.skeleton import forward_kinematics

    ms, _, walk = default_setup
    placed = place_markers(default_body, ms, skinning="rigid")
    obs = simulate_observations(default_body, placed, walk, cameras=None, frames=20, rng=0)
    x = forward_kinematics(default_body.skeleton, walk.q[:20])
    rest = default_body.skeleton.rest_transforms
    seg = placed.segment_index
    local = np.einsum("mij,mj->mi", np.linalg.inv(rest[seg]), np.c_[placed.rest_positions, np.ones(len(seg))])
    expected = np.einsum("tmij,mj->tmi", x[:, seg], local)[..., :3]
    np.testing.assert_allclose(obs.true_positions, expected, atol=1e-6)


def test_default_body_soft_tissue_larger_on_the_thigh_than_the_head(default_body, default_setup):
    ms, placed, walk = default_setup
    kw = dict(cameras=None, shuffle=False, rng=3)
    moved = simulate_observations(default_body, placed, walk, sta_mm=6.0, **kw)
    rigid = simulate_observations(default_body, placed, walk, **kw)
    disp = moved.true_positions - rigid.true_positions
    rms = np.sqrt(np.mean(np.sum(disp**2, axis=2), axis=0))
    assert np.median(rms) == pytest.approx(6.0, rel=1e-6)
    group = np.asarray(ms.marker_group)
    thigh = np.isin(group, [ms.group_index("thigh_l"), ms.group_index("thigh_r")])
    head = group == ms.group_index("head")
    assert rms[thigh].mean() > 3 * rms[head].mean()
    assert 4.0 < rms[thigh].mean() < 25.0  # thigh skin markers: a few mm to a couple of cm


def test_default_body_back_is_hidden_from_a_front_camera(default_body, default_setup):
    ms, placed, _ = default_setup
    thorax = ms.group_members("thorax")
    back = thorax[np.argmax(placed.normals[thorax, 1])]  # normal towards +Y: the back
    chest = thorax[np.argmin(placed.normals[thorax, 1])]
    assert placed.normals[back, 1] > 0.8 and placed.normals[chest, 1] < -0.8
    front = CameraRing(n=1, radius_mm=4000, heights_mm=(1300,))
    obs = simulate_from_transforms(
        default_body, placed, default_body.skeleton.rest_transforms[None], **_quiet(cameras=front, min_cameras=1)
    )
    assert obs.occluded[0, back] and not obs.occluded[0, chest]
    # the left flank faces a camera on the left, but the left arm (rest A-pose) hides it
    flank = thorax[np.argmax(placed.normals[thorax, 0])]
    assert placed.normals[flank, 0] > 0.9
    left = CameraRing(n=1, radius_mm=4000, heights_mm=(placed.rest_positions[flank, 2],), azimuth_rad=0.0)
    obs = simulate_from_transforms(
        default_body, placed, default_body.skeleton.rest_transforms[None], **_quiet(cameras=left, min_cameras=1)
    )
    assert obs.occluded[0, flank]
    lateral = ms.group_members("thigh_l")[np.argmax(placed.normals[ms.group_members("thigh_l"), 0])]
    assert not obs.occluded[0, lateral]  # the outside of the left thigh is seen from the left
    # a camera behind the body sees it the other way round
    behind = CameraRing(n=1, radius_mm=4000, heights_mm=(1300,), azimuth_rad=np.pi / 2)
    obs = simulate_from_transforms(
        default_body, placed, default_body.skeleton.rest_transforms[None], **_quiet(cameras=behind, min_cameras=1)
    )
    assert not obs.occluded[0, back] and obs.occluded[0, chest]


def test_default_body_ghosts_inside_the_posed_body(default_body, default_setup):
    ms, placed, walk = default_setup
    frames = np.arange(0, 90, 15)
    obs = simulate_observations(
        default_body, placed, walk, ghosts=8, ghosts_inside_fraction=1.0, cameras=None, frames=frames, rng=5
    )
    from body_models.skeleton import forward_kinematics

    x = forward_kinematics(default_body.skeleton, walk.q[frames])
    posed = skin_points(x, default_body.skeleton.rest_transforms, default_body.vertices, default_body.skin_index, default_body.skin_weight)
    inside, total = 0, 0
    for t in range(len(frames)):
        ghost = obs.points[t][(obs.true_labels[t] == -1) & ~np.isnan(obs.points[t, :, 0])]
        inside += int(trimesh.Trimesh(posed[t], default_body.faces, process=False).contains(ghost).sum())
        total += len(ghost)
    assert total > 20
    assert inside / total > 0.95  # linear blend skinning can fold the skin near joints


def test_default_body_decimated_occluder_agrees_with_the_full_mesh(default_body, default_setup):
    _, placed, walk = default_setup
    kw = dict(cameras=8, frames=np.arange(0, 90, 9), rng=0)
    fast = simulate_observations(default_body, placed, walk, **kw)
    full = simulate_observations(default_body, placed, walk, occluder_cell_mm=0, **kw)
    assert 0.02 < full.occluded.mean() < 0.5
    assert np.mean(fast.occluded == full.occluded) > 0.97


def test_simulation_uses_the_one_observation_model(box_body, box_placed):
    """The simulation's dropout and ghost counts are labeler.observations' laws on its streams
    (the model ``labeler evaluate`` corrupts recorded trials with)."""
    from labeler.observations import burst_dropout, ghost_counts, observation_streams

    x = _box_motion(500)
    obs = simulate_from_transforms(box_body, box_placed, x, **_quiet(dropout=0.2, ghosts=3.0, rng=11))
    streams = observation_streams(11)
    assert np.array_equal(obs.visible, ~burst_dropout(500, box_placed.n_markers, 0.2, rng=streams.dropout))
    count, _ = ghost_counts(500, 3.0, rng=streams.ghosts)
    assert np.array_equal(((obs.true_labels < 0) & obs.point_mask).sum(axis=1), count)
