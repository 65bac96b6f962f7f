"""The package layers: body_models <- labeler <- layoutopt; a lower layer never imports a higher one."""
import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
ORDER = ["body_models", "labeler", "layoutopt"]
# Heavy or optional libraries stay at the edges: the only modules that import them at all.
EDGE_LIBRARIES = {
    "pyvista": {"body_models/viz.py", "layoutopt/viz.py", "layoutopt/sheet.py"},
    "nlopt": {"layoutopt/optimize.py"},
    "ezc3d": {"labeler/c3d_files.py"},  # the C3D format module
    "yaml": {"body_models/yamlfiles.py"},  # the one YAML layer: every YAML file is read and written there
}


def _imports(path):
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node, alias.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node, node.module.split(".")[0]


@pytest.mark.parametrize("package", ORDER)
def test_lower_layers_never_import_higher_ones(package):
    higher = set(ORDER[ORDER.index(package) + 1:])
    offenders = [
        f"{path.relative_to(REPO)}:{node.lineno} imports {name}"
        for path in sorted((REPO / package).rglob("*.py"))
        for node, name in _imports(path)
        if name in higher
    ]
    assert offenders == []


@pytest.mark.parametrize("package", ORDER)
def test_package_code_never_reads_the_shared_folder(package):
    offenders = [
        str(path.relative_to(REPO))
        for path in sorted((REPO / package).rglob("*.py"))
        if "../shared" in path.read_text(encoding="utf-8") or "shared/data" in path.read_text(encoding="utf-8")
    ]
    assert offenders == []


def test_layer_check_sees_a_violation(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("import os\nfrom layoutopt.cli import main\n", encoding="utf-8")
    assert [name for _, name in _imports(bad)] == ["os", "layoutopt"]


@pytest.mark.parametrize("library", sorted(EDGE_LIBRARIES))
def test_heavy_libraries_stay_at_the_edges(library):
    users = {
        str(path.relative_to(REPO))
        for package in ORDER
        for path in (REPO / package).rglob("*.py")
        for _, name in _imports(path)
        if name == library
    }
    assert users <= EDGE_LIBRARIES[library]
