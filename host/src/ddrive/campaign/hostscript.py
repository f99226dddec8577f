"""A host-script run (docs/campaigns.md §3): a Python function drives a ``ddrive.Robot`` in
lockstep against the run's own ``ddrive-sim``, on a private socketcand bus.

``run.py`` starts ``python -m ddrive.campaign.hostscript FOLDER`` in a session of its own,
with the run's plan in ``FOLDER/plan.pickle``; this process starts the simulator
(``ddrive.lockstep.lockstep_sim``: ``--lockstep --socketcand 0``, the port it prints), calls

    fn(robot, args, rng) -> dict[str, float]

(``args`` the scenario's ``[scenario.args]`` with drawn values resolved, ``rng`` a
``random.Random`` seeded with the run's seed), then closes the Robot (zero velocity,
DISABLE) and stops the simulator, whatever the function did. It writes
``FOLDER/script.json`` (the values, or the error) and ``FOLDER/host.log``: every frame the
host sent (``SIM_STEP`` aside), ``candump -L`` format, stamped with the simulated time at
which it reached the firmware. On SIGTERM (the run's timeout, or the run's parent process
gone) the function is interrupted and the same cleanup runs.
"""

from __future__ import annotations

import importlib
import inspect
import json
import os
import pickle
import random
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..errors import DdriveError

#: What the run's folder gets.
RESULT = "script.json"
HOST_LOG = "host.log"
PLAN = "plan.pickle"


class ScriptError(DdriveError):
    """A script reference that names no usable function."""


class Interrupted(BaseException):
    """SIGTERM: the run's timeout (a BaseException, so a script's ``except Exception``
    does not swallow it)."""


def _is_file(ref: str) -> bool:
    return ref.partition(":")[0].endswith(".py")


def load_function(ref: str, base: Path) -> tuple[str, str | None]:
    """Check ``MODULE:FUNCTION`` or ``FILE.py:FUNCTION`` (relative to ``base``); returns
    the reference and, for a file, its text. ``ScriptError`` says what is wrong."""
    where, sep, name = ref.rpartition(":")
    if not sep or not where or not name.isidentifier():
        raise ScriptError(f"{ref!r}: give MODULE:FUNCTION or FILE.py:FUNCTION")
    source = None
    if _is_file(ref):
        path = base / where
        try:
            source = path.read_text()
        except OSError as exc:
            raise ScriptError(f"{where}: {exc.strerror} ({path})") from None
    function(ref, source)
    return ref, source


def function(ref: str, source: str | None) -> Callable[..., Any]:
    """The function a reference names (a file's from its text)."""
    where, _, name = ref.rpartition(":")
    if source is not None:
        namespace: dict[str, Any] = {"__name__": f"ddrive_host_script_{Path(where).stem}"}
        try:
            exec(compile(source, where, "exec"), namespace)
        except Exception as exc:
            raise ScriptError(f"{where}: {type(exc).__name__}: {exc}") from None
        fn = namespace.get(name)
    else:
        try:
            module = importlib.import_module(where)
        except Exception as exc:
            raise ScriptError(f"cannot import {where}: {type(exc).__name__}: {exc}") from None
        fn = getattr(module, name, None)
    if not callable(fn):
        raise ScriptError(f"no function {name!r} in {where}")
    try:
        inspect.signature(fn).bind(None, None, None)
    except TypeError:
        raise ScriptError(f"{ref}: the function must take (robot, args, rng)") from None
    except ValueError:
        pass  # no signature to inspect (a builtin): let the run say
    return fn


def sim_args(plan: Any) -> list[str]:
    """The simulator's arguments, after what ``lockstep_sim`` adds (``--lockstep --channel
    vcan0 --socketcand 0``); relative to the run's folder."""
    argv = ["--robot", "robot.ini", "--truth", "--seed", str(plan.seed)]
    argv += ["--log", "run.csv", "--tx-log", "tx.log"]
    if plan.fault_arg is not None:
        argv += ["--fault", plan.fault_arg]
    return argv


def _values(out: Any) -> dict[str, float]:
    if out is None:
        return {}
    if not isinstance(out, dict):
        raise TypeError(f"the function returned {type(out).__name__}, not a dict of numbers")
    values = {}
    for k, v in out.items():
        if not isinstance(k, str) or isinstance(v, bool) or not isinstance(v, int | float):
            raise TypeError(f"the function returned {k!r}: {v!r}; give str -> number")
        values[k] = float(v)
    return values


def main(folder: Path) -> int:
    from ..lockstep import lockstep_sim
    from .run import sim_path

    def interrupted(_sig: int, _frame: Any) -> None:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # once: the cleanup runs in peace
        raise Interrupted

    signal.signal(signal.SIGTERM, interrupted)
    # the run's process (a worker) gone, say killed with its campaign: end as at the timeout
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, name="run-watch", daemon=True).start()
    plan = pickle.loads((folder / PLAN).read_bytes())
    sent: list[tuple[int, int, bytes]] = []
    result: dict[str, Any] = {}
    try:
        fn = function(plan.script, plan.script_source)
        with lockstep_sim(sim_path(), sim_args(plan)) as ls:
            clock, bus = ls.clock, ls.bus
            send = bus.send
            step_id = clock.protocol.message("SIM_STEP").frame_id & 0x1F

            def recording_send(msg: Any, timeout: float | None = None) -> None:
                if msg.arbitration_id & 0x1F != step_id:
                    # sent between grants: the firmware gets it at the last SIM_CLOCK's time
                    sent.append((clock._known or 0, msg.arbitration_id, bytes(msg.data)))
                send(msg, timeout)

            bus.send = recording_send  # type: ignore[method-assign]
            try:
                values = _values(fn(ls.robot, dict(plan.args or {}), random.Random(plan.seed)))
                result["values"] = values
                result["end_s"] = clock.now()
            except Interrupted:
                result["error"] = "timeout"
            except Exception as exc:
                result["error"] = f"{type(exc).__name__}: {exc}"
        result["sim_status"] = ls.returncode
        if ls.returncode != 0:
            last = ls.stderr.splitlines()[-1] if ls.stderr else ""
            result.setdefault("error", f"ddrive-sim exit {ls.returncode}: {last}")
    except Interrupted:
        result["error"] = "timeout"
    except Exception as exc:
        result.setdefault("error", f"{type(exc).__name__}: {exc}")
    with (folder / HOST_LOG).open("w") as f:
        for t_us, fid, data in sent:
            stamp = f"{t_us // 1_000_000}.{t_us % 1_000_000:06d}"
            f.write(f"({stamp}) vcan0 {fid:03X}#{data.hex().upper()}\n")
    (folder / RESULT).write_text(json.dumps(result, sort_keys=True, allow_nan=True))
    return 0


def frames_sent(host_log: Path) -> list[tuple[float, str, dict[str, Any]]]:
    """(time, message name, {}) of each frame the host sent, for the invariants."""
    from ..dbc import Protocol

    proto = Protocol.load()
    out: list[tuple[float, str, dict[str, Any]]] = []
    for line in host_log.read_text().splitlines():
        stamp, _, frame = line.split()
        hit = proto.message_for(int(frame.partition("#")[0], 16))
        if hit is not None:
            out.append((float(stamp.strip("()")), hit[1].name, {}))
    return out


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))
