"""docs/targets.md figure 8: fixed-point odometry against the same algorithm in double
precision, on the same counts, over 1 km of mixed driving.

Uses the unit test that computes exactly this (tests/unit/firmware/test_odom.c,
test_odom_update_1km_mixed_driving_within_1mm_of_double: random segments of v, w and
duration, exact wheel angles quantized to 1920-count 16-bit registers, int16 deltas
every 1 ms, odom_update against a double reference fed the same deltas) and reads
the figure it prints. Deterministic (fixed seed).

The Makefile's test binary is built with AddressSanitizer, which cannot map its
shadow memory inside the user-mode Linux guest; when it fails there, the same
source is compiled here without sanitizers (`cc -O1 -g`, the Makefile's test flags
less -fsanitize, against build/rel/libfw.a) and that binary's line is used; the
row says which ran.
"""
from __future__ import annotations

import re

from common import Ctx, Row, main_for, run

BIN = "build/test/bin/test_odom"


def plain_build(ctx: Ctx) -> str:
    exe = str(ctx.path("test_odom_nosan"))
    run(["cc", "-std=c99", "-O1", "-g", "-D_DEFAULT_SOURCE", "-D_POSIX_C_SOURCE=200809L", "-Ifirmware/include",
         "-Ibuild/gen", "-Isim", "tests/unit/firmware/test_odom.c", "build/rel/libfw.a", "-lcmocka", "-lm", "-o", exe],
        timeout=300)
    return exe


def measure(ctx: Ctx) -> list[Row]:
    used = f"`{BIN}`"
    try:
        run(["make", "--no-print-directory", BIN], timeout=600)
        out = run([BIN], timeout=300).stdout
    except RuntimeError:
        used = (f"`{BIN}` cannot run here (AddressSanitizer in the UML guest), so tests/unit/firmware/test_odom.c "
                f"compiled without sanitizers (`cc -O1 -g` + build/rel/libfw.a -lcmocka)")
        out = run([plain_build(ctx)], timeout=300).stdout
    runs = re.findall(r"1 km mixed driving(?:, E_d (\S+))? \((\d+) steps.*?position error (\S+) m "
                      r"\(worst on the way (\S+) m\), heading error (\S+) rad", out)
    if not runs:
        return [Row("8 fixed-point vs double odometry, 1 km", "no figure printed", "<= 1 mm", False,
                    f"`{BIN}` printed no '1 km mixed driving' line")]
    steps = int(runs[0][1])
    final = max(float(r[2]) for r in runs)
    worst = max(float(r[3]) for r in runs)
    head = max(float(r[4]) for r in runs)
    ratios = ", ".join(r[0] or "1" for r in runs)
    return [Row("8 fixed-point vs double odometry, same counts, 1 km mixed driving",
                f"{worst * 1e3:.2g} mm worst ({final * 1e3:.2g} mm at the end)", "<= 1 mm", worst <= 1e-3,
                f"{used} (1 km tests: {steps:,} steps of 1 ms, seeded random "
                f"segments, 1920 CPR 16-bit registers, wheel_diameter_ratio E_d = {ratios}), their printed "
                f"lines; worst over them of the position error sampled every 1024 steps and at the end; "
                f"heading error {head:.2g} rad at most")]


if __name__ == "__main__":
    main_for(measure)
