"""``ddrive plot FILE -o OUT.png``: decode a recording and draw path, speeds, voltages, currents."""

from __future__ import annotations

import argparse
from collections import Counter, defaultdict
from pathlib import Path
from typing import TYPE_CHECKING

from ._args import Subparsers, add_command, output_file
from .record import log_file

if TYPE_CHECKING:
    from matplotlib.axes import Axes

#: (message, signals) drawn; each series is (timestamps, values) per signal.
WANTED = {
    "ODOM_POSE": ("x", "y"),
    "SIM_TRUTH": ("x", "y"),
    "WHEEL_STATE": ("left_speed", "right_speed", "left_voltage", "right_voltage"),
    "POWER_STATE": ("left_current", "right_current", "battery_voltage"),
}


#: The panels below the path, top to bottom: (title, lines), each line
#: (message, signal, label, color, style).
SERIES: tuple[tuple[str, list[tuple[str, str, str, str, str]]], ...] = (
    (
        "wheel speed",
        [
            ("WHEEL_STATE", "left_speed", "left", "tab:blue", "-"),
            ("WHEEL_STATE", "right_speed", "right", "tab:red", "-"),
        ],
    ),
    (
        "voltage",
        [
            ("WHEEL_STATE", "left_voltage", "left motor", "tab:blue", "-"),
            ("WHEEL_STATE", "right_voltage", "right motor", "tab:red", "-"),
            ("POWER_STATE", "battery_voltage", "battery", "tab:green", "--"),
        ],
    ),
    (
        "current",
        [
            ("POWER_STATE", "left_current", "left motor", "tab:blue", "-"),
            ("POWER_STATE", "right_current", "right motor", "tab:red", "-"),
        ],
    ),
)


#: The image formats ``-o`` takes (matplotlib writes each), by extension.
IMAGES = (".png", ".pdf", ".svg")


def add_subparser(subparsers: Subparsers) -> None:
    parser = add_command(subparsers, "plot", _do_plot)
    parser.add_argument("file", type=log_file, metavar="FILE")
    parser.add_argument(
        "-o",
        "--output",
        type=output_file(IMAGES),
        required=True,
        metavar="OUT.png",
        help=f"image to write ({', '.join(IMAGES)})",
    )


class Recording:
    """The decoded frames of one node in a log file: ``series[msg][signal] = (t, values)``."""

    def __init__(self, path: Path, node: int) -> None:
        from cantools.database.errors import DecodeError

        from ..dbc import Protocol
        from ..errors import DdriveError
        from ..mcap_log import open_log

        if not path.is_file():
            raise DdriveError(f"no recording {path}: record one with `ddrive record {path}`")
        if path.stat().st_size == 0:
            raise DdriveError(f"{path} is empty: record one with `ddrive record {path}`")
        protocol = Protocol.load()
        self.path = path
        self.node = node
        self.frames = 0
        self.undecodable = 0
        self.nodes: Counter[int] = Counter()
        self.units: dict[tuple[str, str], str] = {}
        self.series: dict[str, dict[str, tuple[list[float], list[float]]]] = defaultdict(
            lambda: defaultdict(lambda: ([], []))
        )
        t0: float | None = None
        try:
            with open_log(path) as reader:
                for msg in reader:
                    try:
                        frame = protocol.decode(msg)
                    except (DecodeError, ValueError, KeyError):
                        self.undecodable += 1
                        continue
                    if frame is None:
                        continue
                    self.nodes[frame.node] += 1
                    if frame.node != node:
                        continue
                    self.frames += 1
                    t0 = frame.timestamp if t0 is None else t0
                    for name in WANTED.get(frame.name, ()):
                        ts, vs = self.series[frame.name][name]
                        ts.append(frame.timestamp - t0)
                        vs.append(float(frame.signals[name]))
        except DdriveError:
            raise
        except Exception as exc:
            # python-can's readers fail on a damaged file with whatever their parser hits
            # (struct.error in BLF, ValueError or IndexError in text formats, zlib.error...)
            raise DdriveError(
                f"cannot read {path} as a {path.suffix.lower()} recording "
                f"({type(exc).__name__}: {exc})"
            ) from exc
        if self.frames == 0:
            others = ", ".join(str(n) for n in sorted(self.nodes))
            hint = (
                f" (it has frames of node {others}: use -n)"
                if others
                else " (no ddrive frames at all)"
            )
            raise DdriveError(f"no frames of node {node} in {path}{hint}")
        for msg_name, signals in WANTED.items():
            message = protocol.message(msg_name)
            for sig in signals:
                self.units[(msg_name, sig)] = message.get_signal_by_name(sig).unit or ""

    def get(self, message: str, signal: str) -> tuple[list[float], list[float]]:
        return self.series.get(message, {}).get(signal, ([], []))


def draw(rec: Recording, output: Path) -> None:
    """Write the figure for ``rec`` to ``output`` (format from its extension)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 10.5), dpi=100, layout="constrained")
    grid = fig.add_gridspec(4, 1, height_ratios=[2.2, 1, 1, 1])
    path_ax = fig.add_subplot(grid[0])
    speed_ax = fig.add_subplot(grid[1])
    volt_ax = fig.add_subplot(grid[2], sharex=speed_ax)
    curr_ax = fig.add_subplot(grid[3], sharex=speed_ax)
    fig.suptitle(f"{rec.path.name}: node {rec.node}, {rec.frames} frames")

    for msg, label, color, style in (
        ("ODOM_POSE", "odometry (ODOM_POSE)", "tab:blue", "-"),
        ("SIM_TRUTH", "truth (SIM_TRUTH)", "tab:orange", "--"),
    ):
        _, xs = rec.get(msg, "x")
        _, ys = rec.get(msg, "y")
        if xs:
            path_ax.plot(xs, ys, label=label, linewidth=1.6, color=color, linestyle=style)
            path_ax.plot(xs[0], ys[0], marker="o", color=color, linestyle="none")
            path_ax.plot(xs[-1], ys[-1], marker="x", color=color, linestyle="none")
    if not rec.get("ODOM_POSE", "x")[1] and not rec.get("SIM_TRUTH", "x")[1]:
        _empty(path_ax, "no ODOM_POSE or SIM_TRUTH frames")
    else:
        path_ax.legend(loc="best", title="o start, x end")
    path_ax.set_aspect("equal", adjustable="datalim")
    path_ax.set_xlabel(f"x ({rec.units[('ODOM_POSE', 'x')]})")
    path_ax.set_ylabel(f"y ({rec.units[('ODOM_POSE', 'y')]})")
    path_ax.set_title("path of the axle midpoint")
    path_ax.grid(True, alpha=0.3)

    for ax, (title, lines) in zip((speed_ax, volt_ax, curr_ax), SERIES, strict=True):
        _series(ax, rec, title, lines)
    curr_ax.set_xlabel("time (s)")
    fig.savefig(output)


def _series(
    ax: Axes, rec: Recording, title: str, lines: list[tuple[str, str, str, str, str]]
) -> None:
    unit = ""
    drawn = 0
    for msg, sig, label, color, style in lines:
        ts, vs = rec.get(msg, sig)
        unit = rec.units[(msg, sig)]
        if ts:
            ax.plot(ts, vs, label=label, color=color, linestyle=style, linewidth=1.2)
            drawn += 1
    ax.set_ylabel(f"{title} ({unit})")
    ax.grid(True, alpha=0.3)
    if drawn:
        ax.legend(loc="best", fontsize="small")
    else:
        _empty(ax, f"no {lines[0][0]} frames")


def _empty(ax: Axes, text: str) -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", color="gray")


def _do_plot(args: argparse.Namespace) -> int:
    """plot a recording: path, wheel speeds, voltages, currents

    Read FILE (.log .asc .blf .csv) with can.LogReader, decode the frames of node -n with
    the DBC, and draw the x-y path (odometry and SIM_TRUTH) and the wheel speeds, voltages
    and currents against time.
    """
    rec = Recording(args.file, args.node)
    out: Path = args.output
    draw(rec, out)
    truth = "with SIM_TRUTH" if rec.get("SIM_TRUTH", "x")[0] else "no SIM_TRUTH"
    print(f"wrote {out}: {rec.frames} frames of node {rec.node}, {truth}")
    return 0
