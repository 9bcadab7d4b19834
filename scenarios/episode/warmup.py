"""A fresh machine's first episode: the closed-loop kernels compile in a second process meanwhile.

numba compiles each kernel on its first call and caches it on disk
(`swerve.vehicle.jit`). On a fresh machine the first episode would
compile, one after the other, the model with the derivatives' and the
open-loop integration's kernels (for the maneuver library's model probe
and references), then the closed loop the ego runs on, the trigger's
clearance prediction and the monitor's rectangle checks. The second core
is idle meanwhile. `start` launches a process that compiles and caches the
rest while this process checks the probe and builds the references:
first the kernels that call no model (the integration step's own parts,
which this process then loads when it compiles the step for its probe, the
clearance and rectangle kernels, the actuator layer's); then it waits until this process has
cached the integration step (`SHARED_KERNEL`, with the model inside it,
which the probe compiles), so that it loads them rather than compiling the
same model on the other core at the same time, and runs one ego tick (the
closed loop). `finish` releases it from that wait (this process is at the
episode's start: whatever is not cached by now will not be) and waits for
it before the episode's first tick, which then loads the kernel from the
cache. When the kernel is cached already nothing is started. When the
helper fails, the episode compiles the kernel itself, as it would have
without it.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

CLOSED_LOOP_KERNEL = "tracking.track-*.nbi"  # numba's index file of swerve.control.tracking.track
#: that of swerve.vehicle.integrate.rk4_step_inplace, the step (and the model) the closed loop calls
SHARED_KERNEL = "integrate.rk4_step_inplace-*.nbi"
WAIT_S = 120.0
SHARED_WAIT_S = 60.0  # [s] the helper's longest wait for the shared kernel (its stdin left open); then it compiles


def _cached(pattern=CLOSED_LOOP_KERNEL) -> bool:
    from swerve.vehicle.jit import numba

    return any(Path(numba.config.CACHE_DIR).rglob(pattern))


def start() -> subprocess.Popen | None:
    """The compiling process, or None when the closed-loop kernel is cached already."""
    if _cached():
        return None
    command = [sys.executable, "-c", "from swerve.scenarios.episode.warmup import one_tick; one_tick()"]
    return subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def finish(process: subprocess.Popen | None) -> None:
    """Release `process` (from `start`) from its wait for the shared kernel and wait for it; a failed or slow
    helper is left behind, never an error."""
    if process is None:
        return
    try:
        process.stdin.close()  # its end of the pipe reads end-of-file: compile the rest now
    except OSError:  # the helper ended already (a broken pipe)
        pass
    try:
        process.wait(timeout=WAIT_S)
    except subprocess.TimeoutExpired:
        process.kill()


def _released() -> threading.Event:
    """Set when this process's stdin reaches its end (`finish` closed it) or cannot be read."""
    released = threading.Event()

    def read():
        try:
            sys.stdin.read()
        except Exception:  # no readable stdin (pytest's, a closed one): nothing to wait for
            pass
        finally:
            released.set()

    threading.Thread(target=read, daemon=True).start()
    return released


def compile_model_free():
    """Compile (or load) the kernels that call no model: the integration step's parts (first: the episode's
    process compiles the step soon), the trigger's clearance prediction, the monitor's rectangle checks and the
    actuator layer, with the argument types the step and `track` call them with.

    Returns the ego's arguments for `closed_loop_tick`.
    """
    import numpy as np

    from swerve.vehicle import VehicleParams, free_rolling_state
    from swerve.vehicle.integrate import _stage, copy_row, substeps_needed

    params = VehicleParams()
    dt, per_tick = 1.0 / 960.0, 8
    x, rows = free_rolling_state(20.0, params), 2 * per_tick + 1
    substeps_needed(x, np.zeros(3), dt, params.kernel_array)
    _stage(x, np.zeros(8), 0.5 * dt, np.empty(8))
    copy_row(x, np.empty((2, 8)), 1)

    from swerve.control.actuators import ActuatorLimits, actuate, delay_command
    from swerve.control.laws import StaticGainLaw
    from swerve.scenarios.drive import prediction
    from swerve.scenarios.drive.ego import EgoModel, Plan
    from swerve.scenarios.world import overlap

    prediction.load_kernels()  # the trigger's clearance prediction
    overlap.load_kernels()  # the monitor's rectangle checks
    states = np.repeat(x[None], rows, axis=0)
    states[:, 5] = 20.0 * dt * np.arange(rows)
    plan = Plan("cruise", 0.0, dt, states, np.zeros((rows, 3)), StaticGainLaw(np.zeros((3, 8))))
    ego = EgoModel(states[0], params, dt, per_tick, ActuatorLimits())
    ego.set_plan(plan)  # the actuator memory (init_actuator)
    raw, applied = np.zeros(3), ego.actuator[:3].copy()
    delay_command(raw, ego.actuator.copy())
    actuate(raw, states[0].copy(), 0.0, per_tick * dt, ego.limits, params.kernel_array, applied)
    return ego, per_tick


def closed_loop_tick(ego, per_tick) -> None:
    """One control tick of the cruising ego of `compile_model_free`: compiles (or loads) the closed loop."""
    ego.advance(per_tick)


def one_tick() -> None:
    """Compile and cache the kernels the episode's loop runs: those that call no model first; then, once the
    episode's process has cached the shared kernel (or released this one, or after SHARED_WAIT_S), the closed
    loop, which loads it."""
    released = _released()
    ego, per_tick = compile_model_free()
    deadline = time.monotonic() + SHARED_WAIT_S
    while not _cached(SHARED_KERNEL) and not released.wait(0.05) and time.monotonic() < deadline:
        pass
    closed_loop_tick(ego, per_tick)
