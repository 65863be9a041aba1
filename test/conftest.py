"""Shared fixtures: the Table 1 resonator reduced once per test session."""

from __future__ import annotations

import pytest

from mrig_sim.params import ParameterSet
from mrig_sim.resonator.parameters import Geometry, Material
from mrig_sim.resonator.reduction import reduce_structure


@pytest.fixture(scope="session")
def table1_basis():
    """Ritz reduction of the paper's Table 1 disk (n = 3)."""
    return reduce_structure(Geometry(), Material(), 3)


@pytest.fixture(scope="session")
def default_params() -> ParameterSet:
    return ParameterSet()
