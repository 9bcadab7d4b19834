import numpy as np
import pytest

from vehicle import VehicleParams, free_rolling_state


@pytest.fixture(scope="session")
def params():
    return VehicleParams()


@pytest.fixture(scope="session")
def cruise(params):
    """Free rolling straight ahead at 70 km/h."""
    return free_rolling_state(70.0 / 3.6, params)


def lane_change_steer(t, amplitude=0.042, start_s=0.5, period_s=3.0):
    """The paper's steering profile shape: one sine period (two half-sine lobes) [rad]."""
    t = np.asarray(t, dtype=float)
    phase = (t - start_s) / period_s
    return np.where((phase > 0.0) & (phase < 1.0), amplitude * np.sin(2.0 * np.pi * phase), 0.0)


def pytest_configure(config):
    # Tests never read or write the user's cache; one fresh folder per test session.
    import os
    import tempfile

    os.environ["SWERVE_CACHE_DIR"] = tempfile.mkdtemp(prefix="swerve-test-cache-")


@pytest.fixture(scope="session")
def paper_reference(params):
    from control.reference import reference_maneuver

    return reference_maneuver(params=params)


@pytest.fixture(scope="session")
def default_design(params):
    from control.design import design_controller

    return design_controller(params=params)


