"""Who owns a node: one ``Robot`` per CAN channel and node id, in this process or another.

A ``Robot`` takes an exclusive ``fcntl.flock`` on ``ddrive-<boot>-<channel>-node<N>.lock``
(``<boot>``: the kernel's boot id, 8 characters) in the lock directory:
``$DDRIVE_LOCK_DIR`` if set, else ``$XDG_RUNTIME_DIR``, else ``/run/lock``, else the
temporary directory. The file holds the owner's pid. A second
Robot on the same channel and node is refused with ``NodeBusy`` (one line: who owns it,
what to do), or takes over with ``take_over=True``: the first Robot, in this process, is
told at once (its waits and goals end with ``NodeBusy`` "taken over"); in another
process it finds out when its goal is aborted (the taker's commands replace its goal),
from the ``.taken`` note the taker leaves beside the lock file. The lock goes with the
Robot's ``close()`` or with its process: the kernel releases a flock when the process
ends, however it ends.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import re
import tempfile
import threading
import weakref
from pathlib import Path
from typing import Any

from .errors import NodeBusy

__all__ = ["NodeLock", "lock_dir", "lock_path"]

#: Environment variable naming the lock directory.
LOCK_DIR_ENV = "DDRIVE_LOCK_DIR"

# (path) -> the NodeLock holding it in this process (for an in-process take-over)
_HELD: weakref.WeakValueDictionary[str, NodeLock] = weakref.WeakValueDictionary()
_HELD_LOCK = threading.Lock()


def lock_dir() -> Path:
    """Where node locks live (see the module docstring)."""
    for candidate in (os.environ.get(LOCK_DIR_ENV), os.environ.get("XDG_RUNTIME_DIR"), "/run/lock"):
        if candidate and Path(candidate).is_dir() and os.access(candidate, os.W_OK):
            return Path(candidate)
    return Path(tempfile.gettempdir())


def lock_path(channel: str, node: int) -> Path:
    """The lock file of ``node`` on ``channel`` (unsafe characters of the channel: ``_``).

    A channel is a kernel's (``vcan0`` inside a user-mode Linux guest is not the host's),
    so the name starts with the kernel's boot id: guests that share a file system do not
    lock each other out."""
    safe = re.sub(r"[^A-Za-z0-9.-]", "_", channel)[:100]
    return lock_dir() / f"ddrive-{_boot_id()}-{safe}-node{node}.lock"


def _boot_id() -> str:
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text().strip()[:8]
    except OSError:
        return "host"


class NodeLock:
    """The exclusive lock of one channel and node (``acquire``, ``release``)."""

    def __init__(self, channel: str, node: int) -> None:
        self.channel = channel
        self.node = node
        self.path = lock_path(channel, node)
        self._fd: int | None = None
        #: Set when another Robot took the node over: why.
        self.taken_over: str | None = None

    def acquire(self, take_over: bool = False) -> None:
        """Take the lock, or ``NodeBusy``; with ``take_over`` take the node even so."""
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                owner = _read_pid(fd)
                os.close(fd)
                if not take_over:
                    who = "this process" if owner == os.getpid() else f"pid {owner}"
                    raise NodeBusy(
                        f"node {self.node} on {self.channel} is in use by another Robot "
                        f"({who}; lock {self.path}): close that one first, or take the node "
                        "over (Robot(..., take_over=True))"
                    ) from None
                self._take_from(owner)
                continue
            # the file may have been unlinked by its last owner between open and flock
            with contextlib.suppress(FileNotFoundError):
                if os.fstat(fd).st_ino == self.path.stat().st_ino:
                    break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        with contextlib.suppress(FileNotFoundError):
            self._note_path().unlink()
        with _HELD_LOCK:
            _HELD[str(self.path)] = self

    def _take_from(self, owner: int | None) -> None:
        """Tell the owner it lost the node, and take the lock from it."""
        with _HELD_LOCK:
            held = _HELD.get(str(self.path))
        reason = f"taken over by another Robot (pid {os.getpid()})"
        if held is not None and owner == os.getpid():
            held.taken_over = reason
            held.release()
            return
        # another process: it learns from the note; its flock stays until it closes, so
        # this Robot goes on without one (the note says who has the node now)
        self._note_path().write_text(f"{os.getpid()}\n")
        self.taken_over = None
        raise _Proceed

    def note(self) -> str | None:
        """Why this lock's node was taken over (in this process, or a note beside the
        file from another), or ``None``."""
        if self.taken_over is not None:
            return self.taken_over
        try:
            pid = self._note_path().read_text().strip()
        except OSError:
            return None
        return f"taken over by another Robot (pid {pid})" if pid else None

    def _note_path(self) -> Path:
        return self.path.with_suffix(".taken")

    def release(self) -> None:
        """Give the lock back (the file is removed while still held: no stale file)."""
        fd, self._fd = self._fd, None
        if fd is None:
            return
        with _HELD_LOCK:
            if _HELD.get(str(self.path)) is self:
                del _HELD[str(self.path)]
        with contextlib.suppress(OSError):
            self.path.unlink()
        os.close(fd)


class _Proceed(Exception):  # noqa: N818
    """A take-over from another process: go on without the lock."""


def acquire(channel: str, node: int, take_over: bool) -> NodeLock:
    """A held ``NodeLock`` (or, taken over from another process, one that holds none)."""
    lock = NodeLock(channel, node)
    with contextlib.suppress(_Proceed):
        lock.acquire(take_over)
    return lock


def _read_pid(fd: int) -> int | None:
    try:
        text = os.pread(fd, 32, 0).decode(errors="replace").strip()
        return int(text) if text else None
    except (OSError, ValueError):
        return None


def channel_of(bus: Any) -> str:
    """A bus's channel name, for its lock (python-can's ``channel``, or its description).

    A socketcand bus is its server's: ``vcan0@HOST:PORT`` (two simulators serving their
    own buses on two ports are two buses, though each calls its bus vcan0)."""
    info = getattr(bus, "channel_info", None)
    if isinstance(info, str) and info.startswith("socketcand on "):
        return info.removeprefix("socketcand on ")
    for attr in ("channel", "channel_id"):
        value = getattr(bus, attr, None)
        if isinstance(value, str | int) and str(value):
            return str(value)
    return str(getattr(bus, "channel_info", "bus"))
