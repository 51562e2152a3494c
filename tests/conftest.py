"""Shared fixtures: the project's Bebop parameters."""
import pytest

from quad_model import load_params


@pytest.fixture(scope="session")
def params():
    return load_params()
