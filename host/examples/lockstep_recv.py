"""A plain python-can script: enable, stream CMD_VELOCITY at 50 Hz, print the pose.

    python examples/lockstep_recv.py -c vcan0              (ddrive-sim in real time)
    python examples/lockstep_recv.py -c vcan0 --lockstep   (ddrive-sim --lockstep)

It uses python-can and cantools only, plus one clock: the wall clock, or a ``SimClock``
of the lockstepped simulator (docs/lockstep.md), and the E2E CRC its protected commands
end in (``ddrive.dbc.e2e_crc``, docs/protocol.md "End-to-end protection"). The loop is the same either way: it
sends, sleeps one period on the clock, and reads what came with ``bus.recv``. In lockstep
the run is as fast as the machine allows and prints the same lines every time.

The SimClock gets a bus of its own on the channel: it reads SIM_CLOCK there while the
script's bus sees every frame as usual.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import cast

import can
import cantools

import ddrive
from ddrive.dbc import e2e_crc

PERIOD_S = 0.02


def sealed(message: cantools.database.can.Message, signals: dict[str, float], counter: int) -> can.Message:
    """A protected command with its alive counter and E2E CRC."""
    data = message.encode({**signals, "e2e_counter": counter & 0x0F, "e2e_crc": 0})
    data = data[:-1] + bytes((e2e_crc(message.frame_id, data),))
    return can.Message(arbitration_id=message.frame_id, is_extended_id=False, data=data)


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-i", "--interface", default="socketcan")
    ap.add_argument("-c", "--channel", default="vcan0")
    ap.add_argument("--lockstep", action="store_true", help="the simulator runs --lockstep")
    ap.add_argument("--seconds", type=float, default=2.0)
    args = ap.parse_args(argv)

    db = cast("cantools.database.can.Database", cantools.database.load_file(str(ddrive.find_dbc())))
    enable = db.get_message_by_name("SET_STATE")
    cmd = db.get_message_by_name("CMD_VELOCITY")
    pose_msg = db.get_message_by_name("ODOM_POSE")

    with can.Bus(interface=args.interface, channel=args.channel) as bus:
        clock_bus = (
            can.Bus(interface=args.interface, channel=args.channel) if args.lockstep else None
        )
        clock = ddrive.SimClock(clock_bus) if clock_bus else ddrive.Clock()
        try:
            bus.send(sealed(enable, {"request": 1}, 0))
            t0 = clock.now()
            ticks = round(args.seconds / PERIOD_S)
            pose = None
            for k in range(1, ticks + 1):
                bus.send(sealed(cmd, {"linear": 0.2, "angular": 0.5}, k))
                clock.sleep_until(t0 + k * PERIOD_S)
                while (msg := bus.recv(timeout=0)) is not None:
                    if msg.arbitration_id == pose_msg.frame_id:
                        pose = cast("dict[str, float]", pose_msg.decode(bytes(msg.data)))
                if k % 25 == 0 and pose is not None:
                    print(f"t {k * PERIOD_S:5.2f} s  x {pose['x']:.4f} m  y {pose['y']:.4f} m  "
                          f"theta {pose['theta']:.4f} rad")
            bus.send(sealed(cmd, {"linear": 0.0, "angular": 0.0}, ticks + 1))
        finally:
            if isinstance(clock, ddrive.SimClock):
                clock.close()
            if clock_bus is not None:
                clock_bus.shutdown()


if __name__ == "__main__":
    main()
