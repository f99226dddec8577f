"""Building the python-can bus: SocketCAN (vcan0), socketcand (``ddrive-sim --socketcand``)
or any other python-can interface, in one place.

``bus_kwargs`` says what ``can.Bus`` gets; ``parse_socketcand`` reads the
``socketcand HOST:PORT`` line the simulator prints once it listens. The socketcand client
is python-can's own, unmodified (docs/simulator.md §8).
"""

from __future__ import annotations

from typing import Any

from .errors import BusError, DdriveError

SOCKETCAND = "socketcand"
#: Where ``ddrive-sim --socketcand PORT`` listens unless told otherwise.
DEFAULT_HOST = "127.0.0.1"


def bus_kwargs(
    interface: str, channel: str, host: str | None = None, port: int | None = None
) -> dict[str, Any]:
    """The keyword arguments of ``can.Bus`` for ``interface``/``channel``; ``host`` and
    ``port`` are socketcand's (the port is required there, the host defaults to loopback)
    and refused with any other interface."""
    kwargs: dict[str, Any] = {"interface": interface, "channel": channel}
    if interface == SOCKETCAND:
        if port is None:
            raise DdriveError(
                "-i socketcand needs --port PORT: the one `ddrive-sim --socketcand PORT` "
                "printed as `socketcand HOST:PORT`"
            )
        kwargs.update(host=host or DEFAULT_HOST, port=port)
    elif host is not None or port is not None:
        raise DdriveError(f"--host/--port are for -i socketcand, not -i {interface}")
    return kwargs


def parse_socketcand(line: str) -> tuple[str, int]:
    """``(host, port)`` from the simulator's ``socketcand HOST:PORT`` line."""
    words = line.split()
    if len(words) != 2 or words[0] != SOCKETCAND or ":" not in words[1]:
        raise DdriveError(f"not a `socketcand HOST:PORT` line: {line.strip()!r}")
    host, _, port = words[1].rpartition(":")
    return host, int(port)


def probe(host: str, port: int, timeout: float = 5.0) -> None:
    """Fail at once, with one line, when nothing listens at host:port: python-can's client
    retries a refused connect for 10 s in a busy loop. The server sees one connection come
    and go."""
    import socket

    try:
        socket.create_connection((host, port), timeout=timeout).close()
    except OSError as exc:
        raise BusError(
            f"no socketcand server at {host}:{port} ({exc.strerror or exc}): is "
            "`ddrive-sim --socketcand PORT` running, and is this the port it printed?"
        ) from exc


def open_bus(interface: str, channel: str, host: str | None = None, port: int | None = None) -> Any:
    """``can.Bus`` for the arguments of ``bus_kwargs``."""
    import can

    kwargs = bus_kwargs(interface, channel, host, port)
    if interface == SOCKETCAND:
        quiet_socketcand_client()
        probe(kwargs["host"], kwargs["port"])
    return can.Bus(**kwargs)


def quiet_socketcand_client() -> None:
    """python-can's socketcand client logs a WARNING each time one TCP read ends inside a
    frame's text ("Got incomplete message"), which a stream does all the time; errors
    still show."""
    import logging

    logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)
