"""uvicorn's HTTP/1.1 protocol (h11) with a time limit on the request head.

uvicorn's keep-alive timer runs only between a response and the next byte: a client that opens a connection
and sends part of a request line or of its headers (and then nothing, or a byte now and then) holds the
connection forever. :class:`TimedH11Protocol` gives every request head (request line and headers) at most
``GAITLIB_REQUEST_TIMEOUT`` seconds, counted from the connection's opening or from the previous response;
past it the client gets 408 and the connection is closed. The body has the same limit, applied by
:class:`service.errors.BodySizeLimit` (a 408 in the service's JSON error form).

``python -m service`` serves with this protocol; under ``uvicorn`` or ``gunicorn`` directly, uvicorn's own
protocol is used unless ``--http service.protocol:TimedH11Protocol`` is given.
"""

from __future__ import annotations

import asyncio
import functools
import os
from typing import Any

from uvicorn.protocols.http.h11_impl import H11Protocol

__all__ = ["TimedH11Protocol", "REQUEST_TIMEOUT", "request_timeout"]

REQUEST_TIMEOUT = 10.0  # [s] default of GAITLIB_REQUEST_TIMEOUT
TIMEOUT_RESPONSE = (b"HTTP/1.1 408 Request Timeout\r\ncontent-type: application/json\r\nconnection: close\r\n"
                    b"content-length: %d\r\n\r\n%s")


@functools.cache
def request_timeout() -> float:
    """GAITLIB_REQUEST_TIMEOUT of this process [s] (set for its worker processes by ``python -m service``)."""
    return float(os.environ.get("GAITLIB_REQUEST_TIMEOUT", REQUEST_TIMEOUT))


class TimedH11Protocol(H11Protocol):
    """H11Protocol whose request heads must arrive within :func:`request_timeout` seconds."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._head_timer: asyncio.TimerHandle | None = None

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._arm_head_timer()

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm_head_timer()
        super().connection_lost(exc)

    def handle_events(self) -> None:
        cycle = self.cycle
        super().handle_events()
        if self.cycle is not cycle:  # a whole request head was parsed: a new request-response cycle began
            self._disarm_head_timer()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        if not self.transport.is_closing():
            self._arm_head_timer()  # for the next request on this connection

    def _arm_head_timer(self) -> None:
        self._disarm_head_timer()
        self._head_timer = self.loop.call_later(request_timeout(), self._head_timed_out)

    def _disarm_head_timer(self) -> None:
        if self._head_timer is not None:
            self._head_timer.cancel()
            self._head_timer = None

    def _head_timed_out(self) -> None:
        self._head_timer = None
        if self.transport.is_closing() or (self.cycle is not None and not self.cycle.response_complete):
            return  # closed, or a request is being answered
        if self.conn.trailing_data[0]:  # part of a head came
            body = (b'{"detail":"the request head (request line and headers) did not arrive within %g s",'
                    b'"errors":[]}' % request_timeout())
            self.transport.write(TIMEOUT_RESPONSE % (len(body), body))
        self.transport.close()
