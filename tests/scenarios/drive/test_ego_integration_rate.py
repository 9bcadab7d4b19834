"""The default integration rate is converged: a quarter of it keeps the ego's path within 1 cm.

Issue 11 allows a lower integration rate for speed only if the ego's path on
the default scenario (`swerve run`: highway-obstacle on highway-env) stays
within 1 cm of the 960 Hz one at every control tick. The default stays at
960 Hz (the SUMO loop gains 0.05-0.10 of its ratio at 480-240 Hz, not enough
to matter, README "Performance"); this test shows what a change would have to
keep: at 240 Hz the path stays within 1 cm of 960 Hz (measured 4.4 mm; 480 Hz
1.5 mm), with the same decision and outcome.
"""

import numpy as np

from swerve.scenarios import load_scenario
from swerve.scenarios.episode.runner import run_episode
from swerve.vehicle.state import X, Y

TOLERANCE_M = 0.01
DEFAULT_SCENARIO, DEFAULT_ENGINE = "highway-obstacle", "highway-env"


def test_a_quarter_of_the_default_rate_keeps_the_path_within_1_cm():
    spec = load_scenario(DEFAULT_SCENARIO)
    coarse_hz = spec.rates.integration_hz // 4
    reference = run_episode(spec, DEFAULT_ENGINE, video=False)
    coarser = run_episode(
        load_scenario(DEFAULT_SCENARIO, [f"rates.integration_hz={coarse_hz}"]), DEFAULT_ENGINE, video=False
    )
    a, b = reference.record, coarser.record
    np.testing.assert_allclose(a["t"], b["t"], rtol=0, atol=1e-9)  # the same control ticks
    apart = np.hypot(a["states"][:, X] - b["states"][:, X], a["states"][:, Y] - b["states"][:, Y])
    assert apart.max() < TOLERANCE_M, f"{coarse_hz} Hz strays {apart.max():.4f} m from {spec.rates.integration_hz} Hz"
    assert apart.max() > 0.0  # the rates really differ
    assert coarser.summary["side"] == reference.summary["side"]
    assert coarser.summary["collided"] == reference.summary["collided"]
