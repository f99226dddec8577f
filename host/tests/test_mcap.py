"""MCAP recordings (docs/foxglove.md): the channels, schemas, counts and timestamps of
``ddrive.mcap_log``, read back with the ``mcap`` reader library; ``record``/``plot``/``convert``."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

import can
import jsonschema  # type: ignore[import-untyped]
import pytest
from mcap.reader import make_reader

from ddrive.cli import main
from ddrive.dbc import Protocol
from ddrive.mcap_log import RAW_TOPIC, Geometry, read_frames, write_mcap
from fakebot import ACTIVE, FakeRobot

P = Protocol.load()
T0 = 1_700_000_000.0  # a bus (epoch) time


def frame(name: str, t: float, node: int = 1, **signals: float) -> can.Message:
    msg = P.encode(name, node, signals)
    msg.timestamp = t
    return msg


def run_frames() -> list[can.Message]:
    """A small run: IDLE, ACTIVE, a goal reached, a fault, foreign and node-2 frames."""
    out = [frame("HEARTBEAT", T0, state=1, faults=0, warnings=0, rx_errors=0, counter=0)]
    out.append(frame("SET_STATE", T0 + 0.01, request=1))
    out.append(frame("CMD_GOTO", T0 + 0.02, x=1.0, y=0.5, theta=0.0, goal_id=5, flags=0))
    for i in range(50):
        t = T0 + 0.03 + i * 0.02
        out.append(frame("ODOM_POSE", t, x=i * 0.02, y=0.0, theta=0.0))
        out.append(frame("SIM_TRUTH", t, x=i * 0.021, y=0.001, theta=0.01))
    out.append(frame("HEARTBEAT", T0 + 0.1, state=2, faults=0, warnings=1, rx_errors=0, counter=1))
    out.append(
        frame(
            "GOAL_STATUS",
            T0 + 0.2,
            goal_id=5,
            status=1,
            reason=0,
            queued=0,
            distance=1.0,
            heading_error=0.0,
        )
    )
    out.append(
        frame(
            "GOAL_STATUS",
            T0 + 0.9,
            goal_id=5,
            status=2,
            reason=0,
            queued=0,
            distance=0.0,
            heading_error=0.0,
        )
    )
    out.append(frame("HEARTBEAT", T0 + 1.0, state=3, faults=4, warnings=0, rx_errors=0, counter=2))
    out.append(
        frame("HEARTBEAT", T0 + 1.0, node=2, state=1, faults=0, warnings=0, rx_errors=0, counter=0)
    )
    out.append(
        can.Message(
            timestamp=T0 + 1.1, arbitration_id=0x7F3, data=b"\x01\x02", is_extended_id=False
        )
    )
    return out


def read_all(path: Path) -> tuple[dict[str, tuple[str, str, bytes]], list[tuple[str, int, bytes]]]:
    """{topic: (schema name, schema encoding, schema data)}, [(topic, log_time, data)]."""
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        chans = {
            c.topic: (
                summary.schemas[c.schema_id].name,
                summary.schemas[c.schema_id].encoding,
                summary.schemas[c.schema_id].data,
            )
            for c in summary.channels.values()
        }
        msgs = [(c.topic, m.log_time, m.data) for _, c, m in reader.iter_messages()]
    return chans, msgs


def test_every_channel_schema_and_count(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    frames = run_frames()
    n = write_mcap(iter(frames), path, geometry=Geometry(0.2, 0.05))
    assert n == len(frames)
    chans, msgs = read_all(path)
    count = Counter(topic for topic, _, _ in msgs)
    assert count[RAW_TOPIC] == len(frames)
    found = [P.message_for(m.arbitration_id) for m in frames]
    sent = {f[1].name for f in found if f is not None}
    decoded = {t for t in chans if t.removeprefix("/ddrive/") in {m.name for m in P.db.messages}}
    assert decoded == {f"/ddrive/{name}" for name in sent}  # one channel per DBC message seen
    assert {chans[t][1] for t in decoded} == {"jsonschema"}
    assert count["/ddrive/ODOM_POSE"] == 50 and count["/ddrive/HEARTBEAT"] == 4
    assert chans["/tf"][0] == "foxglove.FrameTransform"
    assert chans["/ddrive/odom_path"][0] == "foxglove.PosesInFrame"
    assert chans["/ddrive/truth_path"][0] == "foxglove.PosesInFrame"
    assert chans["/ddrive/robot"][0] == chans["/ddrive/goals"][0] == "foxglove.SceneUpdate"
    assert chans["/ddrive/log"][0] == "foxglove.Log"
    assert count["/tf"] >= 100  # odom->base_link and world->truth per pose, world->odom
    assert count["/ddrive/goals"] == 2 and count["/ddrive/robot"] >= 1
    assert 2 <= count["/ddrive/odom_path"] <= 10  # decimated in time
    # IDLE, ACTIVE, warning on, goal ACTIVE, goal REACHED, warning off, FAULT, fault bit
    assert count["/ddrive/log"] == 8
    # every JSON message validates against its channel's schema
    for topic, _, data in msgs:
        _name, encoding, schema = chans[topic]
        if encoding == "jsonschema":
            jsonschema.validate(json.loads(data), json.loads(schema))
    raws = [json.loads(d) for t, _, d in msgs if t == RAW_TOPIC]
    assert [r["direction"] for r in raws[:3]] == ["tx", "rx", "rx"]
    assert raws[-1] == {"id": 0x7F3, "data": "0102", "direction": "rx"}
    pose = [json.loads(d) for t, _, d in msgs if t == "/ddrive/ODOM_POSE"]
    assert pose[10]["x"] == pytest.approx(0.2) and pose[10]["node"] == 1  # physical units


def test_foxglove_messages_parse_with_their_protobuf_schemas(tmp_path: Path) -> None:
    from google.protobuf import (  # type: ignore[import-untyped]
        descriptor_pb2,
        descriptor_pool,
        message_factory,
    )

    path = tmp_path / "run.mcap"
    write_mcap(iter(run_frames()), path, geometry=Geometry(0.2, 0.05))
    chans, msgs = read_all(path)
    classes = {}
    for topic, (name, encoding, data) in chans.items():
        if encoding == "protobuf":
            pool = descriptor_pool.DescriptorPool()
            for fd in descriptor_pb2.FileDescriptorSet.FromString(data).file:
                pool.Add(fd)
            classes[topic] = message_factory.GetMessageClass(pool.FindMessageTypeByName(name))
    parsed: dict[str, list[Any]] = {}
    for topic, _, data in msgs:
        if topic in classes:
            parsed.setdefault(topic, []).append(classes[topic].FromString(data))
    assert {t.child_frame_id for t in parsed["/tf"]} == {"odom", "base_link", "truth"}
    assert [m.message for m in parsed["/ddrive/log"]] == [
        "state IDLE",
        "state ACTIVE (was IDLE)",
        "warning CMD_TIMEOUT on",
        "goal 5 ACTIVE",
        "goal 5 REACHED",
        "state FAULT (was ACTIVE)",
        "fault UNDERVOLTAGE",
        "warning CMD_TIMEOUT off",
    ]
    goals = [e for u in parsed["/ddrive/goals"] for e in u.entities]
    assert [e.texts[0].text for e in goals] == ["goal 5: ACTIVE", "goal 5: REACHED"]
    assert goals[0].arrows[0].pose.position.x == pytest.approx(1.0)
    robot = parsed["/ddrive/robot"][0].entities[0]
    assert robot.frame_id == "base_link" and len(robot.cylinders) == 2
    assert robot.cylinders[0].size.x == pytest.approx(0.1)  # wheel diameter from the geometry
    last = parsed["/ddrive/odom_path"][-1]
    assert last.frame_id == "odom" and len(last.poses) >= 40


def test_bus_time_and_raw_frames_byte_for_byte(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    frames = run_frames()
    write_mcap(iter(frames), path)
    back = list(read_frames(path))
    key = [(m.arbitration_id, bytes(m.data), round(m.timestamp * 1e6)) for m in frames]
    assert [(m.arbitration_id, bytes(m.data), round(m.timestamp * 1e6)) for m in back] == key
    assert len(list(read_frames(path, ("rx",)))) == 3  # SET_STATE, CMD_GOTO, 0x7F3


def test_lockstep_stamps_frames_with_simulated_time(tmp_path: Path) -> None:
    path = tmp_path / "ls.mcap"
    frames = [
        frame("SIM_STEP", T0, node=0, steps=10, seq=0),
        frame("ODOM_POSE", T0 + 0.001, x=0.0, y=0.0, theta=0.0),
        frame("SIM_CLOCK", T0 + 0.002, time_us=10_000),
        frame("SIM_STEP", T0 + 5.0, steps=10, seq=1),
        frame("ODOM_POSE", T0 + 5.001, x=0.1, y=0.0, theta=0.0),
        frame("SIM_CLOCK", T0 + 5.002, time_us=20_000),
    ]
    write_mcap(iter(frames), path)
    _, msgs = read_all(path)
    times = [t for topic, t, _ in msgs if topic == RAW_TOPIC]
    assert times == [10_000_000] * 3 + [20_000_000] * 3


def test_record_mcap_then_plot_and_convert(
    channel: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rec, log, png = tmp_path / "run.mcap", tmp_path / "back.log", tmp_path / "plot.png"
    with FakeRobot(channel, truth=True) as fake:
        fake.state = ACTIVE
        fake.v, fake.w = 0.5, 1.0
        fake.params[11] = 0
        assert main(["-i", "virtual", "-c", channel, "record", str(rec), "--duration", "0.5"]) == 0
    _, msgs = read_all(rec)
    count = Counter(topic for topic, _, _ in msgs)
    assert count["/ddrive/ODOM_POSE"] > 10 and count["/ddrive/SIM_TRUTH"] > 10
    assert main(["plot", str(rec), "-o", str(png)]) == 0
    assert "with SIM_TRUTH" in capsys.readouterr().out
    assert main(["convert", str(rec), str(log)]) == 0
    with can.LogReader(log) as reader:
        assert sum(1 for _ in reader) == count[RAW_TOPIC]


@pytest.mark.parametrize("content", [b"", b"not an mcap at all", "truncated", "foreign"])
def test_bad_mcap_is_one_error_line(
    tmp_path: Path, content: bytes | str, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bad.mcap"
    if content == "truncated":
        write_mcap(iter(run_frames()), path)
        path.write_bytes(path.read_bytes()[:300])
    elif content == "foreign":
        from mcap.writer import Writer

        with path.open("wb") as f:
            w = Writer(f)
            w.start()
            s = w.register_schema("x", "jsonschema", b"{}")
            c = w.register_channel("/other", "json", s)
            w.add_message(c, 0, b"{}", 0)
            w.finish()  # type: ignore[no-untyped-call]
    else:
        assert isinstance(content, bytes)
        path.write_bytes(content)
    assert main(["plot", str(path), "-o", str(tmp_path / "x.png")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ")
    assert main(["convert", str(path), str(tmp_path / "x.log")]) == 1
    assert capsys.readouterr().err.count("\n") == 1
