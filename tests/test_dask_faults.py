"""`--dask` to anything that is not a Dask scheduler (issue 22 items 5, 6, 8): one line within --dask-timeout,
no hang, no MemoryError, no `Client.__del__` traceback at exit. Local loopback servers only."""

import http.server
import socket
import subprocess
import sys
import threading
import time

import pytest

pytest.importorskip("distributed")

from w2l_mission.errors import W2LError  # noqa: E402
from w2l_mission.study import connect_dask  # noqa: E402

TIMEOUT_S = 2.0


@pytest.fixture
def http_address():
    """A plain web server: it waits for a request line Dask never sends, then answers 400."""
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.BaseHTTPRequestHandler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield f"tcp://127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    server.server_close()


@pytest.fixture
def banner_address():
    """A server that greets with a banner (as SSH or SMTP do) and keeps the connection open: Dask reads the
    banner's first bytes as a frame length of exabytes."""
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen()
    accepted = []

    def serve():
        while True:
            try:
                conn, _ = listener.accept()
            except OSError:
                return
            conn.sendall(b"SSH-2.0-OpenSSH_9.6p1 Ubuntu-3ubuntu13\r\n")
            accepted.append(conn)

    threading.Thread(target=serve, daemon=True).start()
    yield f"tcp://127.0.0.1:{listener.getsockname()[1]}"
    listener.close()
    for conn in accepted:
        conn.close()


ADDRESSES = ["http_address", "banner_address", "not a url"]


def address_of(request, name: str) -> str:
    return request.getfixturevalue(name) if name.endswith("_address") else name


@pytest.mark.parametrize("name", ADDRESSES)
def test_connect_dask_to_something_else_fails_within_the_timeout(request, name):
    address = address_of(request, name)
    began = time.monotonic()
    with pytest.raises(W2LError) as caught:
        connect_dask(address, TIMEOUT_S)
    elapsed = time.monotonic() - began
    assert elapsed < TIMEOUT_S + 1.0, elapsed
    message = str(caught.value)
    assert message.startswith(f"--dask: cannot reach a Dask scheduler at {address!r} within 2 s")
    assert "\n" not in message and "EiB" not in message


@pytest.mark.parametrize("name", ADDRESSES)
def test_study_with_dask_to_something_else_is_one_line(request, tmp_path, name):
    address = address_of(request, name)
    proc = subprocess.run([sys.executable, "-m", "w2l_mission", "study", "--envs", "training", "--runs", "1",
                           "--planners", "m1", "--dask", address, "--dask-timeout", str(TIMEOUT_S),
                           "-o", str(tmp_path / "s")], capture_output=True, text=True, timeout=120)
    err = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(err) == 1 and err[0].startswith("w2l study: error: --dask: cannot reach a Dask scheduler"), err
    assert not (tmp_path / "s").exists()
