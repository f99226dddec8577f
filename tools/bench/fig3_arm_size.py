"""docs/targets.md figure 3: firmware size for Cortex-M4 (thumb, -Os) and Cortex-M0+, and no
floating-point helper symbols in either.

Builds the two ELFs the Makefile's `firmware-arm` target builds (the same make rules,
without its bootstrap step) and reads `arm-none-eabi-size -B` (Berkeley: text = every
allocated read-only section, i.e. vectors + code + rodata; data; bss) and
`arm-none-eabi-nm` for the run-time ABI's and libgcc's float helpers (the pattern of
tools/check-firmware). docs/targets.md's 16 KiB / 2 KiB budget holds for both images (the
M0+ since issue 12; tools/check-firmware enforces both). Deterministic: one build.
"""
from __future__ import annotations

import re

from common import Ctx, Row, main_for, run

ELF = {"M4": "build/arm-m4/ddrive-fw.elf", "M0+": "build/arm-m0p/ddrive-fw.elf"}
TEXT_BUDGET, RAM_BUDGET = 16384, 2048
FLOAT_SYMS = re.compile(r"^(__aeabi_(f|d|cf|cd)[a-z0-9_]*|__aeabi_[a-z0-9]*2[fd]|__[a-z]+(sf|df)[a-z0-9]*)$")


def sizes(elf: str) -> tuple[int, int, int]:
    out = run(["arm-none-eabi-size", "-B", elf]).stdout.splitlines()
    text, data, bss = (int(x) for x in out[1].split()[:3])
    return text, data, bss


def float_helpers(elf: str) -> list[str]:
    names = {line.split()[-1] for line in run(["arm-none-eabi-nm", elf]).stdout.splitlines() if line.strip()}
    return sorted(n for n in names if FLOAT_SYMS.match(n))


def biggest(elf: str, n: int = 6) -> str:
    """The largest flash symbols (code and read-only data), for where the bytes go."""
    out = run(["arm-none-eabi-nm", "--size-sort", "-S", "-r", elf]).stdout.splitlines()
    syms = []
    for line in out:
        parts = line.split()
        if len(parts) == 4 and parts[2].lower() in ("t", "r"):
            syms.append(f"{parts[3]} {int(parts[1], 16)}")
    return ", ".join(syms[:n])


def measure(ctx: Ctx) -> list[Row]:
    run(["make", "--no-print-directory", *ELF.values()], timeout=600)
    rows = []
    for core, elf in ELF.items():
        text, data, bss = sizes(elf)
        fl = float_helpers(elf)
        how = (f"`make {elf}` (-mcpu=cortex-{'m4' if core == 'M4' else 'm0plus'} -mthumb -Os, --gc-sections), "
               f"`arm-none-eabi-size -B`: text {text} data {data} bss {bss}; largest in flash (B): {biggest(elf)}")
        rows.append(Row(f"3 Cortex-{core} text+rodata", f"{text:,} B ({text / 1024:.2f} KiB)",
                        "<= 16 KiB", text <= TEXT_BUDGET, how))
        rows.append(Row(f"3 Cortex-{core} data+bss", f"{data + bss:,} B",
                        "<= 2 KiB", data + bss <= RAM_BUDGET, how))
        rows.append(Row(f"3 Cortex-{core} floating-point helpers", ", ".join(fl) if fl else "none",
                        "none", not fl,
                        f"`arm-none-eabi-nm {elf}` against __aeabi_f*/d*/cf*/cd*/*2f/*2d and __*sf*/__*df*"))
    return rows


if __name__ == "__main__":
    main_for(measure)
