"""The state machine's runs: a fixed budget (seeded, derandomized: the same sequences every
time, about a minute of CPU) in `make test`, and a long run with fresh random sequences in
`make fuzz` (SEQ_FUZZ_EXAMPLES examples; its seed is printed on failure).

On today's firmware the fixed budget finds defects of issue 22 (tests/sequence/FINDINGS.md),
so it is marked known_defect with strict=False: whether a given budget meets one of them
depends on the sequences it draws, not only on the firmware.
"""

from __future__ import annotations

import os

import pytest
from hypothesis import HealthCheck, Phase, settings
from machine import Sequences

FIXED_EXAMPLES = int(os.environ.get("SEQ_EXAMPLES", "80"))
FUZZ_EXAMPLES = int(os.environ.get("SEQ_FUZZ_EXAMPLES", "0"))
ALL = (1, 2, 4, 5, 6, 7, 8, 9)


@pytest.mark.known_defect(*ALL, strict=False)
def test_sequences_fixed_budget() -> None:
    run = Sequences.TestCase
    run.settings = settings(
        max_examples=FIXED_EXAMPLES, stateful_step_count=30, derandomize=True, database=None,
        deadline=None, print_blob=True,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
        phases=[Phase.generate])  # no shrinking: the store keeps the shrunk cases
    run().runTest()


@pytest.mark.skipif(FUZZ_EXAMPLES <= 0, reason="the long run: make fuzz (SEQ_FUZZ_EXAMPLES)")
@pytest.mark.known_defect(*ALL, strict=False)
def test_sequences_fuzz() -> None:
    run = Sequences.TestCase
    run.settings = settings(
        max_examples=FUZZ_EXAMPLES, stateful_step_count=60, derandomize=False, database=None,
        deadline=None, print_blob=True,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    run().runTest()
