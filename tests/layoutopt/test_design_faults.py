"""layoutopt design under faults: SIGTERM, a truncated checkpoint, --resume's seed, bad sizes (issue 13)."""
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from layoutopt.cli import main
from layoutopt.commands.design import MAX_DESIGN_MARKERS
from layoutopt.layout_file import read_layout
from layoutopt.optimize import DesignCheckpoint, load_checkpoint, save_checkpoint


def tiny_args(tmp_path, *extra):
    # 2 starts and a refinement of 20 evaluations, no shortlist to score (the default budget,
    # 6,000 evaluations, and the shortlist's simulated labeling took minutes)
    counts = tmp_path / "counts.yaml"
    counts.write_text("head: 3\nshank_l: 3\nshank_r: 3\n", encoding="utf-8")
    return ["design", "--per-group", str(counts), "--starts", "2", "--evals-per-start", "20", "--max-evals", "60",
            "--shortlist", "1", "--quiet", *extra]


def test_sigterm_writes_the_best_layout_and_a_checkpoint(tmp_path):
    out = tmp_path / "l.yaml"
    counts = tmp_path / "counts.yaml"
    counts.write_text("head: 3\nthorax: 3\npelvis: 3\nshank_l: 3\nshank_r: 3\n", encoding="utf-8")
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "layoutopt.cli", "design", "--per-group", str(counts),
                             "--time-limit-s", "120", "--starts", "6", "--out", str(out)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 90
    buffer = ""
    while time.time() < deadline and "evals" not in buffer:  # the optimizer runs: the bar shows evaluations
        ch = proc.stderr.read(1)
        if not ch:
            break
        buffer += ch
    time.sleep(2)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, (buffer + stderr)[-800:]
    assert "interrupted" in stderr and "wrote" in stdout
    assert read_layout(out).n_markers == 15
    assert load_checkpoint(tmp_path / "l.yaml.checkpoint.npz").seed == 0
    assert [p.name for p in tmp_path.iterdir() if ".tmp" in p.name] == []


def test_truncated_checkpoint_is_a_clear_error(tmp_path, capsys):
    ck = tmp_path / "c.npz"
    save_checkpoint(DesignCheckpoint(seed=3, starts=np.zeros((2, 4)), next_start=1, best_x=np.zeros(4),
                                     best_score=1.0, best_violation_mm=0.0, rng_state="{}",
                                     start_scores=np.zeros(1)), ck)
    data = ck.read_bytes()
    ck.write_bytes(data[: len(data) // 2])
    assert main(tiny_args(tmp_path, "--resume", str(ck), "--out", str(tmp_path / "l.yaml"))) == 2
    err = capsys.readouterr().err
    assert "expected a design checkpoint (npz)" in err and "truncated" in err
    assert not (tmp_path / "l.yaml").exists()


def test_resume_records_the_checkpoints_seed(tmp_path, capsys):
    first = tmp_path / "a.yaml"
    assert main(tiny_args(tmp_path, "--seed", "5", "--out", str(first))) == 0
    ck = tmp_path / "a.yaml.checkpoint.npz"
    assert load_checkpoint(ck).seed == 5
    resumed = tmp_path / "b.yaml"
    assert main(tiny_args(tmp_path, "--seed", "0", "--resume", str(ck), "--out", str(resumed))) == 0
    assert "--seed 0 is ignored" in capsys.readouterr().err
    assert read_layout(resumed).settings["seed"] == 5


@pytest.mark.parametrize("extra, match", [
    (["--time-limit-s", "nan"], "--time-limit-s: expected a positive finite number, got nan"),
    (["--marker-diameter-mm", "0"], "--marker-diameter-mm: expected a positive finite number, got 0"),
    (["--seed", "-1"], "--seed: expected a non-negative integer, got -1"),
])
def test_bad_numbers_are_refused_before_the_design(tmp_path, capsys, extra, match):
    t0 = time.perf_counter()
    assert main(tiny_args(tmp_path, *extra, "--out", str(tmp_path / "l.yaml"))) == 2
    assert match in capsys.readouterr().err
    assert time.perf_counter() - t0 < 5.0  # refused up front, not after the design


def test_sizes_the_machine_cannot_hold_are_refused_with_the_limit(tmp_path, capsys):
    assert main(["design", "--markers", "1000", "--out", str(tmp_path / "l.yaml")]) == 2
    assert f"expected at most {MAX_DESIGN_MARKERS} markers" in capsys.readouterr().err
    counts = tmp_path / "big.yaml"
    counts.write_text("".join(f"{g}: 30\n" for g in ("head", "thorax", "pelvis", "thigh_l", "thigh_r",
                                                       "shank_l", "shank_r")), encoding="utf-8")
    assert main(["design", "--per-group", str(counts), "--out", str(tmp_path / "l.yaml")]) == 2
    assert f"expected at most {MAX_DESIGN_MARKERS} markers in all" in capsys.readouterr().err


def test_out_into_a_missing_folder_or_onto_an_input_is_refused(tmp_path, capsys):
    assert main(tiny_args(tmp_path, "--out", str(tmp_path / "none" / "l.yaml"))) == 2
    assert "no folder" in capsys.readouterr().err
    assert main(tiny_args(tmp_path, "--out", str(tmp_path / "counts.yaml"))) == 2
    assert "got the input" in capsys.readouterr().err
