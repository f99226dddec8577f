"""The interrupt matrix (issue 23): every CLI command that moves or configures the robot gets
SIGINT, SIGTERM and SIGHUP at a seeded random moment (after a random number of the host's
own motion frames, an event, never a guessed time), live: in lockstep a command runs
flat out, and would often be over before the test has read the frames that set the
moment. Afterwards the command has
exited 128 + the signal, and the robot is stopped, no goal or calibration is active, and
the parameters are exactly as before (none of these commands commits before it ends).

The seed is ``$DDRIVE_SEED`` (default 23); a failure names it and the moment."""
from __future__ import annotations

import os
import random

from cli_session import SLOW, Session, signal_names

SEED = int(os.environ.get("DDRIVE_SEED", "23"))

#: calibrate first (from IDLE); the others from ACTIVE, which an interrupted one leaves.
COMMANDS = {
    "calibrate": ("calibrate",),
    "drive": ("drive", "0.3", "0.5", "-d", "600"),
    "wheels": ("wheels", "3", "-3", "-d", "600"),
    "goto": ("goto", "3", "2", "45"),  # (and GOTO_GOALS)
    "square": ("square", "1"),
}
# umbmark's temporary limits are square's (Robot.params_for); its signals are in the host
# tests' matrix (host/tests/test_cli.py), on the fake robot

GOTO_GOALS = (("3", "2", "45"), ("-2", "-1", "-135"), ("2", "-2", "0"))


def test_every_end_signal_leaves_the_robot_stopped_and_as_it_was(spawn, bus, tmp_path):
    """One live session: each command, each signal, at its seeded moment."""
    rng = random.Random(SEED)
    s = Session(spawn, bus, tmp_path, lockstep=False)
    try:
        for name, argv in COMMANDS.items():
            if name == "drive":
                s.ok("enable")
            for k, (sig_name, signum) in enumerate(signal_names().items()):
                if name == "goto":  # a goal away from where the last one left the robot
                    argv = ("goto", *GOTO_GOALS[k])
                _interrupt(s, rng, name, argv, sig_name, signum)
    finally:
        s.close()


def _interrupt(s: Session, rng: random.Random, name: str, argv, sig_name: str, signum: int):
    calibrating = name == "calibrate"
    before = s.params()
    state = s.state()
    # the moment: after this many of the host's motion frames, or of CALIB_STATUS (10 Hz)
    frames = rng.randint(1, 30 if calibrating else 40)
    kind = "CALIB_STATUS" if calibrating else "host frames"
    moment = f"{sig_name} after {frames} {kind} (seed {SEED})"

    def count() -> int:
        return s.rec.calib_frames if calibrating else s.rec.host_frames

    seen = count()
    cmd = s.start(*argv)
    s.rec.wait(lambda: count() - seen >= frames or cmd.poll() is not None, f"{name}: {moment}")
    assert cmd.poll() is None, f"{name} ended before {moment}: {cmd.communicate()}"
    cmd.send_signal(signum)
    _, err = cmd.communicate(timeout=SLOW)
    assert cmd.returncode == 128 + signum, f"{name}, {moment}: {err}"
    assert f"interrupted ({sig_name})" in err
    assert s.at_rest(), f"{name}, {moment}: the robot did not stop"
    assert not s.goal_active(), f"{name}, {moment}: a goal is still ACTIVE"
    assert s.state() == state, f"{name}, {moment}: {s.state()}, not {state} as before"
    assert s.params() == before, f"{name}, {moment}: parameters changed"
