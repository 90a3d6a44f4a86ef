"""Shared fixtures for the structures tests (coarse meshes, built once per session)."""

import pytest
from beam_params import H, L

from structures import meshes

@pytest.fixture(scope="session")
def strip_coarse():
    """P2-ready strip, 2 elements through the thickness (h = H/2)."""
    return meshes.clamped_strip(L, H, H / 2)


@pytest.fixture(scope="session")
def unit_square_tri():
    return meshes.rectangle(1.0, 0.5, 0.125)


@pytest.fixture(scope="session")
def unit_square_quad():
    return meshes.rectangle(1.0, 0.5, 0.125, cell="quadrilateral")
