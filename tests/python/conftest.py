"""Fixtures of the Python tests (the package must be installed: scripts/test-python.sh)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

import thruster_biped


@pytest.fixture
def env() -> Iterator[thruster_biped.ThrusterBipedEnv]:
    """The raw (unwrapped) single environment with the default keywords."""
    e = thruster_biped.ThrusterBipedEnv()
    yield e
    e.close()


@pytest.fixture(autouse=True, scope="session")
def _installed_package_not_source_tree() -> None:
    """The tests exercise the installed wheel, not `envs/` (which has no compiled `_core`)."""
    assert hasattr(thruster_biped._core, "Simulator"), thruster_biped.__file__
