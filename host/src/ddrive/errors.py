"""The ddrive exception hierarchy: one base class, one subclass per way things go wrong.

Every message names what is wrong and, where there is one, how to fix it; the CLI prints
it as a single ``error: ...`` line.
"""

from __future__ import annotations


class DdriveError(Exception):
    """Base class of every error the ddrive package raises."""


class DbcError(DdriveError):
    """The protocol database (``proto/ddrive.dbc``) cannot be found or does not fit."""


class BusError(DdriveError):
    """The CAN bus cannot be opened, written or read."""


class NoResponse(DdriveError):  # noqa: N818  (a name a user reads, not ...Error)
    """An expected frame (heartbeat, parameter response, telemetry) did not arrive in time."""


class StateError(DdriveError):
    """The robot is not in, or did not reach, the state an operation needs.

    ``state`` is the state the latest heartbeat reported (``None`` if unknown) and
    ``faults`` the latched fault names it carried.
    """

    def __init__(
        self, message: str, state: str | None = None, faults: tuple[str, ...] = ()
    ) -> None:
        super().__init__(message)
        self.state = state
        self.faults = faults


class CalibrationError(DdriveError):
    """A calibration ended without a result the robot trusts, or was aborted.

    ``calibration`` is the ``Calibration`` (result name, constants before and after)."""

    def __init__(self, message: str, calibration: object) -> None:
        super().__init__(message)
        self.calibration = calibration


class ParamError(DdriveError):
    """A parameter operation was refused.

    ``status`` is the ``PARAM_RESPONSE`` status name (``UNKNOWN_INDEX``, ``OUT_OF_RANGE``,
    ``READ_ONLY``, ``NOT_IN_THIS_STATE``, ``NVM_ERROR``), ``name`` the parameter (``None``
    for SAVE and LOAD_DEFAULTS) and ``value`` the value still in force, in physical units,
    when the robot reported one.
    """

    def __init__(
        self,
        message: str,
        status: str,
        name: str | None = None,
        value: float | None = None,
    ) -> None:
        super().__init__(message)
        self.status = status
        self.name = name
        self.value = value


class OutOfRange(DdriveError, ValueError):  # noqa: N818
    """A value does not fit the signal the DBC gives it (for example linear speed 20 m/s)."""


class GoalAborted(DdriveError):  # noqa: N818
    """The robot dropped the goals (a motion command, DISABLE, ESTOP, a fault, the
    watchdog) or rejected one (a full queue)."""


class RobotClosed(DdriveError):  # noqa: N818
    """The Robot was closed (``close()``, perhaps from another thread) while it waited or
    drove; nothing more is sent through it."""


class GoalTimeout(NoResponse):
    """A goal was not reached within its ``timeout`` (the robot answered, but did not
    get there in time). A ``NoResponse``, so older code that catches that still does."""


class NodeBusy(DdriveError):  # noqa: N818
    """Another Robot (in this process or another) owns this channel and node."""


class GoalCancelled(GoalAborted):
    """``GoalHandle.cancel()`` ended the goal (the robot was stopped)."""
