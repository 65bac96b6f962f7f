"""Tests of labeler.trials: C3D / TRC reading and writing."""
from pathlib import Path

import ezc3d
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from labeler.trials import (
    Trial,
    TrialFileError,
    detect_up_axis,
    ghost_labels,
    read_c3d,
    read_c3d_status,
    read_trc,
    read_trial,
    up_axis_rotation,
    write_c3d,
    write_trc,
    write_trial,
)

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"


def shared(rel):
    p = SHARED / rel
    if not p.is_file():
        pytest.skip(f"../shared/data not found: {p}")
    return p


def body_points(t=20, m=12, seed=0, up="z"):
    """Random standing-person-like cloud: 400 x 300 mm footprint, 1700 mm tall, Z up."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform([-200, -150, 0], [200, 150, 1700], size=(t, m, 3)) + rng.normal(size=(t, 1, 3)) * 30
    if up == "y":
        pts = pts @ up_axis_rotation("y")  # inverse rotation: Z-up -> Y-up
    return pts


# --------------------------------------------------------------------------- shared files

@pytest.mark.parametrize(
    "rel, shape, rate, missing",
    [
        ("cmu_c3d/01_01.c3d", (2751, 42, 3), 120.0, 0.0240),
        ("c3d_org_samples/vicon_zerowire.c3d", (306, 55, 3), 100.0, 0.2766),
        ("opensim_core/subject01_walk1.trc", (151, 41, 3), 60.0, 0.0),
        ("opensim_core/dataWithNaNsWithSpaces.trc", (427, 42, 3), 100.0, 0.0012),
    ],
)
def test_shared_files_read_as_documented(rel, shape, rate, missing):
    t = read_trial(shared(rel))
    assert t.points.shape == shape
    assert t.rate_hz == rate
    assert t.missing_fraction() == pytest.approx(missing, abs=6e-5)
    # Z up: the subject stands on the floor, spread mostly along Z
    assert detect_up_axis(t.points) == "z"
    z = t.points[..., 2]
    assert np.nanpercentile(z, 1) > -100 and 1400 < np.nanmax(z) < 2100


def test_opensim_trc_is_rotated_from_y_up_with_a_note():
    t = read_trc(shared("opensim_core/subject01_walk1.trc"))
    assert any("vertical axis y" in n and "Z up" in n for n in t.notes)
    raw = read_trc(shared("opensim_core/subject01_walk1.trc"), up="z")
    assert raw.notes == ()
    np.testing.assert_allclose(t.points[..., 2], raw.points[..., 1])
    np.testing.assert_allclose(t.points[..., 1], -raw.points[..., 2])
    assert t.labels[:3] == ("R.ASIS", "L.ASIS", "V.Sacral") and t.labels[-1] == "Top.Head"


def test_trc_with_nans_and_spaces_reads_the_gaps():
    t = read_trc(shared("opensim_core/dataWithNaNsWithSpaces.trc"))
    assert t.labels[0] == "LASI" and t.labels[-1] == "LFAulna"
    assert np.isnan(t.points[0, 0]).all()  # first row: LASI is "   NaN"
    assert np.isfinite(t.points[0, 1]).all()
    assert np.isnan(t.points[:, 0, 0]).mean() == pytest.approx(0.037, abs=0.002)


def test_c3d_labels_and_residual_gaps():
    t = read_c3d(shared("c3d_org_samples/vicon_zerowire.c3d"))
    assert t.labels[0] == "LKNE" and t.labels[39] == "*39" and t.labels[-1] == "*54"
    assert t.notes == ()
    c = ezc3d.c3d(str(shared("c3d_org_samples/vicon_zerowire.c3d")))
    res = c["data"]["meta_points"]["residuals"][0].T
    assert np.array_equal(np.isnan(t.points[..., 0]), res < 0)


# --------------------------------------------------------------------------- TRC text

TRC_HEAD = (
    "PathFileType\t4\t(X/Y/Z)\tx.trc\n"
    "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\n"
    "50\t50\t3\t2\t{units}\t50\t1\t3\n"
    "Frame#\tTime\tA\t\t\tB\t\t\n"
    "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n"
    "\n"
)


def test_trc_units_tabs_empty_fields_and_nan(tmp_path):
    p = tmp_path / "x.trc"
    p.write_text(
        TRC_HEAD.format(units="m")
        + "1\t0\t0.1\t0.2\t1.3\t   NaN\t   NaN\t   NaN\n"
        + "2\t0.02\t0.1\t0.2\t1.3\t\t\t\n"
        + "3\t0.04\t0.1\t0.2\t1.3\t0.5\t0.5\n"  # short row: B.Z missing
    )
    t = read_trc(p, up="z")
    assert t.labels == ("A", "B") and t.rate_hz == 50.0
    np.testing.assert_allclose(t.points[:, 0], [[100, 200, 1300]] * 3)
    assert np.isnan(t.points[:, 1]).all()  # rows 1-2 missing; row 3 incomplete -> whole sample NaN
    assert any("from m to mm" in n for n in t.notes)


def test_trc_names_without_padding_tabs(tmp_path):
    p = tmp_path / "n.trc"
    p.write_text(TRC_HEAD.format(units="mm").replace("A\t\t\tB\t\t", "A\tB") + "1\t0\t1\t2\t3\t4\t5\t6\n")
    t = read_trc(p, up="z")
    assert t.labels == ("A", "B")
    np.testing.assert_allclose(t.points[0], [[1, 2, 3], [4, 5, 6]])


def test_trc_space_separated(tmp_path):
    p = tmp_path / "s.trc"
    p.write_text(
        "PathFileType 4 (X/Y/Z) s.trc\n"
        "DataRate CameraRate NumFrames NumMarkers Units\n"
        "100 100 2 2 cm\n"
        "Frame# Time A B\n"
        "X1 Y1 Z1 X2 Y2 Z2\n"
        "1 0 1 2 3 4 5 6\n"
        "2 0.01 1 2 3 NaN NaN NaN\n"
    )
    t = read_trc(p, up="z")
    assert t.labels == ("A", "B")
    np.testing.assert_allclose(t.points[0], [[10, 20, 30], [40, 50, 60]])
    assert np.isnan(t.points[1, 1]).all()


@pytest.mark.parametrize(
    "body, match",
    [
        ("1\t0\t1\t2\tabc\t4\t5\t6\n", r"x\.trc, line 7: A Z: expected a number or NaN, got 'abc'"),
        ("1\t0\t1\t2\t3\t4\t5\t6\t7\n", r"line 7: expected at most 8 fields"),
    ],
)
def test_trc_bad_values_name_the_line(tmp_path, body, match):
    p = tmp_path / "x.trc"
    p.write_text(TRC_HEAD.format(units="mm") + body)
    with pytest.raises(TrialFileError, match=match):
        read_trc(p)


def test_trc_header_errors(tmp_path):
    p = tmp_path / "x.trc"
    p.write_text(TRC_HEAD.format(units="furlong") + "1\t0\t1\t2\t3\t4\t5\t6\n")
    with pytest.raises(TrialFileError, match=r"line 3: Units: expected one of mm, cm, m, got 'furlong'"):
        read_trc(p)
    p.write_text(TRC_HEAD.format(units="mm").replace("DataRate", "Rate"))
    with pytest.raises(TrialFileError, match=r"line 2: expected a 'DataRate' header field"):
        read_trc(p)
    p.write_text("hello\n" * 6)
    with pytest.raises(TrialFileError, match=r"line 1: expected 'PathFileType"):
        read_trc(p)
    with pytest.raises(TrialFileError, match=r"no such file"):
        read_trial(tmp_path / "none.trc")
    with pytest.raises(TrialFileError, match=r"expected a \.c3d or \.trc file, got extension '\.txt'"):
        read_trial(tmp_path / "none.txt")


# --------------------------------------------------------------------------- axes

@pytest.mark.parametrize("up", ["x", "y", "z", "-x", "-y", "-z"])
def test_up_axis_rotation_is_proper_and_maps_up_to_z(up):
    r = up_axis_rotation(up)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    v = np.zeros(3)
    v["xyz".index(up[-1])] = -1.0 if up.startswith("-") else 1.0
    np.testing.assert_allclose(r @ v, [0, 0, 1], atol=1e-12)


@pytest.mark.parametrize("up", ["x", "y", "z", "-x", "-y", "-z"])
def test_detect_up_axis_finds_the_vertical(up):
    pts = body_points(up="z") @ up_axis_rotation(up)  # Z-up body expressed in a file whose `up` is vertical
    assert detect_up_axis(pts) == up


def test_detect_up_axis_gives_up_on_too_little_data():
    assert detect_up_axis(np.full((4, 3, 3), np.nan)) is None
    assert detect_up_axis(np.random.default_rng(0).uniform(size=(5, 10, 3))) is None  # a cube: no vertical


def test_c3d_y_screen_header_decides_when_the_data_cannot(tmp_path):
    p = tmp_path / "y.c3d"
    cube = np.random.default_rng(1).uniform(0, 100, size=(5, 6, 3))
    write_c3d(p, list("abcdef"), cube, rate_hz=100.0)
    c = ezc3d.c3d(str(p))
    c["parameters"]["POINT"]["Y_SCREEN"]["value"] = ["+Y"]
    c.write(str(p))
    t = read_c3d(p)
    assert any("given by the file header" in n for n in t.notes)
    np.testing.assert_allclose(t.points, cube @ up_axis_rotation("y").T, atol=1e-3)


def test_c3d_units_in_metres_are_converted(tmp_path):
    p = tmp_path / "m.c3d"
    pts = body_points(t=4, m=6) / 1000.0
    write_c3d(p, list("abcdef"), pts, rate_hz=100.0)
    c = ezc3d.c3d(str(p))
    c["parameters"]["POINT"]["UNITS"]["value"] = ["m"]
    c.write(str(p))
    t = read_c3d(p)
    np.testing.assert_allclose(t.points, pts * 1000.0, rtol=1e-5)
    assert any("from m to mm" in n for n in t.notes)
    assert detect_up_axis(t.points) == "z"


# --------------------------------------------------------------------------- writing

def test_write_c3d_round_trip_through_ezc3d(tmp_path):
    p = tmp_path / "out.c3d"
    t, m = 6, 4
    pts = body_points(t=t, m=m, seed=3)
    status = np.zeros((t, m), dtype=np.int8)
    status[1, 2] = 1  # estimated
    status[2, 3] = 2  # missing
    pts[2, 3] = np.nan
    status[4, 0] = 3  # ambiguous: written as occluded
    ghosts = np.full((t, 2, 3), np.nan)
    ghosts[:, 0] = [5.0, 6.0, 7.0]
    labels = ["LFHD", "RFHD", "LBHD", "RBHD"]
    write_c3d(p, labels, pts, rate_hz=120.0, status=status, ghosts=ghosts)
    c = ezc3d.c3d(str(p))
    pp = c["parameters"]["POINT"]
    assert pp["LABELS"]["value"] == labels + ["*0", "*1"]
    assert pp["UNITS"]["value"] == ["mm"]
    assert pp["DESCRIPTIONS"]["value"][:4] == ["marker"] * 4 and pp["DESCRIPTIONS"]["value"][4].startswith("ghost")
    assert c["parameters"]["ASYMMARK"]["N_GHOSTS"]["value"][0] == 2
    xyz = c["data"]["points"][:3].transpose(2, 1, 0)
    res = c["data"]["meta_points"]["residuals"][0].T
    assert res[1, 2] == 0.0 and res[0, 0] == 1.0 and res[2, 3] == -1.0 and res[4, 0] == -1.0
    assert np.isnan(xyz[2, 3]).all() and np.isnan(xyz[4, 0]).all()
    ok = status[:, :] < 2
    np.testing.assert_allclose(xyz[:, :m][ok], pts[ok], atol=1e-3)
    np.testing.assert_allclose(xyz[:, m], np.tile([5.0, 6.0, 7.0], (t, 1)), atol=1e-4)
    assert np.isnan(xyz[:, m + 1]).all()
    back = read_c3d(p)
    assert back.labels == tuple(labels + ["*0", "*1"]) and back.rate_hz == 120.0
    expected = np.where(status == 3, 2, status)  # ambiguous is written as occluded
    np.testing.assert_array_equal(read_c3d_status(p)[:, :m], expected)
    np.testing.assert_allclose(back.points[:, :m][ok], pts[ok], atol=1e-3)


def test_write_c3d_more_than_255_points_uses_labels2(tmp_path):
    p = tmp_path / "big.c3d"
    n = 300
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 1000, size=(3, n, 3))
    labels = [f"M{i:03d}" for i in range(n)]
    write_c3d(p, labels, pts, rate_hz=100.0)
    c = ezc3d.c3d(str(p))
    pp = c["parameters"]["POINT"]
    assert len(pp["LABELS"]["value"]) == 255 and pp["LABELS2"]["value"] == labels[255:]
    back = read_c3d(p, up="z")
    assert back.labels == tuple(labels)
    np.testing.assert_allclose(back.points, pts, atol=1e-3)


@settings(max_examples=15, deadline=None)
@given(
    t=st.integers(1, 5),
    m=st.integers(1, 6),
    seed=st.integers(0, 10_000),
    holes=st.floats(0, 0.5),
)
def test_c3d_and_trc_round_trip_property(tmp_path_factory, t, m, seed, holes):
    d = tmp_path_factory.mktemp("rt")
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-3000, 3000, size=(t, m, 3))
    pts[rng.random((t, m)) < holes] = np.nan
    labels = [f"m{i}" for i in range(m)]
    for ext in (".c3d", ".trc"):
        write_trial(d / f"x{ext}", labels, pts, rate_hz=60.0)
        back = read_trial(d / f"x{ext}", up="z")
        assert back.labels == tuple(labels)
        np.testing.assert_array_equal(np.isnan(back.points), np.isnan(pts))
        np.testing.assert_allclose(back.points, pts, atol=1e-3, equal_nan=True)


def test_write_trc_y_up_reads_back_z_up(tmp_path):
    p = tmp_path / "y.trc"
    pts = body_points(t=8, m=10)
    write_trc(p, [f"m{i}" for i in range(10)], pts, rate_hz=100.0, up="y", ghosts=np.zeros((8, 1, 3)) + 50)
    raw = read_trc(p, up="z")
    np.testing.assert_allclose(raw.points[:, :10, 1], pts[..., 2], atol=1e-5)
    back = read_trc(p)
    assert back.labels[-1] == "*0"
    np.testing.assert_allclose(back.points[:, :10], pts, atol=1e-5)


def test_write_trial_blanks_missing_in_trc(tmp_path):
    pts = np.ones((2, 2, 3))
    status = np.array([[0, 2], [3, 1]], dtype=np.int8)
    write_trial(tmp_path / "x.trc", ["a", "b"], pts, rate_hz=10.0, status=status)
    back = read_trc(tmp_path / "x.trc", up="z")
    assert np.isnan(back.points[0, 1]).all() and np.isnan(back.points[1, 0]).all()
    assert np.isfinite(back.points[1, 1]).all()


def test_write_errors():
    with pytest.raises(TrialFileError, match=r"points: expected shape \(T, 2, 3\) for 2 labels, got \(3, 3, 3\)"):
        write_c3d("x.c3d", ["a", "b"], np.zeros((3, 3, 3)), rate_hz=10.0)
    with pytest.raises(TrialFileError, match=r"labels: expected unique names, got duplicates \['a'\]"):
        write_trc("x.trc", ["a", "a"], np.zeros((3, 2, 3)), rate_hz=10.0)
    with pytest.raises(TrialFileError, match=r"status: expected shape \(3, 2\) \(T, M\), got \(2,\)"):
        write_c3d("x.c3d", ["a", "b"], np.zeros((3, 2, 3)), rate_hz=10.0, status=np.zeros(2))
    with pytest.raises(TrialFileError, match=r"expected a \.c3d or \.trc output"):
        write_trial("x.csv", ["a"], np.zeros((1, 1, 3)), rate_hz=10.0)


def test_trial_is_frozen_and_checked():
    t = Trial(["a"], np.array([[[1.0, np.inf, 0.0]]]), 50)
    assert np.isnan(t.points).all()  # a non-finite coordinate makes the sample missing
    with pytest.raises(ValueError):
        t.points[0, 0, 0] = 1.0
    with pytest.raises(TrialFileError, match=r"Trial.points: expected shape \(T, 1, 3\)"):
        Trial(["a"], np.zeros((2, 2, 3)), 50)
    with pytest.raises(TrialFileError, match=r"rate_hz: expected a positive number, got 0"):
        Trial(["a"], np.zeros((2, 1, 3)), 0)


def test_ghost_labels_skip_taken_names():
    assert ghost_labels(2) == ["*0", "*1"]
    assert ghost_labels(2, ["*0", "x"]) == ["*1", "*2"]
