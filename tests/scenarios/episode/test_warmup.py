"""The warm-up helper (`swerve.scenarios.episode.warmup`): its file patterns name the index files numba writes.

The helper waits for the model's kernel (`MODEL_KERNEL`) before it compiles the closed loop: a pattern that
matched no file would make every fresh machine's first run wait `MODEL_WAIT_S` for nothing.
"""

import time

import numpy as np

from swerve.scenarios.episode import warmup
from swerve.vehicle import VehicleParams, derivatives, free_rolling_state


def test_the_model_is_found_in_the_cache_once_compiled_and_the_tick_caches_the_closed_loop():
    params = VehicleParams()
    # what the episode's process does first (the library's model probe): compiles or loads the model, cached
    derivatives(free_rolling_state(20.0, params), np.zeros(3), params)
    assert warmup._cached(warmup.MODEL_KERNEL)
    started = time.monotonic()
    warmup.one_tick()
    assert time.monotonic() - started < warmup.MODEL_WAIT_S  # it did not wait for a model it could not see
    assert warmup._cached(warmup.CLOSED_LOOP_KERNEL)
