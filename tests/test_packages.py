"""The imported packages are this repository's, installed by the distribution ``asymmark``.

PyPI has unrelated packages called ``labeler`` and ``body-models``; these tests
fail if one of them shadows ours.
"""
import importlib
import importlib.metadata as metadata
import inspect
import pkgutil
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


ERROR_BASES = {"body_models": "BodyModelError", "labeler": "LabelerError", "layoutopt": "LayoutoptError"}


@pytest.mark.parametrize("name", PACKAGES)
def test_every_exception_derives_from_its_package_base(name):
    base = getattr(importlib.import_module(f"{name}.errors"), ERROR_BASES[name])
    assert issubclass(base, ValueError)
    package = importlib.import_module(name)
    classes = {}
    for info in pkgutil.walk_packages(package.__path__, f"{name}."):
        module = importlib.import_module(info.name)
        for cls in vars(module).values():
            if inspect.isclass(cls) and issubclass(cls, BaseException) and cls.__module__ == info.name:
                classes[f"{info.name}.{cls.__name__}"] = cls
    assert len(classes) > 5
    # a failed write is an OSError (body_models.files), not bad input
    stray = sorted(n for n, c in classes.items() if not issubclass(c, base) and n != "body_models.files.FileWriteError")
    assert stray == [], f"exceptions not derived from {base.__name__}: {stray}"
    if name == "body_models":
        assert issubclass(classes["body_models.files.FileWriteError"], OSError)
