"""A fresh machine's first episode: the closed-loop kernels compile in a second process meanwhile.

numba compiles each kernel on its first call and caches it on disk
(`swerve.vehicle.jit`). On a fresh machine the first episode would
compile, one after the other, the model and the open-loop integration
(for the maneuver references) and then the closed loop the ego runs on
(about 3 s more), the trigger's clearance prediction and the monitor's
rectangle checks. The second core is idle meanwhile. `start` launches a
process that runs one ego tick and the other kernels once, and so compiles
and caches them, while this process checks the maneuver library's model
probe and builds its references. `finish` waits for it before the
episode's first tick, which then loads the kernel from the cache. When the
kernel is cached already nothing is started. When the helper fails, the
episode compiles the kernel itself, as it would have without it.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

CLOSED_LOOP_KERNEL = "tracking.track-*.nbi"  # numba's index file of swerve.control.tracking.track
WAIT_S = 120.0


def _cached() -> bool:
    from swerve.vehicle.jit import numba

    return any(Path(numba.config.CACHE_DIR).rglob(CLOSED_LOOP_KERNEL))


def start() -> subprocess.Popen | None:
    """The compiling process, or None when the closed-loop kernel is cached already."""
    if _cached():
        return None
    command = [sys.executable, "-c", "from swerve.scenarios.episode.warmup import one_tick; one_tick()"]
    return subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def finish(process: subprocess.Popen | None) -> None:
    """Wait for `process` (from `start`); a failed or slow helper is left behind, never an error."""
    if process is None:
        return
    try:
        process.wait(timeout=WAIT_S)
    except subprocess.TimeoutExpired:
        process.kill()


def one_tick() -> None:
    """One control tick of a cruising ego: compiles and caches the kernels the episode's loop runs."""
    import numpy as np

    from swerve.control.actuators import ActuatorLimits
    from swerve.control.laws import StaticGainLaw
    from swerve.scenarios.drive.ego import EgoModel, Plan
    from swerve.vehicle import VehicleParams, free_rolling_state

    params = VehicleParams()
    dt, per_tick = 1.0 / 960.0, 8
    rows = 2 * per_tick + 1
    states = np.repeat(free_rolling_state(20.0, params)[None], rows, axis=0)
    states[:, 5] = 20.0 * dt * np.arange(rows)
    plan = Plan("cruise", 0.0, dt, states, np.zeros((rows, 3)), StaticGainLaw(np.zeros((3, 8))))
    ego = EgoModel(states[0], params, dt, per_tick, ActuatorLimits())
    ego.set_plan(plan)
    ego.advance(per_tick)
    from swerve.scenarios.drive import prediction
    from swerve.scenarios.world import overlap

    prediction.load_kernels()  # the trigger's clearance prediction
    overlap.load_kernels()  # the monitor's rectangle checks
