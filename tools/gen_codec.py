#!/usr/bin/env python3
"""Generate the firmware's C codec from proto/ddrive.dbc with cantools.

    gen_codec.py DBC OUTDIR

Runs cantools' C generator with --no-floating-point-numbers (raw integer
signals only; scales stay in the DBC and the golden-frame test ties the C side
to it), then drops the `*_is_in_phys_range(double)` helpers that cantools still
emits: the firmware has no floating point, not even in dead code.
"""
from __future__ import annotations

import re
import subprocess
import sys
import tempfile
from pathlib import Path

NAME = "ddrive_can"
DECL = re.compile(r"/\*\*\n(?: \*[^\n]*\n)*? \*/\nbool \w+_is_in_phys_range\(double value\);\n\n?")
DEFN = re.compile(r"bool \w+_is_in_phys_range\(double value\)\n\{\n.*?\n\}\n\n?", re.DOTALL)


def main() -> int:
    if len(sys.argv) != 3:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    dbc, out = Path(sys.argv[1]), Path(sys.argv[2])
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([sys.executable, "-m", "cantools", "generate_c_source",
                        "--no-floating-point-numbers", "--database-name", NAME, "-o", tmp, str(dbc)],
                       check=True, stdout=subprocess.DEVNULL)
        for ext, pat in ((".h", DECL), (".c", DEFN)):
            text = (Path(tmp) / f"{NAME}{ext}").read_text()
            text = pat.sub("", text)
            if re.search(r"\b(double|float)\b", text):
                print(f"gen_codec: floating point left in {NAME}{ext}", file=sys.stderr)
                return 1
            (out / f"{NAME}{ext}").write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
