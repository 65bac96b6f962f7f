"""The design-session notebook runs headless from top to bottom, and its .py twin matches it."""
import os
from pathlib import Path

import pytest

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOK = NOTEBOOKS / "design_session.ipynb"
TWIN = NOTEBOOKS / "design_session.py"


def test_the_jupytext_twin_has_the_same_cells():
    import jupytext
    notebook = jupytext.read(NOTEBOOK)
    twin = jupytext.read(TWIN)
    cells = [(c.cell_type, c.source.strip()) for c in notebook.cells]
    assert cells == [(c.cell_type, c.source.strip()) for c in twin.cells]
    assert any("TIME_LIMIT_S = " in c.source for c in notebook.cells if "parameters" in c.metadata.get("tags", []))


@pytest.mark.slow
def test_the_design_session_notebook_runs_headless(tmp_path, monkeypatch):
    import nbformat
    import nbclient
    monkeypatch.setenv("PYVISTA_OFF_SCREEN", "true")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    # a shorter session than the notebook's own (20 s of design, 200 frames per curve point: minutes here)
    cell = next(c for c in notebook.cells if "parameters" in c.metadata.get("tags", []))
    for old, new in (("TIME_LIMIT_S = 20 ", "TIME_LIMIT_S = 10 "), ("FRAMES = 200 ", "FRAMES = 60 ")):
        assert old in cell.source, f"the parameters cell has no {old.strip()!r}"
        cell.source = cell.source.replace(old, new)
    client = nbclient.NotebookClient(notebook, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()
    errors = [o for c in notebook.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
    out = tmp_path / "session_output"
    for name in ("suit_layout.yaml", "suit_sheet.pdf", "suit_sheet_page1.png", "curves.png", "curves.json", "body.png"):
        assert (out / name).stat().st_size > 1000, name
    images = [o for c in notebook.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if "image/png" in o.get("data", {})]
    assert len(images) >= 4  # body, 3D view, curves, sheet page
    assert os.environ["PYVISTA_OFF_SCREEN"] == "true"
