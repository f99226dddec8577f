"""The examples run as documented, here against the fake robot on a virtual bus."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path
from types import ModuleType

import pytest

from fakebot import IDLE, FakeRobot

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def load(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_square_example(channel: str, capsys: pytest.CaptureFixture[str]) -> None:
    with FakeRobot(channel) as fake:
        argv = [
            "-i",
            "virtual",
            "-c",
            channel,
            "--side",
            "0.1",
            "--speed",
            "0.3",
            "--turn-rate",
            "3",
        ]
        load("square").main(argv)
        extent = fake.extent
    # wall-clock feedback: loose, since it runs late under CPU load
    assert extent == pytest.approx((0.0, 0.1, 0.0, 0.1), abs=0.03)
    assert capsys.readouterr().out.startswith("closing error ")


def test_kp_sweep_example(channel: str, capsys: pytest.CaptureFixture[str]) -> None:
    with FakeRobot(channel) as fake:
        kp_before = fake.params[8]
        argv = ["-i", "virtual", "-c", channel, "--kp", "0.4", "1.2", "--duration", "0.2"]
        load("kp_sweep").main(argv)
        assert fake.params[8] == kp_before  # restored
        assert fake.params[7] == 10000
        assert fake.state == IDLE  # Robot(disable_on_close=True): a script ends IDLE
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["speed_kp", "rise", "ms", "overshoot", "%"]
    rows = [[float(x) for x in line.split()] for line in lines[1:]]
    assert [r[0] for r in rows] == [0.4, 1.2]
    # The fake's wheels follow commands at once: the step rises within one sample.
    assert all(0 <= r[1] <= 20 and r[2] == 0 for r in rows)


def test_step_metrics() -> None:
    step = load("kp_sweep").step_metrics
    samples = [(0.01 * k, 10.0 * (1 - math.exp(-0.01 * k / 0.1))) for k in range(200)]
    rise, overshoot = step(samples, 10.0)
    assert rise == pytest.approx(0.1 * math.log(9), abs=0.011)  # first-order: tau ln 9
    assert overshoot == 0.0
    rise, overshoot = step([(0, 0), (0.1, 5), (0.2, 11), (0.3, 10)], 10.0)
    assert rise == pytest.approx(0.1) and overshoot == pytest.approx(10.0)
    assert math.isnan(step([(0, 0), (1, 5)], 10.0)[0])
