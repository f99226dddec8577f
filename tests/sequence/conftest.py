"""pytest wiring of the sequence tests: the rig's import path, and the ``known_defect(N)``
marker.

A case marked ``known_defect(N, ...)`` shows a defect of issue 22 that today's firmware has.
While any of its numbers is in KNOWN_DEFECTS it is expected to fail with an invariant
``Violation`` (xfail, strict: if it passes, the defect is fixed and the number must leave
KNOWN_DEFECTS). ``SEQ_STRICT=1`` (``make sequence-test SEQ_STRICT=1``) ignores the marker, so
every failure shows.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from rig import Violation

# Defects of issue 22 present in the firmware this branch tests. When a fix merges, remove
# its number here: its cases then run as plain tests and must pass.
KNOWN_DEFECTS: frozenset[int] = frozenset()  # issue 22: 1, 2 and 4-9 fixed in the firmware

STRICT = os.environ.get("SEQ_STRICT", "") not in ("", "0")


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "known_defect(*numbers, strict=True): issue 22 defects this case shows"
    )


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        mark = item.get_closest_marker("known_defect")
        if mark is None or STRICT:
            continue
        open_ = sorted(set(mark.args) & KNOWN_DEFECTS)
        if open_:
            item.add_marker(pytest.mark.xfail(
                raises=Violation, strict=mark.kwargs.get("strict", True),
                reason=f"issue 22 defect(s) {open_} not fixed yet (tests/sequence/FINDINGS.md)"))
