"""A scheduler address is checked before anything is made, and a scheduler that does not answer is one line in
bounded time: nothing listening, a silent TCP listener, an HTTP server; no results.sqlite made meanwhile."""

from __future__ import annotations

import http.server
import socket
import threading

import pytest

from swerve.cli import main
from swerve.scenarios.suite import sweep as sweep_module
from swerve.scenarios.suite.campaign import load_campaign


@pytest.mark.parametrize(
    "address, fragment",
    [
        ("ws://127.0.0.1:8786", "the scheme 'ws'"),
        ("inproc://127.0.0.1:1", "the scheme 'inproc'"),
        ("inproc://abc", "expected an address"),
        ("tcp://:8786", "expected a host"),
        ("tcp://127.0.0.1:0", "must lie in 1-65535"),
        ("tcp://127.0.0.1:99999", "must lie in 1-65535"),
        ("tls://127.0.0.1:8786", "Dask's TLS settings are not set"),
    ],
)
def test_a_bad_address_is_refused_before_anything_is_made(address, fragment, tmp_path, capsys, monkeypatch):
    for key in ("DASK_DISTRIBUTED__COMM__TLS__CA_FILE", "DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT"):
        monkeypatch.delenv(key, raising=False)
    assert main(["sweep", "smoke", "--out", str(tmp_path / "out"), "--scheduler", address]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and fragment in err, err
    assert not (tmp_path / "out").exists()


@pytest.fixture
def silent_listener():
    """A TCP port that accepts connections and never says anything."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    accepted = []
    stop = threading.Event()

    def accept():
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                accepted.append(server.accept()[0])
            except OSError:
                continue

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    stop.set()
    thread.join()
    for connection in accepted:
        connection.close()
    server.close()


@pytest.fixture
def http_server():
    server = http.server.HTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"tcp://127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    server.server_close()


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.mark.parametrize("kind", ["nothing", "silent", "http"])
def test_a_scheduler_that_does_not_answer_is_one_line_and_nothing_is_made(kind, request, tmp_path, monkeypatch):
    monkeypatch.setattr(sweep_module, "CONNECT_TIMEOUT_S", 2.0)  # the bound, not a measurement: a hang fails here
    address = {
        "nothing": lambda: f"tcp://127.0.0.1:{_free_port()}",
        "silent": lambda: request.getfixturevalue("silent_listener"),
        "http": lambda: request.getfixturevalue("http_server"),
    }[kind]()
    with pytest.raises(ValueError) as refusal:
        sweep_module.sweep(load_campaign("smoke"), tmp_path / "out", scheduler=address, progress=False)
    assert address in str(refusal.value) and len(str(refusal.value).splitlines()) == 1
    assert not (tmp_path / "out").exists()
