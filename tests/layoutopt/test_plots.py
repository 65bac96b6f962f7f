"""Robustness curves (layoutopt.plots) and ``layoutopt plot``."""
import argparse
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from layoutopt.commands import plot as plot_command
from layoutopt.plots import AXIS_LABELS, PlotError, check_curves, merge_curves, plot_robustness, read_curves


def curves_for(values):
    x = {"dropout": [0.0, 0.2, 0.4], "ghosts": [0, 10, 30], "sta_mm": [2.0, 5.0, 10.0]}
    return {name: {axis: {"x": xs, "accuracy": [1.0 - q * k for k in range(3)],
                          "wrong_label_rate": [q * k / 10 for k in range(3)]} for axis, xs in x.items()}
            for name, q in values.items()}


def test_one_column_per_axis_one_row_per_metric_one_line_per_layout(tmp_path):
    curves = curves_for({"optimized": 0.01, "symmetric": 0.05})
    fig = plot_robustness(curves, tmp_path / "c.png")
    axes = np.array(fig.axes).reshape(2, 3)
    assert [ax.get_xlabel() for ax in axes[1]] == [AXIS_LABELS["dropout"], AXIS_LABELS["ghosts"], AXIS_LABELS["sta_mm"]]
    assert "(mm)" in axes[1, 2].get_xlabel()
    assert [ax.get_ylabel() for ax in axes[:, 0]] == ["accuracy", "wrong-label rate"]
    for c, axis in enumerate(("dropout", "ghosts", "sta_mm")):
        for r, metric in enumerate(("accuracy", "wrong_label_rate")):
            lines = axes[r, c].get_lines()
            assert [line.get_label() for line in lines] == ["optimized", "symmetric"]
            for line, name in zip(lines, ("optimized", "symmetric")):
                np.testing.assert_allclose(line.get_xdata(), curves[name][axis]["x"])
                np.testing.assert_allclose(line.get_ydata(), 100 * np.array(curves[name][axis][metric]))
    legend = fig.legends[0]
    assert [t.get_text() for t in legend.get_texts()] == ["optimized", "symmetric"]
    assert (tmp_path / "c.png").stat().st_size > 10_000


@settings(max_examples=10, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=6))
def test_lines_carry_the_values(values):
    curves = {"a": {"ghosts": {"x": list(range(len(values))), "accuracy": values, "wrong_label_rate": values}}}
    fig = plot_robustness(curves, metrics=("accuracy",))
    (line,) = fig.axes[0].get_lines()
    np.testing.assert_allclose(line.get_ydata(), 100 * np.asarray(values))


def test_bad_curves_are_named(tmp_path):
    good = curves_for({"opt": 0.01})
    bad = json.loads(json.dumps(good))
    bad["opt"]["ghosts"]["accuracy"] = [1.0, 0.9]
    with pytest.raises(PlotError, match=r"curves: layout 'opt', axis 'ghosts', 'accuracy': expected 3 values \(one per x\), got 2"):
        check_curves(bad)
    with pytest.raises(PlotError, match=r"layout 'opt', axis 'dropout': expected metric 'f1', got only \['accuracy', 'wrong_label_rate'\]"):
        plot_robustness(good, metrics=("f1",))
    with pytest.raises(PlotError, match=r"curves: expected a mapping .*, got list"):
        check_curves([1, 2])
    path = tmp_path / "broken.json"
    path.write_text('{"opt":\n {"dropout": [1, 2,}\n}')
    with pytest.raises(PlotError, match=r"broken\.json line 2: expected JSON, got a syntax error"):
        read_curves(path)


def test_files_are_merged_with_their_names(tmp_path):
    a, b = tmp_path / "run1.json", tmp_path / "run2.json"
    a.write_text(json.dumps(curves_for({"optimized": 0.01})))
    b.write_text(json.dumps({"curves": curves_for({"optimized": 0.02, "symmetric": 0.05})}))
    merged = merge_curves([(str(a), read_curves(a)), (str(b), read_curves(b))])
    assert list(merged) == ["optimized", "optimized (run2)", "symmetric"]


def _run(argv):
    parser = argparse.ArgumentParser(prog="layoutopt")
    plot_command.add_parser(parser.add_subparsers())
    args = parser.parse_args(argv)
    return args.func(args)


def test_plot_command_draws_several_files(tmp_path, capsys):
    a, b = tmp_path / "opt.json", tmp_path / "sym.json"
    a.write_text(json.dumps(curves_for({"optimized": 0.01})))
    b.write_text(json.dumps(curves_for({"symmetric": 0.05})))
    out = tmp_path / "curves.png"
    assert _run(["plot", str(a), str(b), "--out", str(out), "--title", "t"]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {out} (2 layouts)"
    assert out.stat().st_size > 10_000
    with pytest.raises(ValueError, match=r"--out: expected a \.png, \.pdf or \.svg file, got '.*c\.jpg'"):
        _run(["plot", str(a), "--out", str(tmp_path / "c.jpg")])
    with pytest.raises(PlotError, match=r"missing\.json: expected a readable JSON file of curves"):
        _run(["plot", str(tmp_path / "missing.json"), "--out", str(out)])
