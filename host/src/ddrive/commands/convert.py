"""``ddrive convert IN OUT [--rx-only]``: one recording format to another, .mcap included."""

from __future__ import annotations

import argparse
from pathlib import Path

from ._args import Subparsers, add_command, input_file, output_file
from .record import FORMATS, log_file


def add_subparser(subparsers: Subparsers) -> None:
    parser = add_command(subparsers, "convert", _do_convert)
    parser.add_argument("input", type=log_file, metavar="IN")
    parser.add_argument("output", type=output_file(FORMATS), metavar="OUT")
    parser.add_argument(
        "--rx-only",
        action="store_true",
        help="keep only the frames that reach the firmware (an .mcap's rx frames: a replay log)",
    )
    parser.add_argument(
        "--robot", type=input_file, metavar="FILE", help="robot file drawn in an .mcap"
    )


def _do_convert(args: argparse.Namespace) -> int:
    """convert a recording: .log .asc .blf .csv .mcap to any of them

    Read IN and write OUT, the formats from the extensions. An .mcap written gets every
    channel of `ddrive record FILE.mcap` (docs/foxglove.md); an .mcap read gives back its
    raw frames byte for byte, stamped with their log time. With --rx-only only the frames
    that reach the firmware are kept, so that `ddrive convert run.mcap run.log --rx-only`
    is a log that `ddrive-sim --replay` replays to the same run.
    """
    import can

    from ..dbc import Protocol
    from ..errors import DdriveError
    from ..mcap_log import McapListener, direction, load_geometry, open_log

    src: Path = args.input
    out: Path = args.output
    if not src.is_file():
        raise DdriveError(f"no recording {src}")
    if src.resolve() == out.resolve():
        raise DdriveError(f"{src}: IN and OUT are the same file")
    protocol = Protocol.load()
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix.lower() == ".mcap":
        writer: can.Listener | McapListener = McapListener(
            out, node=args.node, geometry=load_geometry(args.robot)
        )
    else:
        writer = can.Logger(out)
    frames = 0
    try:
        with open_log(src) as reader:
            for msg in reader:
                if args.rx_only and direction(protocol, msg.arbitration_id) != "rx":
                    continue
                writer.on_message_received(msg)
                frames += 1
    except DdriveError:
        raise
    except Exception as exc:
        raise DdriveError(
            f"cannot read {src} as a {src.suffix.lower()} recording ({type(exc).__name__}: {exc})"
        ) from exc
    finally:
        writer.stop()
    print(f"wrote {frames} frames to {out}")
    return 0
