"""Labeled files overlay their inputs; no output fails silently (issue 13, part 1 and 2)."""
import json
import os
from pathlib import Path

import ezc3d
import numpy as np
import pytest
import yaml

from body_models.files import FileWriteError, atomic_output, check_output_path, write_text_atomic
from labeler.cli import main
from labeler.markerset import MarkerSetError, markerset_from_trajectories
from labeler.trials import TrialFileError, read_c3d, read_trc, read_trial, write_c3d, write_trc
from labeled_trials import GROUPS, synthetic_trial




SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"


def shared(rel):
    p = SHARED / rel
    if not p.is_file():
        pytest.skip(f"../shared/data not found: {p}")
    return p


def trc_rows(path):
    """(names, (T, N, 3) array) straight from a TRC file's text, in its own frame and unit."""
    lines = Path(path).read_text().splitlines()
    names = [n.strip() for n in lines[3].split("\t")[2:] if n.strip()]
    rows = [[float(x) if x.strip() not in ("", "NaN", "nan") else np.nan for x in ln.split("\t")[2:2 + 3 * len(names)]]
            for ln in lines[5:] if ln.strip()]
    return names, np.array(rows).reshape(len(rows), len(names), 3), lines


@pytest.fixture
def fitted(tmp_path):
    trial = synthetic_trial()
    c3d = tmp_path / "trial.c3d"
    write_c3d(c3d, trial.labels, trial.points, rate_hz=trial.rate_hz)
    groups = tmp_path / "groups.yaml"
    groups.write_text(yaml.safe_dump(GROUPS))
    ms = tmp_path / "ms.yaml"
    assert main(["fit", str(c3d), "--groups", str(groups), "--out", str(ms)]) == 0
    return trial, c3d, groups, ms, tmp_path


# --------------------------------------------------------------------------- overlay

@pytest.mark.parametrize("unit", ["mm", "m"])
def test_labeled_y_up_trc_overlays_its_input(fitted, unit):
    trial, _, _, ms, d = fitted
    raw = d / f"yup_{unit}.trc"
    write_trc(raw, [f"p{i}" for i in range(trial.n_markers)], trial.points, rate_hz=100.0, up="y", unit=unit,
              first_frame=201, start_s=2.0)
    out = d / "out.trc"
    assert main(["label", str(raw), "--markers", str(ms), "--out", str(out)]) == 0
    _, x_in, _ = trc_rows(raw)
    names, x_out, lines = trc_rows(out)
    assert lines[2].split("\t")[4] == unit and lines[5 + 1].split("\t")[0] == "201"
    assert float(lines[6].split("\t")[1]) == pytest.approx(2.0)
    scale = 1000.0 if unit == "m" else 1.0
    # every labeled point sits at its input coordinates (0.01 mm), in the input's axes and unit
    for f in range(trial.n_frames):
        for k in range(13):
            dist = np.min(np.linalg.norm(x_in[f] - x_out[f, k], axis=1)) * scale
            assert dist < 0.01
    assert names[:13] == list(trial.labels[:13])


def test_labeled_y_up_c3d_is_written_back_y_up(fitted):
    trial, _, _, ms, d = fitted
    raw = d / "yup.c3d"
    write_c3d(raw, [f"p{i}" for i in range(trial.n_markers)], trial.points, rate_hz=100.0, up="y", unit="m",
              first_frame=51)
    out = d / "out.c3d"
    assert main(["label", str(raw), "--markers", str(ms), "--out", str(out)]) == 0
    a, b = ezc3d.c3d(str(raw)), ezc3d.c3d(str(out))
    assert b["parameters"]["POINT"]["UNITS"]["value"] == ["m"]
    assert b["header"]["points"]["first_frame"] == a["header"]["points"]["first_frame"] == 50
    pin, pout = a["data"]["points"][:3], b["data"]["points"][:3]
    for k in range(13):
        dist = np.min(np.linalg.norm(pin - pout[:, k:k + 1], axis=0), axis=0)
        assert np.all(dist * 1000.0 < 0.01)


def test_labeled_real_c3d_keeps_everything_else(tmp_path):
    """Input and output read with ezc3d and with the independent `c3d` package."""
    c3d_pkg = pytest.importorskip("c3d", reason="the independent C3D reader (pip install c3d) is not installed")
    src = shared("c3d_org_samples/vicon_zerowire.c3d")
    ms, out = tmp_path / "pig.yaml", tmp_path / "out.c3d"
    assert main(["fit", str(src), "--groups", "pig", "--out", str(ms)]) == 0
    assert main(["label", str(src), "--markers", str(ms), "--out", str(out)]) == 0
    a, b = ezc3d.c3d(str(src)), ezc3d.c3d(str(out))
    assert b["header"]["points"]["first_frame"] == a["header"]["points"]["first_frame"]
    assert b["header"]["points"]["frame_rate"] == a["header"]["points"]["frame_rate"]
    assert b["header"]["analogs"] == a["header"]["analogs"]
    np.testing.assert_array_equal(b["data"]["analogs"], a["data"]["analogs"])
    for group in a["parameters"]:
        if group in ("POINT", "__METADATA__"):
            continue
        assert group in b["parameters"], group
        for key, par in a["parameters"][group].items():
            if key == "__METADATA__":
                continue
            np.testing.assert_array_equal(np.asarray(b["parameters"][group][key]["value"]), np.asarray(par["value"]),
                                          err_msg=f"{group}:{key}")
    # every labeled point at its input coordinates (0.01 mm), by ezc3d
    pin, pout = a["data"]["points"][:3], b["data"]["points"][:3]
    res = b["data"]["meta_points"]["residuals"][0]
    n_lab = int(b["parameters"]["ASYMMARK"]["N_MARKERS"]["value"][0])
    for k in range(n_lab):
        seen = res[k] > 0
        d = np.nanmin(np.linalg.norm(pin[:, :, seen] - pout[:, k:k + 1, seen], axis=0), axis=0)
        assert np.all(d < 0.01)
    # ... and by the independent reader: same frames, analog channels, labels
    with open(src, "rb") as fa, open(out, "rb") as fb:
        ra, rb = c3d_pkg.Reader(fa), c3d_pkg.Reader(fb)
        assert (rb.first_frame, rb.last_frame, rb.point_rate, rb.analog_used) == \
               (ra.first_frame, ra.last_frame, ra.point_rate, ra.analog_used)
        labels_b = [s.strip() for s in rb.point_labels]
        assert labels_b[:n_lab] == [s.strip() for s in b["parameters"]["POINT"]["LABELS"]["value"][:n_lab]]
        for (fa_i, pa, aa), (fb_i, pb, ab) in zip(ra.read_frames(), rb.read_frames()):
            assert fa_i == fb_i
            np.testing.assert_array_equal(aa, ab)
            for k in range(n_lab):
                if pb[k, 3] >= 0 and np.any(pb[k, :3] != 0):
                    assert np.min(np.linalg.norm(pa[:, :3] - pb[k, :3], axis=1)) < 0.01


def test_trc_origin_and_empty_fields_are_missing(tmp_path):
    p = tmp_path / "z.trc"
    pts = np.random.default_rng(0).uniform([-200, -150, 0], [200, 150, 1700], size=(4, 5, 3))
    pts[:, 2] = 0.0  # a marker parked at the origin for the whole trial
    write_trc(p, list("abcde"), pts, rate_hz=50.0)
    t = read_trc(p, up="z")
    assert np.isnan(t.points[:, 2]).all() and np.isfinite(t.points[:, [0, 1, 3, 4]]).all()


def test_zero_frame_trc_and_directory_are_clear_errors(tmp_path):
    p = tmp_path / "empty.trc"
    write_trc(p, ["a"], np.ones((1, 1, 3)), rate_hz=50.0)
    p.write_text("\n".join(p.read_text().splitlines()[:6]) + "\n")
    with pytest.raises(TrialFileError, match="expected at least one frame"):
        read_trial(p)
    with pytest.raises(TrialFileError, match="got a directory"):
        read_trial(tmp_path / ".." / tmp_path.name)


def test_truncated_c3d_is_read_with_a_note(tmp_path):
    trial = synthetic_trial(t=400)
    full = tmp_path / "full.c3d"
    write_c3d(full, trial.labels, trial.points, rate_hz=100.0)
    cut = tmp_path / "cut.c3d"
    data = full.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    t = read_c3d(cut, up="z")
    assert t.n_frames < 400
    assert any(f"of the header's 400 frames" in n for n in t.notes)
    assert not any("truncated" in n for n in read_c3d(full, up="z").notes)


# --------------------------------------------------------------------------- no silent failure

def test_label_out_into_missing_or_readonly_folder_or_directory_fails(fitted, capsys):
    trial, c3d, _, ms, d = fitted
    for out, match in [(d / "nofolder" / "o.c3d", "no folder"), (d, "expected a .c3d"),
                       (c3d, "the input")]:
        assert main(["label", str(c3d), "--markers", str(ms), "--out", str(out)]) == 2
        err = capsys.readouterr()
        assert match in err.err and "wrote" not in err.out
    (d / "dir.c3d").mkdir()
    assert main(["label", str(c3d), "--markers", str(ms), "--out", str(d / "dir.c3d")]) == 2
    assert "got a directory" in capsys.readouterr().err
    assert main(["label", str(c3d), "--markers", str(ms), "--out", str(d / "o.c3d"),
                 "--report", str(d / "none" / "r.json")]) == 2
    assert "--report" in capsys.readouterr().err and not (d / "o.c3d").exists()
    assert main(["fit", str(c3d), "--groups", str(d / "groups.yaml"), "--out", str(d / "none" / "ms.yaml")]) == 2


def test_atomic_output_leaves_the_old_file_on_failure_and_cleans_stale_temporaries(tmp_path):
    dest = tmp_path / "r.json"
    dest.write_text("old")
    stale = tmp_path / f".r.json.{2 ** 22 + 12345}.tmp.json"  # a pid that cannot be alive
    stale.write_text("")
    with pytest.raises(RuntimeError):
        with atomic_output(dest) as tmp:
            tmp.write_text("half")
            raise RuntimeError("killed")
    assert dest.read_text() == "old" and not stale.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]
    with pytest.raises(FileWriteError, match="empty file"):
        with atomic_output(dest) as tmp:
            tmp.write_bytes(b"")
    assert dest.read_text() == "old"
    write_text_atomic(dest, "new")
    assert dest.read_text() == "new"
    with pytest.raises(FileWriteError, match="no folder"):
        write_text_atomic(tmp_path / "missing" / "x.txt", "x")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_readonly_folder_is_refused(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(FileWriteError, match="read-only"):
            check_output_path(ro / "x.c3d")
    finally:
        ro.chmod(0o700)


def test_label_warns_when_the_marker_set_does_not_fit(fitted, capsys):
    _, _, _, ms, d = fitted
    other = synthetic_trial(seed=7)  # other shapes: the set does not fit
    raw = d / "other.trc"
    write_trc(raw, [f"p{i}" for i in range(other.n_markers)], other.points, rate_hz=100.0)
    report = d / "r.json"
    assert main(["label", str(raw), "--markers", str(ms), "--out", str(d / "o.trc"), "--report", str(report),
                 "--json"]) == 0
    cap = capsys.readouterr()
    rep = json.loads(report.read_text())
    assert json.loads(cap.out)["fit"] == rep["fit"]
    assert rep["fit"]["plausible"] is False and rep["warnings"]
    assert "does not seem to fit" in cap.err


def test_label_of_a_fitting_trial_has_no_warning(fitted, capsys):
    trial, c3d, _, ms, d = fitted
    assert main(["label", str(c3d), "--markers", str(ms), "--out", str(d / "o.c3d"), "--json"]) == 0
    cap = capsys.readouterr()
    rep = json.loads(cap.out)
    assert rep["fit"]["plausible"] is True and rep["warnings"] == [] and "warning" not in cap.err
    assert rep["n_points_labeled"] == 13 * trial.n_frames


def _c3d_with(tmp_path, trial, points=None, labels=None):
    p = tmp_path / "bad.c3d"
    write_c3d(p, labels or trial.labels, trial.points if points is None else points, rate_hz=100.0)
    return p


def test_fit_refuses_garbage(fitted, capsys):
    trial, _, groups, _, d = fitted
    pts = np.array(trial.points)
    pts[10, 3] = [1e30, 0.0, 0.0]
    assert main(["fit", str(_c3d_with(d, trial, pts)), "--groups", str(groups), "--out", str(d / "a.yaml")]) == 2
    assert "within 50 m of the lab origin" in capsys.readouterr().err
    same = np.repeat(trial.points[:, :1], trial.n_markers, axis=1)
    with pytest.raises(MarkerSetError, match="at least 1 mm apart"):
        markerset_from_trajectories(same[:, :13], trial.labels[:13], {"g": list(trial.labels[:13])})
    c = ezc3d.c3d(str(_c3d_with(d, trial)))
    c["parameters"]["POINT"]["LABELS"]["value"] = list(trial.labels[:-1]) + ["L2"]  # a duplicated label
    c.write(str(d / "dup.c3d"))
    assert main(["fit", str(d / "dup.c3d"), "--groups", str(groups), "--out", str(d / "b.yaml")]) == 2
    assert "expected each marker label once, got 'L2' in points [2, 14]" in capsys.readouterr().err
    assert not (d / "a.yaml").exists() and not (d / "b.yaml").exists()


def test_fit_warns_on_a_truncated_file_and_prints_json(fitted, capsys):
    trial, _, groups, _, d = fitted
    long = synthetic_trial(t=400)
    full = d / "full.c3d"
    write_c3d(full, long.labels, long.points, rate_hz=100.0)
    cut = d / "cut.c3d"
    cut.write_bytes(full.read_bytes()[: full.stat().st_size // 2])
    assert main(["fit", str(cut), "--groups", str(groups), "--out", str(d / "ms2.yaml"), "--json"]) == 0
    cap = capsys.readouterr()
    j = json.loads(cap.out)
    assert any("truncated" in n for n in j["notes"]) and j["n_markers"] == 13
    assert any("truncated" in w for w in j["warnings"]) and "labeler: warning: " in cap.err


def test_seed_minus_one_and_version(fitted, capsys):
    _, c3d, groups, _, _ = fitted
    with pytest.raises(SystemExit) as e:
        main(["evaluate", str(c3d), "--groups", str(groups), "--seed", "-1"])
    assert e.value.code == 2
    assert "--seed: expected a non-negative integer, got -1" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.startswith("labeler ")


def test_a_marker_set_too_large_for_memory_is_refused_with_the_limit(tmp_path):
    from labeler.markerset_file import MAX_MARKERS, MarkerSetFileError, read_markerset

    lines = ["schema: asymmark-markerset/1", "groups:", "- {name: g, parent: null}", "markers:"]
    lines += [f"- {{name: m{i}, group: g, position_mm: [{i}, 0, 0]}}" for i in range(MAX_MARKERS + 1)]
    p = tmp_path / "big.yaml"
    p.write_text("\n".join(lines + ["pairs: []"]) + "\n")
    with pytest.raises(MarkerSetFileError, match=f"expected at most {MAX_MARKERS} markers"):
        read_markerset(p)
    with pytest.raises(MarkerSetFileError, match="got a directory"):
        read_markerset(tmp_path)


def test_a_write_killed_with_sigkill_leaves_the_old_file_and_its_temporary_is_cleaned(tmp_path):
    import subprocess
    import sys

    dest = tmp_path / "out.c3d"
    dest.write_bytes(b"old content")
    code = ("import os, signal, sys; from body_models.files import atomic_output\n"
            "with atomic_output(sys.argv[1]) as tmp:\n"
            "    tmp.write_bytes(b'half a file')\n"
            "    os.kill(os.getpid(), signal.SIGKILL)\n")
    proc = subprocess.run([sys.executable, "-c", code, str(dest)], env=dict(os.environ), capture_output=True)
    assert proc.returncode == -9
    assert dest.read_bytes() == b"old content"
    left = [p for p in tmp_path.iterdir() if p.name != "out.c3d"]
    assert len(left) == 1 and left[0].name.startswith(".out.c3d.")  # the dead writer's temporary
    write_c3d(dest, ["a"], np.ones((2, 1, 3)), rate_hz=10.0)
    assert [p.name for p in tmp_path.iterdir()] == ["out.c3d"]
    assert read_c3d(dest, up="z").labels == ("a",)
