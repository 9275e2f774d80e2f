"""Graceful shutdown with ``--workers 2`` (issue 29): on SIGTERM new connections are refused at once, while a
request in flight is still answered; a request that does not finish within ``--shutdown-timeout`` is cancelled
and the service stops anyway; the exit status is 0 and no semaphore is reported leaked.

The request in flight is one whose body the test holds back: the worker has read its head (the server side of
the connection has no unread bytes left, read from /proc/net/tcp), so it is being answered, and it cannot finish
before the test sends the rest. Nothing here depends on the machine's speed: every wait is a hang guard."""

from __future__ import annotations

import errno
import json
import signal
import socket
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from _service_support import HTTP_TIMEOUT, NO_LIMIT, START_TIMEOUT, Server, run_server, wait_for

BODY = json.dumps({"v1": 0.28, "v2": 0.30, "steps": 3, "method": "same_surface"}).encode()
HELD_BACK = 5  # bytes of the body sent only after the signal
REFUSED_GUARD = 120.0  # [s] hang guard: the listening socket is closed within moments of the signal


def _port(server: Server) -> int:
    return int(server.base_url.rsplit(":", 1)[1])


def _unread(server_port: int, client_port: int) -> int | None:
    """Bytes the server has not read yet on its side of the connection from ``client_port`` (None: not there)."""
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        fields = line.split()
        local, remote = fields[1], fields[2]
        if int(local.split(":")[1], 16) == server_port and int(remote.split(":")[1], 16) == client_port:
            return int(fields[4].split(":")[1], 16)
    return None


@contextmanager
def request_in_flight(server: Server) -> Iterator[socket.socket]:
    """A POST /v1/plans whose last bytes are held back, once the server has read all the rest."""
    sock = socket.create_connection(("127.0.0.1", _port(server)), timeout=HTTP_TIMEOUT)
    try:
        head = (f"POST /v1/plans HTTP/1.1\r\nHost: test\r\nContent-Type: application/json\r\n"
                f"Content-Length: {len(BODY)}\r\n\r\n").encode()
        sock.sendall(head + BODY[:-HELD_BACK])
        client_port = sock.getsockname()[1]
        wait_for(lambda: _unread(_port(server), client_port) == 0, "the worker read the request's head")
        yield sock
    finally:
        sock.close()


def _refused(port: int) -> bool:
    try:
        socket.create_connection(("127.0.0.1", port), timeout=HTTP_TIMEOUT).close()
    except OSError as exc:
        return exc.errno == errno.ECONNREFUSED
    return False


def _response(sock: socket.socket) -> bytes:
    data = b""
    while chunk := sock.recv(65536):
        data += chunk
    return data


def _exit_status(server: Server) -> int:
    try:
        return server.process.wait(timeout=START_TIMEOUT)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"the service did not stop:\n{server.output()}") from None


@pytest.mark.slow
def test_sigterm_with_two_workers_refuses_new_connections_and_answers_the_request_in_flight(
        library_path: Path, tmp_path: Path) -> None:
    with run_server(library_path, tmp_path, workers=2, request_timeout=NO_LIMIT, shutdown_timeout=3600) as server:
        with request_in_flight(server) as sock:
            server.process.send_signal(signal.SIGTERM)
            wait_for(lambda: _refused(_port(server)), "new connections refused while a request is in flight",
                     REFUSED_GUARD)
            assert server.process.poll() is None  # still finishing the request in flight
            sock.sendall(BODY[-HELD_BACK:])
            answer = _response(sock)
        status = _exit_status(server)
    head, _, body = answer.partition(b"\r\n\r\n")
    assert head.startswith(b"HTTP/1.1 200"), answer[:500]
    assert json.loads(body)["J2"] > 0
    assert status == 0, server.output()
    assert "leaked" not in server.output(), server.output()


@pytest.mark.slow
def test_a_request_in_flight_longer_than_the_shutdown_timeout_is_cancelled_and_the_service_stops(
        library_path: Path, tmp_path: Path) -> None:
    with run_server(library_path, tmp_path, workers=2, request_timeout=NO_LIMIT, shutdown_timeout=1) as server:
        with request_in_flight(server) as sock:  # never finished
            server.process.send_signal(signal.SIGTERM)
            status = _exit_status(server)
            assert _response(sock) is not None  # the connection is closed
    assert status == 0, server.output()
    assert "timeout graceful shutdown exceeded" in server.output(), server.output()
    assert "leaked" not in server.output(), server.output()
