"""Issue 13 audit: layoutopt design prints its result as JSON; check refuses layouts it cannot measure in time."""
import json

import pytest
from layouts import ALL_GROUPS, full_layout

from body_models.mesh import load_default_body
from layoutopt.cli import main
from layoutopt.layout_check import MAX_CHECK_MARKERS, check_layout
from layoutopt.layout_file import LayoutError, write_layout

GROUPS = ALL_GROUPS


def test_check_refuses_more_markers_than_it_can_measure_naming_the_limit(tmp_path, capsys):
    big = full_layout(load_default_body(), MAX_CHECK_MARKERS // len(GROUPS) + 1)
    assert big.n_markers > MAX_CHECK_MARKERS
    with pytest.raises(LayoutError, match=rf"expected at most {MAX_CHECK_MARKERS} markers to check .* got "
                                          rf"{big.n_markers}"):
        check_layout(big)
    path = tmp_path / "big.yaml"
    write_layout(path, big)
    assert main(["check", str(path), "--json"]) == 2
    assert f"expected at most {MAX_CHECK_MARKERS} markers to check" in capsys.readouterr().err


def test_design_prints_its_result_as_json(tmp_path, capsys):
    per_group = tmp_path / "tiny.yaml"
    per_group.write_text("thigh_l: 3\nthigh_r: 3\nshank_l: 3\n")
    out = tmp_path / "l.yaml"
    assert main(["design", "--per-group", str(per_group), "--max-evals", "20", "--shortlist", "1", "--workers", "0",
                 "--quiet", "--json", "--out", str(out)]) == 0
    lines = [l for l in capsys.readouterr().out.splitlines() if l.strip()]
    assert len(lines) == 1
    d = json.loads(lines[0])
    assert d["output"] == str(out) and d["n_markers"] == 9 and d["stopped_by"] == "budget" and d["n_evals"] == 20
    assert d["seed"] == 0 and d["interrupted"] is False and "congruence_margin_mm" in d and out.is_file()


def test_a_directory_given_as_a_layout_says_so(tmp_path, capsys):
    assert main(["check", str(tmp_path)]) == 2
    assert f"{tmp_path}: expected a readable layout file, got a directory" in capsys.readouterr().err
