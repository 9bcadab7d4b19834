"""A fresh machine's first episode: the closed-loop kernels compile in a second process meanwhile.

numba compiles each kernel on its first call and caches it on disk
(`swerve.vehicle.jit`). On a fresh machine the first episode would
compile, one after the other, the model with the derivatives' and the
open-loop integration's kernels (for the maneuver library's model probe
and references), then the closed loop the ego runs on, the trigger's
clearance prediction and the monitor's rectangle checks. The second core
is idle meanwhile. `start` launches a process that compiles and caches the
rest while this process checks the probe and builds the references: first
the kernels that call no model (the clearance and rectangle kernels), then
it waits until this process has cached the model's own kernel
(`MODEL_KERNEL`, which the probe compiles first), so that it loads the
model rather than compiling it a second time on the other core, and runs
one ego tick (the closed loop). `finish` waits for it before the episode's
first tick, which then loads the kernel from the cache. When the kernel is
cached already nothing is started. When the helper fails, the episode
compiles the kernel itself, as it would have without it.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

CLOSED_LOOP_KERNEL = "tracking.track-*.nbi"  # numba's index file of swerve.control.tracking.track
MODEL_KERNEL = "dynamics._evaluate-*.nbi"  # that of swerve.vehicle.dynamics._evaluate, the model every kernel calls
WAIT_S = 120.0
MODEL_WAIT_S = 30.0  # [s] the helper's longest wait for the model; then it compiles the model itself


def _cached(pattern=CLOSED_LOOP_KERNEL) -> bool:
    from swerve.vehicle.jit import numba

    return any(Path(numba.config.CACHE_DIR).rglob(pattern))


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
    """One control tick of a cruising ego: compiles and caches the kernels the episode's loop runs.

    The kernels that call no model first; then, once the episode's process has cached the model (or after
    MODEL_WAIT_S), the closed loop, which loads it.
    """
    from swerve.scenarios.drive import prediction
    from swerve.scenarios.world import overlap

    prediction.load_kernels()  # the trigger's clearance prediction
    overlap.load_kernels()  # the monitor's rectangle checks
    waited = time.monotonic() + MODEL_WAIT_S
    while not _cached(MODEL_KERNEL) and time.monotonic() < waited:
        time.sleep(0.05)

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
