"""The warm-up helper (`swerve.scenarios.episode.warmup`): what it compiles first is what the closed loop
calls, its file patterns name the index files numba writes, and `finish` releases it from its wait.

The helper waits for the shared kernel (`SHARED_KERNEL`) before it compiles the closed loop: a pattern that
matched no file would make it wait until the episode releases it, and compile the model a second time.
"""

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from swerve.scenarios.episode import warmup
from swerve.vehicle import VehicleParams, free_rolling_state, simulate
from swerve.vehicle.jit import numba

# in a cache without the integration step's, the actuator and the closed-loop kernels (the model and the rest
# loaded): the kernels compiled first have the argument types the step (compiled by the episode's process for its
# probe) and the closed loop call them with, so that neither compiles them again
CHECK = """
import numpy as np

from swerve.control import actuators
from swerve.scenarios.episode import warmup
from swerve.vehicle import VehicleParams, free_rolling_state, integrate, simulate

kernels = (
    integrate.substeps_needed, integrate._stage, actuators.actuate, actuators.delay_command, actuators.init_actuator
)
ego, per_tick = warmup.compile_model_free()
before = [len(kernel.signatures) for kernel in kernels]
rows = len(integrate.copy_row.signatures)
params = VehicleParams()
simulate(free_rolling_state(20.0, params), np.zeros((2, 3)), 1.0 / 960.0, params)  # the probe's
warmup.closed_loop_tick(ego, per_tick)
after = [len(kernel.signatures) for kernel in kernels]
assert before == after == [1, 1, 1, 1, 1], (before, after)
added = integrate.copy_row.signatures[rows:]  # copy_row(x, rows, 0): a literal index, a signature of its own
assert rows == 1 and all("Literal" in str(signature) for signature in added), integrate.copy_row.signatures
assert warmup._cached(warmup.CLOSED_LOOP_KERNEL)
"""


def test_the_shared_kernel_is_found_once_compiled_and_the_kernels_compiled_first_are_those_called(tmp_path):
    params = VehicleParams()
    # what the episode's process does first (the library's model probe): compiles or loads the step, cached
    simulate(free_rolling_state(20.0, params), np.zeros((2, 3)), 1.0 / 960.0, params)
    assert warmup._cached(warmup.SHARED_KERNEL)
    cache = Path(numba.config.CACHE_DIR)
    copy = tmp_path / cache.name  # the folder `swerve.vehicle.jit` names below $NUMBA_CACHE_DIR
    shutil.copytree(cache, copy)
    removed = [path for pattern in ("integrate.*", "actuators.*", "tracking.*") for path in copy.rglob(pattern)]
    assert removed
    for path in removed:
        path.unlink()
    environment = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    subprocess.run([sys.executable, "-c", CHECK], env=environment, check=True, timeout=600)


def test_finish_releases_a_helper_from_its_wait():
    # a helper that waits on its stdin as `one_tick` does, for longer than the test could
    code = (
        "import sys; from swerve.scenarios.episode.warmup import _released; sys.exit(0 if _released().wait(60) else 1)"
    )
    helper = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE)
    time.sleep(0.5)
    warmup.finish(helper)
    assert helper.returncode == 0  # released: its 60 s wait ended early (exit 0), not by running out (exit 1)
