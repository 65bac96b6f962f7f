"""The imported packages are this repository's, installed by the distribution ``asymmark``.

PyPI has unrelated packages called ``labeler`` and ``body-models``; these tests
fail if one of them shadows ours.
"""
import importlib
import importlib.metadata as metadata
from importlib import resources
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ["body_models", "labeler", "layoutopt"]


@pytest.mark.parametrize("name", PACKAGES)
def test_package_is_imported_from_this_repository(name):
    module = importlib.import_module(name)
    path = Path(module.__file__).resolve()
    assert path.is_relative_to(REPO), f"{name} imported from {path}, outside {REPO}"
    assert path == REPO / name / "__init__.py"


@pytest.mark.parametrize("name", PACKAGES)
def test_package_is_provided_by_asymmark_only(name):
    providers = set(metadata.packages_distributions().get(name, []))
    assert providers == {"asymmark"}, f"{name} is provided by {sorted(providers)}"


def test_distribution_declares_the_packages_and_console_scripts():
    dist = metadata.distribution("asymmark")
    assert set((dist.read_text("top_level.txt") or "").split()) >= set(PACKAGES)
    scripts = {ep.name: ep.value for ep in dist.entry_points if ep.group == "console_scripts"}
    assert scripts["layoutopt"] == "layoutopt.cli:main"
    assert scripts["labeler"] == "labeler.cli:main"
    assert dist.metadata["Requires-Python"].startswith(">=3.11")


def test_body_data_ships_inside_the_package():
    data = resources.files("body_models").joinpath("data")
    assert data.joinpath("default_body.npz").is_file()
    assert data.joinpath("groups.yaml").is_file()
    size = Path(str(data.joinpath("default_body.npz"))).stat().st_size
    assert 100_000 < size < 1_000_000, f"default_body.npz is {size} bytes, expected a few hundred KB"
