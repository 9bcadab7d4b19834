import numpy as np
import pytest

from swerve.vehicle import VehicleParams, free_rolling_state


@pytest.fixture(scope="session")
def params():
    return VehicleParams()


@pytest.fixture(scope="session")
def cruise(params):
    """Free rolling straight ahead at 70 km/h."""
    return free_rolling_state(70.0 / 3.6, params)


def pytest_configure(config):
    # Tests never read or write the user's cache; one fresh folder per test session.
    import os
    import tempfile

    os.environ["SWERVE_CACHE_DIR"] = tempfile.mkdtemp(prefix="swerve-test-cache-")


@pytest.fixture(scope="session")
def paper_reference(params):
    from swerve.control.reference import reference_maneuver

    return reference_maneuver(params=params)


@pytest.fixture(scope="session")
def default_design(params):
    from swerve.control.design import design_controller

    return design_controller(params=params)


