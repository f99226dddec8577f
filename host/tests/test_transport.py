"""ddrive.transport: what can.Bus gets for each interface, and the simulator's
``socketcand HOST:PORT`` line (no bus is opened here)."""

from __future__ import annotations

import socket

import pytest

from ddrive.errors import BusError, DdriveError
from ddrive.transport import bus_kwargs, parse_socketcand, probe


def test_socketcand_gets_host_and_port_loopback_by_default() -> None:
    assert bus_kwargs("socketcand", "vcan0", None, 29536) == {
        "interface": "socketcand",
        "channel": "vcan0",
        "host": "127.0.0.1",
        "port": 29536,
    }
    assert bus_kwargs("socketcand", "vcan0", "10.0.0.2", 1)["host"] == "10.0.0.2"


def test_socketcand_without_port_and_host_options_elsewhere_are_refused() -> None:
    with pytest.raises(DdriveError, match="needs --port"):
        bus_kwargs("socketcand", "vcan0")
    with pytest.raises(DdriveError, match="are for -i socketcand"):
        bus_kwargs("socketcan", "vcan0", port=5)
    assert bus_kwargs("virtual", "x") == {"interface": "virtual", "channel": "x"}


def test_the_simulators_line() -> None:
    assert parse_socketcand("socketcand 127.0.0.1:40001\n") == ("127.0.0.1", 40001)
    with pytest.raises(DdriveError):
        parse_socketcand("ddrive-sim: lockstep on vcan0, node 1: waiting for SIM_STEP")


def test_probe_refused_port_is_one_line_at_once() -> None:
    with socket.socket() as s:  # a port of ours that listens on nothing
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        with pytest.raises(BusError, match=f"no socketcand server at 127.0.0.1:{port}"):
            probe("127.0.0.1", port)


def test_cli_port_out_of_range_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    from ddrive.cli import main

    assert main(["-i", "socketcand", "--port", "70000", "status"]) == 2
    assert "is not a TCP port (1..65535)" in capsys.readouterr().err
