"""Every failure the sequence tests found, replayed (tests/sequence/regressions/*.json).

Each case names the invariant it broke; one marked with a defect number xfails while that
defect is in conftest.KNOWN_DEFECTS. A case with no defect is a control: it must pass.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from rig import Rig, Violation

CASES = sorted((Path(__file__).parent / "regressions").glob("*.json"))


def _param(path: Path) -> pytest.param:  # type: ignore[valid-type]
    case = json.loads(path.read_text())
    marks = [pytest.mark.known_defect(case["defect"])] if case.get("defect") else []
    return pytest.param(case, id=path.stem, marks=marks)


@pytest.mark.parametrize("case", [_param(p) for p in CASES])
def test_regression(case: dict) -> None:
    rig = Rig()
    try:
        rig.run(case["actions"])
    except Violation as exc:
        want = case.get("invariant")
        if want and not str(exc).startswith(want + ":"):
            raise RuntimeError(f"expected {want}, another invariant failed: {exc}") from exc
        raise
