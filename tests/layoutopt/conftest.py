"""Fixtures shared by the layoutopt tests: the default body (built once per session)."""
import pytest

from body_models.mesh import load_default_body


@pytest.fixture(scope="session")
def body():
    """The embedded default body."""
    return load_default_body()
