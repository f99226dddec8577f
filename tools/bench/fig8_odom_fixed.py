"""SPEC §6 figure 8: fixed-point odometry against the same algorithm in double
precision, on the same counts, over 1 km of mixed driving.

Uses the unit test that computes exactly this (tests/unit/test_odom.c,
test_odom_update_1km_mixed_driving_within_1mm_of_double: random segments of v, w and
duration, exact wheel angles quantized to 1920-count 16-bit registers, int16 deltas
every 1 ms, odom_update against a double reference fed the same deltas) and reads
the figure it prints. Deterministic (fixed seed).
"""
from __future__ import annotations

import re

from common import Ctx, Row, main_for, run

BIN = "build/test/bin/test_odom"


def measure(ctx: Ctx) -> list[Row]:
    run(["make", "--no-print-directory", BIN], timeout=600)
    out = run([BIN], timeout=300).stdout
    m = re.search(r"1 km mixed driving \((\d+) steps.*?position error (\S+) m \(worst on the way (\S+) m\), "
                  r"heading error (\S+) rad", out)
    if not m:
        return [Row("8 fixed-point vs double odometry, 1 km", "no figure printed", "<= 1 mm", False,
                    f"`{BIN}` printed no '1 km mixed driving' line")]
    steps, final, worst, head = int(m.group(1)), float(m.group(2)), float(m.group(3)), float(m.group(4))
    return [Row("8 fixed-point vs double odometry, same counts, 1 km mixed driving",
                f"{worst * 1e3:.2g} mm worst ({final * 1e3:.2g} mm at the end)", "<= 1 mm", worst <= 1e-3,
                f"`{BIN}` (tests/unit/test_odom.c, 1 km test: {steps:,} steps of 1 ms, seeded random "
                f"segments, 1920 CPR 16-bit registers), its printed line; worst of the position error sampled "
                f"every 1024 steps and at the end; heading error {head:.2g} rad")]


if __name__ == "__main__":
    main_for(measure)
