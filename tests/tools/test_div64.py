"""The firmware's own divisions (firmware/board/cortex-m/div64.S, linked in place of libgcc's
__udivmoddi4, __divdi3 and, on the M0+, __udivsi3) give C's results: quotient truncated toward zero,
remainder with the numerator's sign, for unsigned and signed operands.

A bare Thumb program, compiled for the Cortex-M0+ with arm-none-eabi-gcc and linked with
div64.S, divides tables of 64-bit and 32-bit operands (edge cases and random ones of every magnitude) with
C's / and % and compares each result with Python's; it runs under qemu-arm (qemu-user), the
number of mismatches is its exit status.
"""
from __future__ import annotations

import random
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DIV64 = ROOT / "firmware" / "board" / "cortex-m" / "div64.S"
M64 = (1 << 64) - 1

PROGRAM = r"""
#include <stdint.h>
typedef struct { uint64_t n, d, q, r; } uvec_t;
typedef struct { int64_t n, d, q, r; } svec_t;
typedef struct { uint32_t n, d, q, r; } wvec_t;
static const uvec_t uv[] = { %(uv)s };
static const wvec_t wv[] = { %(wv)s };
static const svec_t sv[] = { %(sv)s };

static void sys_exit(int code)
{
    register int r0 __asm__("r0") = code;
    register int r7 __asm__("r7") = 1; /* Linux EABI exit */
    __asm__ volatile("svc 0" : : "r"(r0), "r"(r7));
    for (;;) {
    }
}

void _start(void)
{
    int bad = 0;
    for (unsigned i = 0; i < sizeof uv / sizeof uv[0]; i++) {
        volatile uint64_t n = uv[i].n, d = uv[i].d;
        bad += (n / d != uv[i].q) + (n %% d != uv[i].r);
    }
    for (unsigned i = 0; i < sizeof wv / sizeof wv[0]; i++) {
        volatile uint32_t n = wv[i].n, d = wv[i].d;
        bad += (n / d != wv[i].q) + (n %% d != wv[i].r);
    }
    for (unsigned i = 0; i < sizeof sv / sizeof sv[0]; i++) {
        volatile int64_t n = sv[i].n, d = sv[i].d;
        bad += (n / d != sv[i].q) + (n %% d != sv[i].r);
    }
    sys_exit(bad > 255 ? 255 : bad);
}
"""


def c_trunc(n: int, d: int) -> tuple[int, int]:
    """C's signed / and %: the quotient truncated toward zero."""
    q = abs(n) // abs(d)
    q = -q if (n < 0) != (d < 0) else q
    return q, n - q * d


def operands(rng: random.Random, count: int) -> list[int]:
    """Edge cases, then random values of random bit lengths (1..64)."""
    edge = [1, 2, 3, 7, 0xFFFFFFFF, 1 << 32, (1 << 32) + 1, 1 << 63, (1 << 63) - 1, M64, M64 - 1]
    return edge + [rng.getrandbits(rng.randint(1, 64)) or 1 for _ in range(count)]


Vec = list[tuple[int, int, int, int]]


def vectors() -> tuple[Vec, Vec, Vec]:
    rng = random.Random(20261216)
    ns, ds = operands(rng, 400), operands(rng, 400)
    uv = [(n, d, n // d, n % d) for n in ns for d in ds[:12]]
    uv += [(n, d, n // d, n % d) for n, d in zip(ns, ds)]
    sv = []
    for n, d in list(zip(ns, ds)) + [(n, d) for n in ns[:11] for d in ds[:11]]:
        for sn in (1, -1):
            for sd in (1, -1):
                a, b = sn * (n >> 1), sd * (d >> 1 or 1)
                sv.append((a, b, *c_trunc(a, b)))
    int64_min = -(1 << 63)
    sv += [(int64_min, 1, int64_min, 0), (int64_min, 3, *c_trunc(int64_min, 3)),
           (int64_min + 1, -1, (1 << 63) - 1, 0), (-7, 2, -3, -1), (7, -2, -3, 1)]
    w32 = [v for v in ns + ds if v < 1 << 32] + [(v & 0xFFFFFFFF) or 1 for v in ns]
    wv = [(n, d, n // d, n % d) for n in w32 for d in w32[:40]]
    return uv, sv, wv


def c_u64(v: int) -> str:
    return f"{v & M64:#x}ull"


def c_s64(v: int) -> str:
    return "(-0x7fffffffffffffffll - 1)" if v == -(1 << 63) else f"{v}ll"


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None or shutil.which("qemu-arm") is None,
                    reason="needs arm-none-eabi-gcc and qemu-arm (apt-get install qemu-user)")
def test_div64_matches_c_division(tmp_path: Path) -> None:
    uv, sv, wv = vectors()
    src = tmp_path / "div64_test.c"
    src.write_text(PROGRAM % {
        "uv": ",\n".join("{" + ", ".join(map(c_u64, v)) + "}" for v in uv),
        "sv": ",\n".join("{" + ", ".join(map(c_s64, v)) + "}" for v in sv),
        "wv": ",\n".join("{" + ", ".join(f"{x:#x}u" for x in v) + "}" for v in wv),
    })
    elf = tmp_path / "div64_test.elf"
    subprocess.run(["arm-none-eabi-gcc", "-mcpu=cortex-m0plus", "-mthumb", "-Os", "-std=c99",
                    "-ffreestanding", "-nostdlib", "-static", "-Wl,-e,_start", str(src), str(DIV64),
                    "-o", str(elf)], check=True)
    nm = subprocess.run(["arm-none-eabi-nm", str(elf)], capture_output=True, text=True, check=True)
    for sym in ("ddrive_udivmod64", "__aeabi_uidiv"):
        assert f" T {sym}" in nm.stdout or f" t {sym}" in nm.stdout, f"no {sym} linked"
    assert "__udivsi3" not in nm.stdout, "libgcc's 32-bit division was linked, not div64.S's"
    r = subprocess.run(["qemu-arm", str(elf)], capture_output=True, timeout=120, check=False)
    assert r.returncode == 0, (f"{r.returncode} of {2 * (len(uv) + len(sv) + len(wv))} results differ from C's "
                               f"division ({r.stderr!r})")
