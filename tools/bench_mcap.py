"""MCAP write rate against python-can's .blf writer, CPU time (docs/foxglove.md §6):
.venv/bin/python tools/bench_mcap.py"""

import pathlib
import tempfile
import time

import can
from ddrive.dbc import Protocol
from ddrive.mcap_log import write_mcap

P = Protocol.load()
frames = []
t = 0.0
for i in range(20000):
    for name, sig in (
        ("ODOM_POSE", {"x": i * 1e-4, "y": 0.0, "theta": 0.0}),
        (
            "WHEEL_STATE",
            {
                "left_speed": 1.0,
                "right_speed": 1.0,
                "left_voltage": 1,
                "right_voltage": 1,
            },
        ),
    ):
        m = P.encode(name, 1, sig)
        m.timestamp = t
        t += 0.01
        frames.append(m)
d = pathlib.Path(tempfile.mkdtemp())
t0 = time.process_time()
n = write_mcap(iter(frames), d / "b.mcap")
t1 = time.process_time()
with can.Logger(d / "b.blf") as lg:
    for m in frames:
        lg.on_message_received(m)
t2 = time.process_time()
print(
    f"{n} frames: mcap {n / (t1 - t0):.0f} frames/s, blf {n / (t2 - t1):.0f} frames/s (CPU time)"
)
