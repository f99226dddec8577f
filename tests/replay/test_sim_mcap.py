"""`ddrive-sim --log FILE.mcap` and `--replay FILE.mcap` (issue 27, docs/foxglove.md §3):
a bus-free replay written as MCAP and as CSV. Every message of the MCAP validates against
its channel's JSON schema; the raw channel is the run's input (rx) and its --tx-log (tx);
the decoded channels are cantools' decoding of the raw frames; /ddrive/sim_state is the
CSV row for row; the decoded channels' schemas are those `ddrive record` writes. An MCAP
of the run, the simulator's or `ddrive record`'s (zstd chunks), replays to the same --log
CSV byte for byte; a truncated, foreign or lz4 .mcap is one error line."""
from __future__ import annotations

import csv
import json
import math
import subprocess
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

import can
import jsonschema
import pytest
from conftest import BUILD
from ddrive.cli import main
from ddrive.dbc import Protocol
from ddrive.mcap_log import RAW_TOPIC, write_mcap
from mcap.reader import make_reader
from test_mcap_roundtrip import drive_log

SIM = BUILD / "ddrive-sim"
P = Protocol.load()


def sim(*args: object, check: bool = True) -> subprocess.CompletedProcess[str]:
    return subprocess.run([SIM, *map(str, args)], capture_output=True, text=True, check=check, timeout=120)


def replay(src: Path, log: Path, *extra: object) -> bytes:
    sim("--replay", src, "--speed", "0", "--truth", "--log", log, *extra)
    return log.read_bytes()


def messages(path: Path) -> list[tuple[Any, Any, Any]]:
    with path.open("rb") as f:
        reader = make_reader(f)
        return list(reader.iter_messages(log_time_order=False))


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("simmcap")
    paths = {k: d / v for k, v in
             {"in": "in.log", "csv": "run.csv", "mcap": "run.mcap", "tx": "tx.log"}.items()}
    drive_log(paths["in"])
    replay(paths["in"], paths["csv"])
    replay(paths["in"], paths["mcap"], "--tx-log", paths["tx"])
    return paths


def test_every_message_validates_against_its_channels_schema(run: dict[str, Path]) -> None:
    count: Counter[str] = Counter()
    validators: dict[int, Any] = {}
    for schema, channel, message in messages(run["mcap"]):
        assert schema is not None and schema.encoding == "jsonschema", channel.topic
        assert channel.message_encoding == "json"
        if schema.id not in validators:
            doc = json.loads(schema.data)
            jsonschema.validators.validator_for(doc).check_schema(doc)
            validators[schema.id] = jsonschema.validators.validator_for(doc)(doc)
        validators[schema.id].validate(json.loads(message.data))
        count[channel.topic] += 1
    for topic in (RAW_TOPIC, "/tf", "/ddrive/log", "/ddrive/sim_state", "/ddrive/HEARTBEAT",
                  "/ddrive/ODOM_POSE", "/ddrive/SIM_TRUTH", "/ddrive/CMD_VELOCITY"):
        assert count[topic] > 0, topic
    with run["mcap"].open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == sum(count.values())


def test_raw_channel_is_the_input_and_the_tx_log(run: dict[str, Path]) -> None:
    raw = [(m.log_time, json.loads(m.data)) for _s, c, m in messages(run["mcap"]) if c.topic == RAW_TOPIC]
    with can.LogReader(run["in"]) as reader:
        want_rx = [(round(m.timestamp * 1e6) * 1000, m.arbitration_id, bytes(m.data).hex()) for m in reader]
    with can.LogReader(run["tx"]) as reader:
        want_tx = [(round(m.timestamp * 1e6) * 1000, m.arbitration_id, bytes(m.data).hex()) for m in reader]
    got = {d: [(t, r["id"], r["data"]) for t, r in raw if r["direction"] == d] for d in ("rx", "tx")}
    assert got["rx"] == want_rx
    assert got["tx"] == want_tx
    times = [t for t, _ in raw]
    assert times == sorted(times)  # file order is time order


def test_decoded_channels_are_cantools_decoding_of_the_raw_frames(run: dict[str, Path]) -> None:
    decoded: dict[str, list[dict[str, Any]]] = defaultdict(list)
    raw = []
    for _s, channel, message in messages(run["mcap"]):
        if channel.topic == RAW_TOPIC:
            raw.append(json.loads(message.data))
        elif channel.topic.startswith("/ddrive/") and channel.topic[8:].isupper():
            decoded[channel.topic[8:]].append(json.loads(message.data))
    want: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in raw:
        frame = P.decode(can.Message(arbitration_id=r["id"], data=bytes.fromhex(r["data"]), is_extended_id=False))
        if frame is not None:
            want[frame.name].append({**frame.signals, "node": frame.node})
    assert decoded.keys() == want.keys()
    for name, rows in want.items():
        assert decoded[name] == rows, name  # exact: the same doubles


def test_schemas_are_those_ddrive_record_writes(run: dict[str, Path], tmp_path: Path) -> None:
    with can.LogReader(run["in"]) as a, can.LogReader(run["tx"]) as b:
        merged = sorted([*a, *b], key=lambda m: m.timestamp)
    py = tmp_path / "record.mcap"
    write_mcap(iter(merged), py)
    with py.open("rb") as f:
        s_py = make_reader(f).get_summary()
    with run["mcap"].open("rb") as f:
        s_c = make_reader(f).get_summary()
    assert s_py is not None and s_c is not None
    by_topic = {c.topic: s_py.schemas[c.schema_id] for c in s_py.channels.values()}
    c_topics = {c.topic: s_c.schemas[c.schema_id] for c in s_c.channels.values()}
    assert set(c_topics) - set(by_topic) == {"/ddrive/sim_state"}
    for topic, schema in c_topics.items():
        if topic.startswith("/ddrive/") and topic[8:].isupper() or topic == RAW_TOPIC:
            assert json.loads(schema.data) == json.loads(by_topic[topic].data), topic
        elif topic != "/ddrive/sim_state":  # Foxglove's: the same type, JSON here, protobuf there
            assert schema.name == by_topic[topic].name, topic


def test_sim_state_is_the_csv(run: dict[str, Path]) -> None:
    with run["csv"].open() as f:
        rows = list(csv.DictReader(f))
    state = [(m.log_time, json.loads(m.data)) for _s, c, m in messages(run["mcap"]) if c.topic == "/ddrive/sim_state"]
    assert len(rows) > 50 and len(state) == len(rows)
    for row, (t, msg) in zip(rows, state, strict=True):
        assert list(msg) == list(row)
        assert {k: float(v) for k, v in row.items()} == {k: float(v) for k, v in msg.items()}
        assert t == round(float(row["t"]) * 1e9)
    assert rows[-1]["x"] != rows[0]["x"]  # the run moved


def test_tf_and_log(run: dict[str, Path]) -> None:
    tf: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    logs = []
    for _s, c, m in messages(run["mcap"]):
        if c.topic == "/tf":
            d = json.loads(m.data)
            tf[d["parent_frame_id"], d["child_frame_id"]].append(d)
        elif c.topic == "/ddrive/log":
            logs.append(json.loads(m.data)["message"])
    assert set(tf) == {("odom", "base_link"), ("world", "truth"), ("world", "odom")}
    with run["csv"].open() as f:
        last = list(csv.DictReader(f))[-1]
    truth = tf["world", "truth"][-1]
    assert truth["translation"]["x"] == pytest.approx(float(last["x"]), abs=1e-6)
    assert 2 * math.atan2(truth["rotation"]["z"], truth["rotation"]["w"]) == pytest.approx(
        float(last["theta"]), abs=1e-6)
    assert any(t.startswith("state ACTIVE") for t in logs), logs


def test_an_mcap_of_the_run_replays_to_the_same_run(run: dict[str, Path], tmp_path: Path) -> None:
    """The simulator's own MCAP, `ddrive record`'s (zstd chunks) and `ddrive convert`'s candump
    log of the simulator's MCAP replay to the CSV of the candump log's replay, byte for byte."""
    first = run["csv"].read_bytes()
    assert replay(run["mcap"], tmp_path / "a.csv") == first
    with can.LogReader(run["in"]) as a, can.LogReader(run["tx"]) as b:
        merged = sorted([*a, *b], key=lambda m: m.timestamp)
    py = tmp_path / "record.mcap"
    write_mcap(iter(merged), py)
    with py.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and {c.compression for c in summary.chunk_indexes} == {"zstd"}
    assert replay(py, tmp_path / "b.csv") == first
    # and the MCAP the replay of the MCAP writes replays to the same run again
    replay(run["mcap"], tmp_path / "again.mcap")
    assert replay(tmp_path / "again.mcap", tmp_path / "c.csv") == first
    # and the host tools read it as one of theirs: `ddrive convert --rx-only` to a candump log
    back = tmp_path / "back.log"
    assert main(["convert", str(run["mcap"]), str(back), "--rx-only"]) == 0
    assert replay(back, tmp_path / "d.csv") == first


def test_a_long_run_has_zstd_chunks_and_replays_the_same(run: dict[str, Path], tmp_path: Path) -> None:
    """15 s: a few MiB of messages, so several chunks (sim/mcap.h: about 1 MiB each)."""
    long = tmp_path / "long.mcap"
    first = replay(run["in"], tmp_path / "long.csv", "--duration", 15)
    replay(run["in"], long, "--duration", 15)
    with long.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.chunk_count == len(summary.chunk_indexes) >= 2
    assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
    assert len(messages(long)) == summary.statistics.message_count
    with long.open("rb") as f:  # the indexed reader, in log time order, finds them all too
        assert sum(1 for _ in make_reader(f).iter_messages()) == summary.statistics.message_count
    assert replay(long, tmp_path / "again.csv", "--duration", 15) == first


def one_error_line(src: Path, *expect: str) -> str:
    r = sim("--replay", src, "--speed", "0", "--log", src.with_suffix(".csv"), check=False)
    assert r.returncode == 2, r
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"ddrive-sim: --replay {src}: "), r.stderr
    assert r.stdout == ""
    for e in expect:
        assert e in lines[0]
    return lines[0]


def test_bad_mcap_is_one_error_line(run: dict[str, Path], tmp_path: Path) -> None:
    data = run["mcap"].read_bytes()
    for n in (0, 5, 8, 40, len(data) // 3, len(data) // 2 + 7, len(data) - 9, len(data) - 1):
        cut = tmp_path / f"cut{n}.mcap"
        cut.write_bytes(data[:n])
        one_error_line(cut)
    foreign = tmp_path / "foreign.mcap"
    foreign.write_bytes(run["in"].read_bytes())
    one_error_line(foreign, "not an MCAP file")
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(data[:8] + bytes(range(256)) * 4)
    one_error_line(garbage)
    one_error_line(tmp_path / "missing.mcap", "No such file")


def test_mcap_of_other_channels_or_lz4_is_one_error_line(tmp_path: Path) -> None:
    import foxglove
    from foxglove.mcap import MCAPCompression, MCAPWriteOptions

    for name, topic, compression, expect in (
        ("other.mcap", "/other", MCAPCompression.Zstd, "no /ddrive/can channel"),
        ("lz4.mcap", RAW_TOPIC, MCAPCompression.Lz4, "chunk compression 'lz4' is not supported"),
    ):
        ctx = foxglove.Context()
        writer = foxglove.open_mcap(tmp_path / name, context=ctx,
                                    writer_options=MCAPWriteOptions(compression=compression))
        foxglove.Channel(topic, schema={"type": "object"}, context=ctx).log(
            {"id": 36, "data": "00", "direction": "rx"}, log_time=0)
        writer.close()
        one_error_line(tmp_path / name, expect)
