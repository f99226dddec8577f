"""ctypes binding of build/seq/libseqsim.so (tests/sequence/seqsim.c): the real firmware on
the simulator's HAL and plant, stepped 1 ms at a time, no bus, no clock.

Frames are encoded and decoded with the DBC (``ddrive.dbc.Protocol``, cantools): no layout
is retyped here.
"""

from __future__ import annotations

import ctypes
import os
from dataclasses import dataclass
from pathlib import Path

from ddrive.dbc import Protocol

ROOT = Path(__file__).resolve().parents[2]
LIB = Path(os.environ.get("SEQ_LIB", ROOT / "build" / "seq" / "libseqsim.so"))
DBC = ROOT / "proto" / "ddrive.dbc"

# fault kinds of seq_fault (seqsim.c), the names of sim/faults.h
FAULT_ENCODER_DEAD, FAULT_WHEEL_STALL, FAULT_MOTOR_OPEN, FAULT_BATTERY_SAG = 0, 1, 2, 3
FAULT_CAN_BUS_OFF, FAULT_CAN_TX_FAIL = 4, 5


class _Frame(ctypes.Structure):
    _fields_ = [("id", ctypes.c_uint16), ("dlc", ctypes.c_uint8), ("data", ctypes.c_uint8 * 8)]


class Obs(ctypes.Structure):
    """seq_obs_t: one control step, observed from the HAL and the plant."""

    _fields_ = [
        ("t_us", ctypes.c_uint64),
        ("state", ctypes.c_int32),
        ("faults", ctypes.c_int32),
        ("warnings", ctypes.c_int32),
        ("duty_q15", ctypes.c_int32 * 2),
        ("angle_rad", ctypes.c_double * 2),
        ("speed_rad_s", ctypes.c_double * 2),
        ("x_m", ctypes.c_double),
        ("y_m", ctypes.c_double),
        ("theta_rad", ctypes.c_double),
        ("v_m_s", ctypes.c_double),
        ("omega_rad_s", ctypes.c_double),
        ("battery_v", ctypes.c_double),
        ("est_speed_mrad_s", ctypes.c_int32 * 2),
        ("voltage_mv", ctypes.c_int32 * 2),
        ("can_state", ctypes.c_int32),
        ("tx_pending", ctypes.c_int32),
    ]


def _load() -> ctypes.CDLL:
    if not LIB.exists():
        raise RuntimeError(f"{LIB} is missing: run `make build/seq/libseqsim.so`")
    lib = ctypes.CDLL(str(LIB))
    p = ctypes.c_void_p
    lib.seq_new.argtypes, lib.seq_new.restype = [ctypes.c_char_p, ctypes.c_uint32], p
    lib.seq_free.argtypes, lib.seq_free.restype = [p], None
    lib.seq_clone.argtypes, lib.seq_clone.restype = [p], p
    lib.seq_rx.argtypes = [p, ctypes.c_uint16, ctypes.c_uint8, ctypes.POINTER(ctypes.c_uint8)]
    lib.seq_rx.restype = ctypes.c_int
    lib.seq_step.argtypes, lib.seq_step.restype = [p, ctypes.POINTER(Obs)], None
    lib.seq_tx_take.argtypes = [p, ctypes.POINTER(_Frame), ctypes.c_int]
    lib.seq_tx_take.restype = ctypes.c_int
    lib.seq_fault.argtypes = [p, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_double]
    lib.seq_fault.restype = None
    for name in ("seq_robot_battery_v", "seq_robot_wheel_radius_m", "seq_robot_half_track_m",
                 "seq_robot_m_eff_kg", "seq_robot_i_eff_kg_m2"):
        getattr(lib, name).argtypes, getattr(lib, name).restype = [p], ctypes.c_double
    return lib


_lib: ctypes.CDLL | None = None


def lib() -> ctypes.CDLL:
    global _lib
    if _lib is None:
        _lib = _load()
    return _lib


@dataclass(frozen=True)
class Tx:
    """A frame the firmware sent."""

    id: int
    data: bytes


class World:
    """One firmware + plant. ``rx`` hands a frame to the receive interrupts, ``step`` runs one
    control period and returns its observation, ``clone`` copies the whole world."""

    def __init__(self, robot_ini: str | None = None, epoch_us: int = 0, _handle: int | None = None):
        self._lib = lib()
        if _handle is None:
            _handle = self._lib.seq_new(robot_ini.encode() if robot_ini else None, epoch_us)
            if not _handle:
                raise RuntimeError(f"seq_new failed for robot {robot_ini!r}")
        self._h = _handle
        self._obs = Obs()
        self.battery_v = self._lib.seq_robot_battery_v(self._h)
        self.wheel_radius_m = self._lib.seq_robot_wheel_radius_m(self._h)
        self.half_track_m = self._lib.seq_robot_half_track_m(self._h)
        self.m_eff_kg = self._lib.seq_robot_m_eff_kg(self._h)
        self.i_eff_kg_m2 = self._lib.seq_robot_i_eff_kg_m2(self._h)

    def kinetic_energy_j(self, o: Obs) -> float:
        """The robot's kinetic energy (body and wheels) at an observation."""
        return 0.5 * (self.m_eff_kg * o.v_m_s**2 + self.i_eff_kg_m2 * o.omega_rad_s**2)

    def close(self) -> None:
        if getattr(self, "_h", None):
            self._lib.seq_free(self._h)
            self._h = None

    def __del__(self) -> None:
        self.close()

    def clone(self) -> World:
        return World(_handle=self._lib.seq_clone(self._h))

    def rx(self, arbitration_id: int, data: bytes) -> int:
        """0: dropped (bus-off), 1: receive queue, 2: ESTOP FIFO."""
        buf = (ctypes.c_uint8 * 8)(*data[:8])
        return int(self._lib.seq_rx(self._h, arbitration_id, len(data), buf))

    def step(self) -> Obs:
        obs = Obs()
        self._lib.seq_step(self._h, ctypes.byref(obs))
        return obs

    def tx_take(self) -> list[Tx]:
        out: list[Tx] = []
        buf = (_Frame * 256)()
        while True:
            n = self._lib.seq_tx_take(self._h, buf, 256)
            out.extend(Tx(f.id, bytes(f.data[: f.dlc])) for f in buf[:n])
            if n < 256:
                return out

    def fault(self, kind: int, side: int = 0, on: bool = True, arg: float = 0.0) -> None:
        self._lib.seq_fault(self._h, kind, side, 1 if on else 0, arg)


def protocol() -> Protocol:
    return Protocol.load(DBC)
