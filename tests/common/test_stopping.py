"""SIGINT and SIGTERM as one stop request: raising at once, or recorded and honoured at the command's safe points."""

from __future__ import annotations

import os
import signal

import pytest

from swerve.common.stopping import STOP, Stop, hold


@pytest.fixture
def stop():
    request = Stop()
    yield request
    request.uninstall()


def _send(number) -> None:
    os.kill(os.getpid(), number)  # handled in this (main) thread before os.kill returns to the test's next line


def test_raising_turns_sigterm_into_the_interrupt_sigint_is(stop):
    stop.install(deferring=False)
    with pytest.raises(KeyboardInterrupt, match="SIGTERM"):
        _send(signal.SIGTERM)
    assert stop.received == "SIGTERM" and stop.exit_status == 143


def test_deferring_records_the_first_signal_and_the_safe_points_stop(stop):
    stop.install(deferring=True)
    _send(signal.SIGINT)  # recorded, nothing raised
    assert stop.received == "SIGINT" and stop.exit_status == 130
    with pytest.raises(KeyboardInterrupt, match="SIGINT"):
        stop.check()
    with pytest.raises(KeyboardInterrupt, match="SIGINT"), stop.interruptible():
        pass  # an interruptible block checks first
    with pytest.raises(KeyboardInterrupt, match="SIGINT"):
        _send(signal.SIGTERM)  # a second signal stops at once; the first one's name is kept
    assert stop.sleep(0.0)


def test_an_interruptible_block_is_interrupted_at_once(stop):
    stop.install(deferring=True)
    assert not stop.sleep(0.0)
    stop.check()  # nothing received: no stop
    with pytest.raises(KeyboardInterrupt, match="SIGTERM"), stop.interruptible():
        _send(signal.SIGTERM)
    with pytest.raises(KeyboardInterrupt, match="SIGTERM"):
        _send(signal.SIGINT)  # a second signal outside the block: at once too


def test_uninstall_gives_the_previous_handlers_back():
    before = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    request = Stop()
    request.install(deferring=True)
    assert signal.getsignal(signal.SIGTERM) != before[0]
    request.uninstall()
    assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)) == before and not request.deferring
    assert request.received is None


def test_the_hold_hook_waits_for_a_signal_only_at_its_point(tmp_path, monkeypatch):
    held = tmp_path / "held"
    monkeypatch.setenv("SWERVE_HOLD_AT", f"somewhere:{held}")
    hold("elsewhere")
    assert not held.exists()
    monkeypatch.setattr(STOP, "received", "SIGTERM")  # as if it had come: the hold returns at once
    hold("somewhere")
    assert held.read_text().strip() == str(os.getpid())
