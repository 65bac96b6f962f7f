"""Tests of the ``labeler`` CLI and of labeler.evaluate."""
import json
from pathlib import Path

import numpy as np
import pytest

from labeler.cli import main
from labeler.evaluate import default_fit_frames, evaluate_trial
from labeler.marker_groups import groups_from_mapping
from labeler.markerset_file import read_markerset
from labeler.metrics import SCORE_KEYS
from labeler.trials import Trial, read_trial, write_c3d, write_trc
from labeled_trials import GROUPS, synthetic_trial

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"



@pytest.fixture
def files(tmp_path):
    trial = synthetic_trial()
    c3d = tmp_path / "trial.c3d"
    write_c3d(c3d, trial.labels, trial.points, rate_hz=trial.rate_hz)
    groups = tmp_path / "groups.yaml"
    import yaml

    groups.write_text(yaml.safe_dump(GROUPS))
    return trial, c3d, groups, tmp_path


def test_fit_then_label_round_trip(files, capsys):
    trial, c3d, groups, d = files
    ms_path = d / "ms.yaml"
    assert main(["fit", str(c3d), "--groups", str(groups), "--out", str(ms_path)]) == 0
    ms = read_markerset(ms_path)
    assert ms.names == trial.labels[:-1] and ms.group_parents == (None, "low", "mid")
    # an unlabeled input: points shuffled in every frame, labels meaningless
    rng = np.random.default_rng(1)
    shuffled = np.stack([f[rng.permutation(len(f))] for f in trial.points])
    raw = d / "raw.trc"
    write_trc(raw, [f"p{i}" for i in range(shuffled.shape[1])], shuffled, rate_hz=100.0)
    out, report = d / "out.c3d", d / "report.json"
    assert main(["label", str(raw), "--markers", str(ms_path), "--out", str(out), "--report", str(report)]) == 0
    back = read_trial(out)
    assert back.labels[: ms.n_markers] == ms.names and back.labels[ms.n_markers:] == ("*0",)
    np.testing.assert_allclose(back.points[:, : ms.n_markers], trial.points[:, :-1], atol=1e-3)
    np.testing.assert_allclose(back.points[:, -1], trial.points[:, -1], atol=1e-3)  # the stray point kept as a ghost
    rep = json.loads(report.read_text())
    assert rep["n_frames"] == trial.n_frames and rep["status_counts"]["observed"] == trial.n_frames * ms.n_markers
    assert rep["n_ghost_points"] == trial.n_frames
    assert "wrote" in capsys.readouterr().out


def test_label_with_tracking_writes_trc(files):
    trial, c3d, groups, d = files
    ms_path = d / "ms.yaml"
    assert main(["fit", str(c3d), "--groups", str(groups), "--out", str(ms_path)]) == 0
    out = d / "out.trc"
    assert main(["label", str(c3d), "--markers", str(ms_path), "--out", str(out), "--tracking"]) == 0
    back = read_trial(out)
    np.testing.assert_allclose(back.points[:, :13], trial.points[:, :-1], atol=1e-4)


def test_evaluate_json_keys_and_perfect_synthetic(files, capsys):
    trial, c3d, groups, d = files
    assert main(["evaluate", str(c3d), "--groups", str(groups), "--dropout", "0.1", "--ghosts", "2",
                 "--seed", "3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for k in SCORE_KEYS:
        assert k in out
    assert out["fit_frames"] == 60 and out["test_frames"] == 30
    assert out["wrong_label_rate"] == 0.0 and out["accuracy"] >= 0.97
    assert main(["evaluate", str(c3d), "--groups", str(groups), "--fit-frames", "40", "--per-group"]) == 0
    text = capsys.readouterr().out
    assert "accuracy" in text and "wrong-label rate" in text and "fitted on 40 frames" in text
    assert "per group: correct / wrong" in text and "\n    mid " in text
    assert main(["evaluate", str(c3d), "--groups", str(groups), "--json", "--per-group"]) == 0
    per = json.loads(capsys.readouterr().out)["per_group"]
    assert set(per) == {"low", "mid", "top", "all"} and per["all"]["correct"] == 30 * 13


@pytest.mark.parametrize(
    "argv, match",
    [
        (["evaluate", "{c3d}", "--groups", "nope"], r"labeler: error: groups: expected a preset"),
        (["evaluate", "{c3d}", "--groups", "{groups}", "--fit-frames", "500"], r"labeler: error: fit_frames: expected fewer"),
        (["evaluate", "{c3d}", "--groups", "{groups}", "--dropout", "2"], r"labeler: error: dropout: expected a rate"),
        (["evaluate", "{c3d}", "--groups", "cmu41"], r"labeler: error: groups preset 'cmu41': expected marker names"),
        (["fit", "{d}/none.c3d", "--groups", "{groups}", "--out", "{d}/x.yaml"], r"labeler: error: .*none\.c3d: no such file"),
        (["label", "{c3d}", "--markers", "{d}/none.yaml", "--out", "{d}/x.c3d"], r"labeler: error: .*none\.yaml: no such file"),
        (["label", "{c3d}", "--markers", "{groups}", "--out", "{d}/x.csv"], r"labeler: error: --out: expected a \.c3d or \.trc"),
        (["label", "{c3d}", "--markers", "{groups}", "--out", "{d}/x.c3d"], r"labeler: error: .*schema: expected"),
        (["evaluate", "{c3d}"], r"labeler: error: the following arguments are required: --groups"),
        (["frobnicate"], r"labeler: error: argument command: invalid choice"),
    ],
)
def test_bad_input_exits_2_without_traceback(files, capsys, argv, match):
    trial, c3d, groups, d = files
    argv = [a.format(c3d=c3d, groups=groups, d=d) for a in argv]
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    import re

    assert re.search(match, err), err


def test_console_script_is_this_package():
    import labeler.cli

    assert Path(labeler.cli.__file__).resolve().parents[1] == Path(__file__).resolve().parents[2]


# --------------------------------------------------------------------------- evaluate internals

def test_default_fit_frames():
    assert default_fit_frames(100) == 60 and default_fit_frames(2751) == 917


def test_evaluate_trial_counts_real_gaps_as_missing_truth():
    trial = synthetic_trial(t=100)
    pts = np.array(trial.points)
    pts[70:80, 5] = np.nan  # a real gap of M2 in the labeled part
    gappy = Trial(trial.labels, pts, trial.rate_hz)
    ev = evaluate_trial(gappy, groups_from_mapping(GROUPS), rng=0)
    s = ev.score
    assert ev.fit_frames == 60 and ev.test_frames == 40
    assert s.n_points == 40 * 14 - 10 and s.wrong_label_rate == 0.0 and s.accuracy == 1.0
    assert s.n_estimated >= 10 and s.n_estimated_scored == 0  # M2 estimated in the gap, but no truth to score
    assert s.ambiguous_rate == 0.0


@pytest.mark.parametrize(
    "rel, preset",
    [("opensim_core/subject01_walk1.trc", "gait2392"), ("c3d_org_samples/vicon_zerowire.c3d", "pig")],
)
def test_evaluate_real_trials(rel, preset, capsys):
    path = SHARED / rel
    if not path.is_file():
        pytest.skip(f"../shared/data not found: {path}")
    assert main(["evaluate", str(path), "--groups", preset, "--dropout", "0.1", "--ghosts", "3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    # regression floors, well below what was measured on 2026-12-13 (gait2392: accuracy 0.914, wrong-label
    # rate 0.0003; pig: 0.947, 0.0003) while the search is still being tuned; the targets are 0.97 / 0.001
    assert out["accuracy"] >= 0.85
    assert out["wrong_label_rate"] <= 0.01
    assert 0 <= out["ambiguous_rate"] <= 0.05


def test_label_with_a_layout_file(files):
    trial, c3d, groups, d = files
    spec = groups_from_mapping(GROUPS)
    lines = ["schema: asymmark-layout/1", "groups:"]
    for g in spec.group_names:
        parent = spec.parents[g]
        lines.append(f"- {{name: {g}, tolerance_mm: 3.0}}" if parent is None else
                     f"- {{name: {g}, parent: {parent}, tolerance_mm: 3.0}}")
    lines.append("markers:")
    first = trial.points[0]
    for i, m in enumerate(spec.markers):  # positions of frame 0: a rigid frame serves as group frame
        x, y, z = first[i]
        lines.append(f"- {{name: {m}, group: {spec.group_of(m)}, position_mm: [{x}, {y}, {z}]}}")
    layout = d / "layout.yaml"
    layout.write_text("\n".join(lines) + "\n")
    out = d / "out.c3d"
    assert main(["label", str(c3d), "--markers", str(layout), "--out", str(out)]) == 0
    back = read_trial(out)
    np.testing.assert_allclose(back.points[:, :13], trial.points[:, :-1], atol=1e-3)
