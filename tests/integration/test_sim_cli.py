"""ddrive-sim's command line (README "Running the simulator", `ddrive-sim --help`): how a
replay ends, exit codes and messages for bad arguments and files, --tx-log without a bus."""
from __future__ import annotations

import subprocess

import pytest
from conftest import BUILD
from simbus import msg_id

SIM = BUILD / "ddrive-sim"


def run(*args, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([str(SIM), *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, check=False)


def help_text() -> str:
    r = run("--help")
    assert r.returncode == 0
    return r.stdout


def replay_log(path, last_s: float) -> None:
    """ENABLE, then CMD_VELOCITY 0.3 m/s every 20 ms until last_s (log time starts at t0)."""
    t0 = 1700000000.0
    # e2e_mode OFF (the default): the E2E counter and CRC bytes are not checked
    lines = [f"({t0:.6f}) vcan0 {msg_id('SET_STATE'):03X}#010000"]
    k = 1
    while k * 0.02 <= last_s + 1e-9:
        lines.append(f"({t0 + k * 0.02:.6f}) vcan0 {msg_id('CMD_VELOCITY'):03X}#2C0100000000")
        k += 1
    path.write_text("\n".join(lines) + "\n")


def last_log_t(path) -> float:
    return float(path.read_text().splitlines()[-1].split(",")[0])


# ---------------------------------------------------------------- --replay ends by itself

def test_replay_without_duration_ends_one_second_after_its_last_frame(tmp_path):
    log, out, tx = tmp_path / "s.log", tmp_path / "s.csv", tmp_path / "tx.log"
    replay_log(log, 0.5)
    r = run("--replay", log, "--speed", "0", "--log", out, "--tx-log", tx, timeout=120)
    assert r.returncode == 0, r.stderr
    # steps at 0 .. 1.499 s (last frame 0.5 s + 1 s); --log rows every 20 ms from 0
    assert last_log_t(out) == pytest.approx(1.48, abs=1e-9)
    last_tx = float(tx.read_text().splitlines()[-1].split()[0].strip("()"))
    assert 1.4 < last_tx < 1.5
    v_end = float(out.read_text().splitlines()[-1].split(",")[4])
    assert abs(v_end) < 0.01, "1 s after the last command the watchdog has brought it to rest"
    assert "1 s after the log's last frame" in help_text()


def test_replay_duration_overrides_the_tail(tmp_path):
    log, out = tmp_path / "s.log", tmp_path / "s.csv"
    replay_log(log, 0.5)
    assert run("--replay", log, "--speed", "0", "--log", out, "--duration", "0.3").returncode == 0
    assert last_log_t(out) == pytest.approx(0.28, abs=1e-9)
    assert run("--replay", log, "--speed", "0", "--log", out, "--duration", "2").returncode == 0
    assert last_log_t(out) == pytest.approx(1.98, abs=1e-9)


def test_replay_of_an_empty_log_ends_after_the_tail(tmp_path):
    log, out = tmp_path / "empty.log", tmp_path / "s.csv"
    log.write_text("")
    r = run("--replay", log, "--speed", "0", "--log", out)
    assert r.returncode == 0, r.stderr
    assert last_log_t(out) == pytest.approx(0.98, abs=1e-9)


# ---------------------------------------------------------------- exit codes and messages

@pytest.mark.parametrize("args, names", [
    (["--open-loop", "{d}/missing.csv", "--out", "{d}/o.csv"], "--open-loop {d}/missing.csv"),
    (["--open-loop", "{d}/in.csv", "--out", "{d}/no/dir/o.csv"], "--out {d}/no/dir/o.csv"),
    (["--replay", "{d}/missing.log"], "--replay {d}/missing.log"),
    (["--robot", "{d}/missing.ini"], "{d}/missing.ini"),
    (["--replay", "{d}/in.log", "--log", "{d}/no/dir/o.csv"], "--log {d}/no/dir/o.csv"),
    (["--replay", "{d}/in.log", "--tx-log", "{d}/no/dir/o.log"], "--tx-log {d}/no/dir/o.log"),
    (["--replay", "{d}/in.log", "--estop-log", "{d}/no/dir/o.log"], "--estop-log {d}/no/dir/o.log"),
    (["--replay", "{d}/bad.log"], "{d}/bad.log:2:"),
    (["--open-loop", "{d}/bad.csv", "--out", "{d}/o.csv"], "{d}/bad.csv:2: left_voltage"),
])
def test_bad_argument_or_file_exits_2_naming_it(tmp_path, args, names):
    (tmp_path / "in.csv").write_text("t,left_voltage,right_voltage\n0,1,1\n")
    (tmp_path / "bad.csv").write_text("t,left_voltage,right_voltage\n0,x,1\n")
    (tmp_path / "in.log").write_text("(0.000000) vcan0 022#010000\n")
    (tmp_path / "bad.log").write_text("(0.000000) vcan0 022#010000\nnot a frame\n")
    duration = ["--duration", "0.01"] if "--replay" in args else []
    r = run(*[a.format(d=tmp_path) for a in args], *duration)
    assert r.returncode == 2, r.stderr
    assert r.stderr.startswith("ddrive-sim: ") and names.format(d=tmp_path) in r.stderr.splitlines()[0]


def test_missing_can_interface_exits_1_saying_so(tmp_path):
    r = run("--channel", "nosuchcan0", "--duration", "0.01")
    assert r.returncode == 1, r.stderr
    assert "nosuchcan0" in r.stderr
    assert "2 bad arguments, or a file named by one that cannot be opened" in help_text()
    assert "1 no CAN interface" in help_text()


def test_fault_shape_error_mentions_duration():
    for bad in ("stall", "stall@-1", "@1"):
        r = run("--fault", bad)
        assert r.returncode == 2
        assert "KIND@T[+DURATION][:ARG]" in r.stderr, r.stderr


# ---------------------------------------------------------------- --tx-log and the bus

def test_tx_log_without_a_bus_only_with_replay(tmp_path):
    log, tx = tmp_path / "in.log", tmp_path / "tx.log"
    log.write_text("(0.000000) vcan0 022#010000\n")
    # with --replay and no --channel: no bus at all, the frames go to the file
    r = run("--replay", log, "--speed", "0", "--duration", "0.25", "--tx-log", tx)
    assert r.returncode == 0, r.stderr
    heartbeats = [ln for ln in tx.read_text().splitlines() if f" {msg_id('HEARTBEAT'):03X}#" in ln]
    assert len(heartbeats) == 3  # at 0, 0.1, 0.2 s
    # without --replay the run is live and needs its interface, --tx-log or not
    r = run("--channel", "nosuchcan0", "--duration", "0.01", "--tx-log", tmp_path / "tx2.log")
    assert r.returncode == 1, r.stderr
    assert "and no --channel there is no bus" in help_text()
    assert "also with no bus" not in help_text()
