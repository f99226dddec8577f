"""System tests that need no CAN bus: deterministic `ddrive-sim --replay --speed 0` runs
(run natively by `make replay-test`, faster than through the user-mode Linux guest)."""
from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BUILD = ROOT / "build" / "rel"
