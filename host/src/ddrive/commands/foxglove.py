"""``ddrive foxglove``: a live Foxglove WebSocket server on the bus, with teleop; and the
MCAP writer ``ddrive record FILE.mcap`` uses (docs/foxglove.md)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..mcap_log import McapListener


def mcap_logger(path: Path, args: argparse.Namespace) -> McapListener:
    """The ``can.Listener`` of ``ddrive record FILE.mcap``."""
    from ..mcap_log import McapListener, load_geometry

    return McapListener(path, node=args.node, geometry=load_geometry(getattr(args, "robot", None)))
