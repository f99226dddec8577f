"""Processor-in-the-loop tests (docs/pil.md): the PIL images (make firmware-pil) in QEMU
against the plant, natively (no bus: replays), run by `make pil-test`."""
from __future__ import annotations

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SIM = ROOT / "build" / "rel" / "ddrive-sim"
PIL_DIFF = ROOT / "tools" / "pil-diff"
ALL_ELFS = [ROOT / "build" / "pil-m0" / "ddrive-fw.elf", ROOT / "build" / "pil-m4" / "ddrive-fw.elf"]
ELFS = [Path(p) for p in os.environ["DDRIVE_PIL_ELFS"].split()] if os.environ.get("DDRIVE_PIL_ELFS") else ALL_ELFS
sys.path.insert(0, str(Path(__file__).resolve().parent))
