"""Vehicle-model benchmark (run by hand): derivative cost, 6 s runs at 1 ms, single and batch of 1000.

    python benchmarks/vehicle.py [--smoke] [--json]

The baseline, measured in the same run, is the very same code interpreted by
Python (NUMBA_DISABLE_JIT=1 in a child process), on a shorter run extrapolated
per step; the batch is also run on one core (numba.set_num_threads(1)) for the
ratio. Targets (2-core machine): single 6 s run <= 0.1 s, 1000 runs <= 6 s.

`--smoke` runs every part at tiny sizes (a 0.2 s run, a batch of 10, 20
interpreted steps, a few repeats) in seconds and asserts nothing about time:
it is CI's check that this script still runs. Its figures mean nothing.
"""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numba
import numpy as np

from swerve.control.reference import steering_profile
from swerve.vehicle import VehicleParams, derivatives, free_rolling_state, simulate

DT, DURATION = 1e-3, 6.0


def steering_inputs(steps):
    """The paper's lane-change steering (two 0.042 rad lobes over 3 s from 0.5 s), zero torque."""
    t = DT * np.arange(steps)
    steer = steering_profile(t, (0.042, 0.042), 0.5, 3.0)
    return np.stack([steer, np.zeros_like(t), np.zeros_like(t)], axis=1)


def best_of(repeats, function):
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        function()
        times.append(time.perf_counter() - started)
    return min(times)


def interpreted_step_cost(steps):
    root = str(Path(__file__).resolve().parents[1])
    code = (
        f"import sys, time; sys.path.insert(0, {root!r});"
        "from benchmarks.vehicle import steering_inputs, DT;"
        "from swerve.vehicle import VehicleParams, free_rolling_state, simulate;"
        f"p = VehicleParams(); u = steering_inputs({steps:d}); x = free_rolling_state(70/3.6, p);"
        f"t0 = time.perf_counter(); simulate(x, u, DT, p); print((time.perf_counter() - t0) / {steps:d})"
    )
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main():
    smoke = "--smoke" in sys.argv
    duration, batch, repeats, interpreted = (0.2, 10, 3, 20) if smoke else (DURATION, 1000, None, 300)
    params = VehicleParams()
    x0 = free_rolling_state(70 / 3.6, params)
    steps = int(round(duration / DT))
    inputs = steering_inputs(steps)
    u = inputs[steps // 6]  # 1 s into the 6 s run: the first lobe
    simulate(x0, inputs[:10], DT, params)  # compile
    derivatives(x0, u, params)
    batch_states = np.tile(x0, (batch, 1))
    derivatives(batch_states, u, params)
    simulate(batch_states, inputs[:10], DT, params)  # compile the batch kernel too: not in the timed run

    call_single = best_of(repeats or 2000, lambda: derivatives(x0, u, params))
    call_batch = best_of(repeats or 50, lambda: derivatives(batch_states, u, params))
    single_run = best_of(repeats or 5, lambda: simulate(x0, inputs, DT, params))
    per_eval = single_run / (4 * steps)
    batch_run = best_of(1, lambda: simulate(batch_states, inputs, DT, params))
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    batch_one_core = best_of(1, lambda: simulate(batch_states, inputs, DT, params))
    numba.set_num_threads(threads)
    baseline_step = interpreted_step_cost(interpreted)
    results = {
        "derivatives_call_single_us": call_single * 1e6,
        "derivatives_call_batch1000_us_per_state": call_batch / batch * 1e6,
        "rk4_stage_in_loop_us": per_eval * 1e6,
        "single_6s_run_s": single_run,
        "single_real_time_factor": duration / single_run,
        "batch1000_6s_runs_s": batch_run,
        "batch1000_one_core_s": batch_one_core,
        "batch_threads": threads,
        "interpreted_baseline_6s_run_s": baseline_step * steps,
        "speedup_vs_interpreted": baseline_step * steps / single_run,
    }
    run = f"{duration:g} s steering run at 1 ms"
    if smoke:
        print(f"smoke: tiny sizes ({duration:g} s runs, a batch of {batch}), the figures mean nothing")
    print(f"derivatives(), one state (incl. Python call)  {results['derivatives_call_single_us']:8.2f} us")
    print(
        f"derivatives(), batch of {batch}, per state       {results['derivatives_call_batch1000_us_per_state']:8.3f} us"
    )
    print(f"one RK4 stage inside the compiled loop        {results['rk4_stage_in_loop_us']:8.3f} us")
    print(
        f"{run}, single              {single_run:8.4f} s  "
        f"(target <= 0.1 s for 6 s; {duration / single_run:.0f}x real time)"
    )
    print(f"{run}, batch of {batch}       {batch_run:8.2f} s  (target <= 6 s for 1000; {threads} threads)")
    print(
        f"same batch on one core                        {batch_one_core:8.2f} s  "
        f"(ratio one core / {threads} threads {batch_one_core / batch_run:.2f})"
    )
    print(
        f"same run interpreted (NUMBA_DISABLE_JIT=1)    {baseline_step * steps:8.2f} s  "
        f"(extrapolated from {interpreted} steps)"
    )
    print(f"ratio interpreted / compiled                  {results['speedup_vs_interpreted']:8.0f}x")
    if "--json" in sys.argv:
        print(json.dumps(results))


if __name__ == "__main__":
    main()
