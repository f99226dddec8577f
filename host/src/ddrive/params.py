"""``ParamsMixin``: a robot's parameters over ``PARAM_REQUEST``/``PARAM_RESPONSE``.

``Robot`` inherits it: ``robot.param_get(...)``, ``param_set``, ``param_save``,
``param_defaults``, ``param_list`` and ``configure``. The responses are collected by
``Robot``'s listener (``_param_log``); the facts about each parameter (index, unit, scale,
range) come from the DBC through ``Protocol``.
"""

from __future__ import annotations

import contextlib
import math
import sys
from collections.abc import Callable, Iterator, Mapping
from typing import TYPE_CHECKING, Final, TypeVar

from .errors import DdriveError, NoResponse, OutOfRange, ParamError, StateError
from .telemetry import ParamResponse

if TYPE_CHECKING:
    import threading
    from collections import deque

    from .dbc import ParamInfo, Protocol, SignalValue
    from .telemetry import Heartbeat

__all__ = ["ParamsMixin"]

T = TypeVar("T")

_INT32_MIN: Final = -(2**31)
_INT32_MAX: Final = 2**31 - 1


class ParamsMixin:
    """The parameter operations of ``Robot`` (which provides what is declared here)."""

    if TYPE_CHECKING:
        node_id: int
        protocol: Protocol
        response_timeout: float
        _cond: threading.Condition
        _param_count: int
        _param_log: deque[tuple[int, ParamResponse]]
        _param_lock: threading.Lock
        _req_ops: dict[str, int]

        @property
        def heartbeat(self) -> Heartbeat | None: ...

        def wait_heartbeat(self, timeout: float | None = None) -> Heartbeat: ...

        def _send(
            self, name: str, signals: Mapping[str, SignalValue], node: int | None = None
        ) -> None: ...

        def _wait(
            self, ready: Callable[[], T | None], timeout: float, fail: Callable[[], DdriveError]
        ) -> T: ...

    @property
    def params(self) -> dict[str, ParamInfo]:
        """Every parameter the DBC knows, by name, in index order."""
        return self.protocol.params

    def param_get(self, name: str, timeout: float | None = None) -> float:
        """Read parameter ``name``; its value in physical units (the DBC's unit)."""
        resp = self._param("READ", name, None, timeout)
        assert resp.value is not None
        return resp.value

    @contextlib.contextmanager
    def params_for(self, values: Mapping[str, float]) -> Iterator[None]:
        """Parameters ``values`` in force for a block, their earlier values restored after
        it (also when it fails; a failed restore is raised only if the block succeeded)."""
        saved = {name: self.param_get(name) for name in values}
        try:
            for name, value in values.items():
                self.param_set(name, value)
            yield
        finally:
            try:
                for name, value in saved.items():
                    self.param_set(name, value)
            except DdriveError:
                if sys.exc_info()[0] is None:
                    raise

    def param_set(self, name: str, value: float | str, timeout: float | None = None) -> float:
        """Write parameter ``name`` (physical units, or a value-table name such as ``COAST``).

        Returns the value now in force. Raises ``ParamError`` with the robot's status.
        """
        info = self.protocol.param(name)
        number = info.parse(value) if isinstance(value, str) else float(value)
        if not math.isfinite(number):
            raise OutOfRange(f"{name}: {value} is not a finite number")
        raw = round(number / info.scale)
        if not _INT32_MIN <= raw <= _INT32_MAX:
            raise OutOfRange(
                f"{name} = {number:g} {info.unit} does not fit a parameter (int32 raw)"
            )
        resp = self._param("WRITE", name, number, timeout)
        assert resp.value is not None
        return resp.value

    def param_save(self, timeout: float | None = None) -> None:
        """``SAVE``: store the parameters in NVM so they survive a restart."""
        self._param("SAVE", None, None, timeout)

    def param_defaults(self, timeout: float | None = None) -> None:
        """``LOAD_DEFAULTS``: put every parameter back to its default (not saved)."""
        self._param("LOAD_DEFAULTS", None, None, timeout)

    def param_list(self, timeout: float | None = None) -> dict[str, float]:
        """Read every parameter; ``{name: value}`` in index order."""
        return {name: self.param_get(name, timeout) for name in self.protocol.params}

    def configure(
        self, values: Mapping[str, float], save: bool = True, timeout: float | None = None
    ) -> dict[str, float]:
        """Write ``{parameter: value}`` (physical units) together, then ``SAVE`` unless ``save``
        is false; the robot must be IDLE.

        All or nothing: every value is checked against its DBC range first, and if the
        robot refuses one write, the ones already written are put back. Returns the old
        values of the parameters written.
        """
        hb = self.wait_heartbeat(timeout)  # a fresh one: the state now
        if hb.state != "IDLE":
            hint = "`ddrive disable`" if hb.state == "ACTIVE" else "`ddrive clear`"
            raise StateError(
                f"node {self.node_id} is {hb.state}: configure needs IDLE ({hint} first); "
                "nothing was written",
                hb.state,
                hb.faults,
            )
        infos = {name: self.protocol.param(name) for name in values}
        for name, value in values.items():
            info = infos[name]
            lo, hi = info.minimum, info.maximum
            if lo is not None and hi is not None and not lo <= value <= hi:
                raise OutOfRange(
                    f"{name} = {info.format(value)} is out of range ({info.range_text()}); "
                    "nothing was written"
                )
        old = {name: self.param_get(name, timeout) for name in values}
        written: list[str] = []
        try:
            for name, value in values.items():
                self.param_set(name, value, timeout)
                written.append(name)
        except DdriveError:
            for name in reversed(written):
                self.param_set(name, old[name], timeout)
            raise
        if save:
            self.param_save(timeout)
        return old

    def _param(
        self, op: str, name: str | None, value: float | None, timeout: float | None
    ) -> ParamResponse:
        timeout = self.response_timeout if timeout is None else timeout
        info = self.protocol.param(name) if name is not None else None
        first = next(iter(self.protocol.params.values()))
        target = info or first
        signals: dict[str, SignalValue] = {
            "op": self._req_ops[op],
            "index": target.index,
            target.signal: 0 if value is None else value,
        }
        with self._param_lock:
            with self._cond:
                start = self._param_count
            self._send("PARAM_REQUEST", signals)

            def ready() -> ParamResponse | None:
                for seq, resp in self._param_log:
                    if seq > start and resp.op == op and (info is None or resp.index == info.index):
                        return resp
                return None

            what = f"{op} {name}" if name else op
            resp = self._wait(
                ready,
                timeout,
                lambda: NoResponse(
                    f"no PARAM_RESPONSE to {what} from node {self.node_id} within {timeout:g} s: "
                    "is the robot up on this bus with this node id?"
                ),
            )
        if resp.status != "OK":
            raise self._param_refused(op, info, value, resp)
        return resp

    def _param_refused(
        self, op: str, info: ParamInfo | None, value: float | None, resp: ParamResponse
    ) -> ParamError:
        status = resp.status
        now = f"; it stays {info.format(resp.value)}" if info and resp.value is not None else ""
        subject = info.name if info else op
        request = f"{op} {info.name}" if info else op
        hb = self.heartbeat
        state = hb.state if hb else "unknown"
        if status == "UNKNOWN_INDEX":
            text = (
                f"node {self.node_id} does not know parameter {subject}: firmware and DBC disagree"
            )
        elif status == "OUT_OF_RANGE" and info is not None and value is not None:
            text = f"{info.name} = {info.format(value)} is out of range ({info.range_text()}){now}"
        elif status == "READ_ONLY":
            text = f"{subject} is read-only{now}"
        elif status == "NOT_IN_THIS_STATE":
            if state == "ACTIVE":
                hint = "disable it first (`ddrive disable`)"
            elif state in ("FAULT", "ESTOP"):
                hint = "bring it to IDLE first (`ddrive clear`)"
            else:
                hint = "it must be IDLE"
            text = f"{request} is not allowed while the robot is {state}: {hint}{now}"
        elif status == "NVM_ERROR":
            text = f"{op} failed: the parameter store (NVM) reported an error{now}"
        else:
            text = f"{request}: {status}{now}"
        return ParamError(text, status, info.name if info else None, resp.value)
