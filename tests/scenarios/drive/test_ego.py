"""The ego's log, kept per `advance` call and unpacked when read, holds one entry per control tick as before."""

import numpy as np

from swerve.scenarios import load_scenario
from swerve.scenarios.drive.planning import cruising_ego
from swerve.vehicle import VehicleParams


def _ego():
    spec = load_scenario("highway-obstacle")
    ego, planner = cruising_ego(spec, VehicleParams())
    return spec, ego, planner


def test_the_log_has_one_entry_per_control_tick_however_it_is_read():
    spec, ego, _ = _ego()
    per_traffic_step = spec.rates.integration_hz // spec.rates.traffic_hz
    ticks_per_step = spec.rates.control_hz // spec.rates.traffic_hz
    read_as_it_goes = []
    for step in range(60):
        ego.advance(per_traffic_step)
        assert ego.log_length == (step + 1) * ticks_per_step
        if step % 7 == 0:  # a renderer reads what is new now and then
            read_as_it_goes += ego.log_since(len(read_as_it_goes))
        if step == 40:
            last_before = ego.log_since(ego.log_length - 1)[0][1].copy()
            ego.state[0] += 0.5  # the trigger's speed change writes into the state: the log must not move
    read_as_it_goes += ego.log_since(len(read_as_it_goes))
    record = ego.record()
    assert len(read_as_it_goes) == ego.log_length == record["t"].size == 60 * ticks_per_step
    np.testing.assert_array_equal(record["t"], [entry[0] for entry in read_as_it_goes])
    np.testing.assert_array_equal(record["states"], np.array([entry[1] for entry in read_as_it_goes]))
    np.testing.assert_array_equal(record["commands"], np.array([entry[2] for entry in read_as_it_goes]))
    np.testing.assert_array_equal(record["reference"], np.array([entry[3] for entry in read_as_it_goes]))
    assert set(record["plan"]) == {"cruise"}
    # One tick apart, from 0: the times the log always had (start of the call + k fine steps).
    np.testing.assert_allclose(np.diff(record["t"]), 1.0 / spec.rates.control_hz, rtol=0, atol=1e-12)
    assert record["t"][0] == 0.0
    np.testing.assert_array_equal(record["states"][41 * ticks_per_step - 1], last_before)
    np.testing.assert_array_equal(ego.driven_path()[:-1], record["states"][:, [5, 6]])
