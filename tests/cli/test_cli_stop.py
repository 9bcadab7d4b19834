"""`swerve run` with a controller whose command never returns: the first SIGTERM still ends the run (after the
grace the loop had to end it cleanly), exit 143, one line, no half-written output."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

LOOPER = textwrap.dedent(
    """
    import time
    from pathlib import Path
    from swerve.control.controllers.lqr import LqrController
    from swerve.control.laws import Law

    class _Forever(Law):
        def command(self, time_s, state, reference_state, reference_input):
            Path(__import__("os").environ["LOOPER_MARK"]).write_text("looping")
            while True:
                time.sleep(0.01)

    class Looper(LqrController):
        name = "looper"

        def design(self, reference, params):
            return _Forever()
    """
)
#: [s] Generous bounds on waiting: they catch a hang, they measure nothing.
WAIT_S = 600.0


@pytest.mark.slow
def test_the_first_sigterm_ends_a_run_whose_controller_never_returns(tmp_path):
    (tmp_path / "looper.py").write_text(LOOPER)
    mark, out = tmp_path / "mark", tmp_path / "out"
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]),
        "LOOPER_MARK": str(mark),
    }
    command = [sys.executable, "-m", "swerve", "run", "--controller", "looper:Looper", "--no-video", "--out", str(out)]
    with open(tmp_path / "stderr.txt", "w") as stderr:
        process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=stderr, env=env, cwd=tmp_path)
    try:
        deadline = time.monotonic() + WAIT_S
        while not mark.exists() and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        assert mark.exists(), (tmp_path / "stderr.txt").read_text()
        process.send_signal(signal.SIGTERM)  # once
        process.wait(timeout=WAIT_S)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    err = (tmp_path / "stderr.txt").read_text().strip().splitlines()
    assert process.returncode == 128 + signal.SIGTERM, err
    assert "interrupted by SIGTERM" in err[-1] and "Traceback" not in "\n".join(err)
    assert not out.exists()  # written whole or not at all
