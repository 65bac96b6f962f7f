"""Palpable landmarks and markers measured from them (layoutopt.landmarks); sheet/plot JSON and curve data."""
import json

import numpy as np
import pytest
import trimesh

from layoutopt.cli import main
from layoutopt.landmarks import marker_measurements, measurement_text, palpable_landmarks
from layoutopt.layout_file import write_layout
from layoutopt.plots import curves_data_path, read_curves, write_curves
from layouts import small_layout


@pytest.fixture(scope="module")
def marks(body):
    return palpable_landmarks(body)


def test_landmarks_sit_on_the_skin_where_anatomy_puts_them(body, marks):
    assert len(marks) == 26
    _, dist, _ = trimesh.proximity.closest_point(body.to_trimesh(), np.array(list(marks.values())))
    assert dist.max() < 1e-3
    jc = dict(zip(body.skeleton.joint_centre_names, np.asarray(body.skeleton.joint_centres)))
    for side, sign in (("left", 1.0), ("right", -1.0)):
        s = side[0]
        assert sign * marks[f"{side} lateral malleolus"][0] > sign * jc[f"ankle_{s}"][0] > sign * marks[f"{side} medial malleolus"][0]
        assert sign * marks[f"{side} lateral femoral epicondyle"][0] > sign * marks[f"{side} medial femoral epicondyle"][0]
        assert marks[f"{side} acromion"][2] > jc[f"shoulder_{s}"][2]
        assert marks[f"{side} ASIS"][1] < jc[f"hip_{s}"][1] - 30.0  # anterior is -Y
        assert marks[f"{side} PSIS"][1] > jc["pelvis"][1] + 30.0
    assert marks["C7"][1] > jc["neck"][1] > marks["jugular notch"][1]


def test_measurements_add_up_and_tapes_are_symmetric(body, marks):
    layout = small_layout(body)
    ms = marker_measurements(layout, body, marks)
    assert [m.name for m in ms] == list(layout.names)
    for m in ms:
        assert m.landmark in marks
        assert np.hypot(np.hypot(m.up_mm, m.anterior_mm), m.lateral_mm) == pytest.approx(m.distance_mm, abs=0.2)
        assert len(m.tapes_mm) == int(np.sum(layout.marker_group == layout.marker_group[layout.names.index(m.name)])) - 1
        for other, d in m.tapes_mm.items():
            assert ms[layout.names.index(other)].tapes_mm[m.name] == d
        assert measurement_text(m).startswith(f"From {m.landmark}: ")


def test_sheet_json_gives_each_markers_landmark_and_tapes(body, tmp_path, capsys):
    layout = small_layout(body)
    path = tmp_path / "l.yaml"
    write_layout(path, layout)
    out = tmp_path / "s.png"
    assert main(["sheet", str(path), "--out", str(out), "--png-pages", "first", "--dpi", "40", "--json"]) == 0
    j = json.loads(capsys.readouterr().out)
    assert j["output"] == str(out) and j["n_markers"] == layout.n_markers and out.is_file()
    assert all(r["from_landmark"]["distance_mm"] > 0 and r["from_landmark"]["tapes_mm"] for r in j["markers"])
    assert main(["sheet", str(path), "--out", str(out), "--dpi", "100000"]) == 2
    assert "at most 1200" in capsys.readouterr().err


def test_curves_data_round_trip_and_plot_json(tmp_path, capsys):
    curves = {"opt": {"dropout": {"x": [0.0, 0.2], "accuracy": [1.0, float("nan")], "wrong_label_rate": [0.0, 0.01]}}}
    data = write_curves(curves_data_path(tmp_path / "c.png"), curves)
    assert data == tmp_path / "c.json"
    back = read_curves(data)
    assert back["opt"]["dropout"]["x"] == [0.0, 0.2] and np.isnan(back["opt"]["dropout"]["accuracy"][1])
    assert main(["plot", str(data), "--out", str(tmp_path / "again.png"), "--json"]) == 0
    j = json.loads(capsys.readouterr().out)
    assert j["layouts"] == ["opt"] and (tmp_path / "again.png").is_file()
    assert main(["plot", str(data), "--out", str(data)]) == 2  # the input is not overwritten


def test_score_plot_writes_the_curves_data_beside_the_picture(body, tmp_path, capsys, monkeypatch):
    """The scoring itself is stubbed (a real run takes minutes): the command's file handling is under test."""
    import layoutopt.scoring as scoring

    curves = {"l": {"dropout": {"x": [0.0, 0.1], "accuracy": [1.0, 0.98], "wrong_label_rate": [0.0, 0.002]}}}
    import layoutopt.commands.score as score_command

    for module in (scoring, score_command):  # the command imports them by name
        monkeypatch.setattr(module, "score_layout", lambda *a, **k: {"accuracy": 1.0})
        monkeypatch.setattr(module, "robustness_curves", lambda *a, **k: curves)
    path = tmp_path / "l.yaml"
    write_layout(path, small_layout(body))
    picture = tmp_path / "curves.png"
    assert main(["score", str(path), "--frames", "5", "--plot", str(picture), "--json"]) == 0
    j = json.loads(capsys.readouterr().out)
    assert j["plot_data"] == str(tmp_path / "curves.json") and picture.is_file()
    assert read_curves(tmp_path / "curves.json") == curves
    assert main(["plot", str(tmp_path / "curves.json"), "--out", str(tmp_path / "redrawn.png")]) == 0
