"""Robot against the fake robot: telemetry, state changes, timeouts, params, motion."""

from __future__ import annotations

import math
import struct
import time
from typing import Any

import can
import can.interfaces.virtual
import pytest

from ddrive import (
    BusError,
    DdriveError,
    NoResponse,
    OutOfRange,
    ParamError,
    Robot,
    StateError,
)
from ddrive.errors import RobotClosed
from ddrive.robot import TELEMETRY
from fakebot import (
    ACTIVE,
    CMD_GOTO,
    CMD_VELOCITY,
    CMD_WHEELS,
    ESTOPPED,
    FAULT,
    IDLE,
    NOT_IN_THIS_STATE,
    NVM_ERROR,
    ODOM_POSE,
    OUT_OF_RANGE,
    PARAMS,
    READ_ONLY,
    ROOT,
    SET_POSE,
    SET_STATE,
    UNKNOWN_INDEX,
    FakeRobot,
    pose_bytes,
)

#: Seconds to wait for what the fake robot sends at once: generous, for a loaded machine.
PATIENCE = 30.0


def velocity_frames(fake: FakeRobot) -> list[tuple[float, float, float]]:
    """(timestamp, linear m/s, angular rad/s) of every CMD_VELOCITY the fake received,
    once the last one it received is a stop."""
    out = []
    for m in fake.wait_frames(CMD_VELOCITY, lambda f: bool(f) and not any(f[-1].data[:4])):
        lin, ang = struct.unpack("<hh", bytes(m.data[:4]))
        out.append((m.timestamp, lin * 1e-3, ang * 1e-3))
    return out


# ---------------------------------------------------------------- telemetry
def test_every_telemetry_message_decodes(channel: str, bus: can.BusABC) -> None:
    fake = FakeRobot(channel, truth=True)
    fake.telemetry = {
        "pose": (1.2345, -0.5, 0.7854),
        "twist": (0.25, -0.5),
        "wheels": (3.14, -2.5, 6.5, -3.25),
        "power": (1.234, -0.5, 12.34),
        "truth": (1.2, -0.51, 0.78),
    }
    fake.state, fake.faults, fake.warnings, fake.rx_errors = FAULT, 0b10101, 0b101, 513
    with fake, Robot(bus) as robot:
        if True:
            robot.wait_for(
                lambda r: (
                    None not in (r.heartbeat, r.pose, r.twist, r.wheels, r.power, r.truth)
                    and r.heartbeat is not None
                    and r.heartbeat.state == "FAULT"
                ),
                PATIENCE,
                "all telemetry",
            )
            hb, pose, twist = robot.heartbeat, robot.pose, robot.twist
            wheels, power, truth = robot.wheels, robot.power, robot.truth
    assert hb is not None and pose is not None and twist is not None
    assert wheels is not None and power is not None and truth is not None
    assert hb.state == "FAULT"
    assert hb.faults == ("OVERCURRENT_LEFT", "UNDERVOLTAGE", "ENCODER_RIGHT")
    assert hb.warnings == ("CMD_TIMEOUT", "RX_OVERRUN")
    assert hb.rx_errors == 513
    assert 0 <= hb.counter <= 255
    assert (pose.x, pose.y, pose.theta) == pytest.approx((1.2345, -0.5, 0.7854), abs=1e-9)
    assert (twist.linear, twist.angular) == pytest.approx((0.25, -0.5), abs=1e-9)
    assert (wheels.left_speed, wheels.right_speed) == pytest.approx((3.14, -2.5), abs=1e-9)
    assert (wheels.left_voltage, wheels.right_voltage) == pytest.approx((6.5, -3.25), abs=1e-9)
    assert (power.left_current, power.right_current) == pytest.approx((1.234, -0.5), abs=1e-9)
    assert power.battery_voltage == pytest.approx(12.34, abs=1e-9)
    assert (truth.x, truth.y, truth.theta) == pytest.approx((1.2, -0.51, 0.78), abs=1e-9)
    # stamped on the Robot's clock (the wall clock's time.monotonic here), never ahead
    assert 0 <= time.monotonic() - pose.timestamp < 60


def test_telemetry_is_none_until_seen(bus: can.BusABC) -> None:
    with Robot(bus) as robot:
        assert robot.heartbeat is None and robot.pose is None and robot.truth is None


def test_telemetry_attributes_are_read_only(bus: can.BusABC) -> None:
    with Robot(bus) as robot:
        for name in TELEMETRY.values():
            with pytest.raises(AttributeError, match="read-only"):
                setattr(robot, name, None)


def test_listener_callback_gets_decoded_values(robot: Robot) -> None:
    seen: list[str] = []
    robot.add_listener(lambda name, value: seen.append(name))
    robot.wait_for(lambda r: "WHEEL_STATE" in seen and "HEARTBEAT" in seen, PATIENCE)
    assert robot.truth is None  # the fake sends no SIM_TRUTH by default
    assert "SIM_TRUTH" not in seen


def test_bad_length_frame_is_counted_not_fatal(robot: Robot, bus: can.BusABC, channel: str) -> None:
    with can.Bus(interface="virtual", channel=channel) as other:
        other.send(can.Message(arbitration_id=0x41, data=b"\x01\x02", is_extended_id=False))
        other.send(can.Message(arbitration_id=0x21, data=b"\x01\x02", is_extended_id=False))
        robot.wait_for(lambda r: r.decode_errors >= 1, PATIENCE, "a decode error")
    robot.wait_heartbeat()  # still alive
    assert robot.decode_errors == 1  # node 2's bad frame is not node 1's business


# ---------------------------------------------------------------- node ids
def test_node_3_maps_ids_and_ignores_other_nodes(channel: str, bus: can.BusABC) -> None:
    one, three = FakeRobot(channel, node=1), FakeRobot(channel, node=3)
    one.telemetry = {
        "pose": (1.0, 1.0, 0.0),
        "twist": (0, 0),
        "wheels": (0, 0, 0, 0),
        "power": (0, 0, 12),
    }
    three.telemetry = {
        "pose": (3.0, -3.0, 0.5),
        "twist": (0, 0),
        "wheels": (0, 0, 0, 0),
        "power": (0, 0, 12),
    }
    with one, three:
        with Robot(bus, node_id=3, disable_on_close=False) as robot:
            robot.wait_for(lambda r: r.pose is not None, PATIENCE)
            assert robot.pose is not None
            assert (robot.pose.x, robot.pose.y) == pytest.approx((3.0, -3.0))
            robot.enable()
            assert robot.param_get("wheel_radius") == pytest.approx(0.05)
        assert three.state == ACTIVE
        assert one.state == IDLE
        assert [m.arbitration_id for m in three.frames(SET_STATE)] == [0x62]
        assert not one.frames(SET_STATE)


@pytest.mark.parametrize("node", [0, 63, 1.5, True, "1", None])
def test_node_id_not_an_integer_1_to_62_is_out_of_range(bus: can.BusABC, node: object) -> None:
    """Issue 28.5: one clear OutOfRange (a ValueError), not DbcError or a raw TypeError."""
    with pytest.raises(OutOfRange, match=r"1\.\.62"):
        Robot(bus, node_id=node)  # type: ignore[arg-type]


# ---------------------------------------------------------------- state changes
def test_enable_disable_confirmed_by_heartbeat(robot: Robot, fake: FakeRobot) -> None:
    assert robot.enable().state == "ACTIVE"
    assert fake.state == ACTIVE
    assert robot.heartbeat is not None and robot.heartbeat.state == "ACTIVE"
    assert robot.disable().state == "IDLE"
    assert fake.state == IDLE


def test_estop_then_clear(robot: Robot, fake: FakeRobot) -> None:
    robot.enable()
    assert robot.estop().state == "ESTOP"
    assert fake.state == ESTOPPED
    with pytest.raises(StateError, match="ddrive clear") as info:
        robot.enable()
    assert info.value.state == "ESTOP"
    assert robot.clear_faults().state == "IDLE"


def test_estop_broadcast_uses_id_zero(robot: Robot, fake: FakeRobot) -> None:
    robot.estop(broadcast=True)
    assert [m.arbitration_id for m in fake.received] == [0x000]


def test_enable_refused_in_fault_names_the_faults(robot: Robot, fake: FakeRobot) -> None:
    fake.state, fake.faults = FAULT, 8
    robot.wait_for(lambda r: r.heartbeat is not None and r.heartbeat.state == "FAULT", PATIENCE)
    with pytest.raises(StateError, match="ENCODER_LEFT") as info:
        robot.enable()
    assert info.value.faults == ("ENCODER_LEFT",)


def test_clear_with_cause_still_there_is_a_state_error(robot: Robot, fake: FakeRobot) -> None:
    fake.state, fake.faults, fake.fault_cause = FAULT, 1, True
    with pytest.raises(StateError, match="still latched"):
        robot.clear_faults()


def test_ignored_state_request_is_a_state_error(robot: Robot, fake: FakeRobot) -> None:
    fake.ignore_state_requests = True
    with pytest.raises(StateError, match="stayed IDLE"):
        robot.enable()


def test_silent_robot_state_request_is_no_response(robot: Robot, fake: FakeRobot) -> None:
    with fake.lock:  # the fake sends under its lock: nothing is half-sent after this
        fake.silent = True
    # a marker frame behind whatever the fake sent last: once the robot has seen it, no
    # earlier heartbeat is still on its way to be taken for an answer
    with can.Bus(interface="virtual", channel=fake.channel) as marker:
        marker.send(
            can.Message(
                arbitration_id=(1 << 5) | ODOM_POSE,
                data=pose_bytes(-7.0, 7.0, 0.5),
                is_extended_id=False,
            )
        )
        robot.wait_for(
            lambda r: r.pose is not None and r.pose.x == pytest.approx(-7.0),
            PATIENCE,
            "the marker frame",
        )
    with pytest.raises(NoResponse, match="no heartbeat from node 1"):
        robot.enable(timeout=0.2)


# ---------------------------------------------------------------- timeouts
def test_wait_heartbeat_times_out_without_robot(bus: can.BusABC) -> None:
    with Robot(bus) as robot, pytest.raises(NoResponse, match=r"within 0\.1 s"):
        robot.wait_heartbeat(0.1)


def test_wait_for_times_out_naming_what(robot: Robot) -> None:
    with pytest.raises(NoResponse, match="the moon"):
        robot.wait_for(lambda r: False, 0.1, "the moon")


def test_param_without_response_is_no_response(robot: Robot, fake: FakeRobot) -> None:
    fake.param_silent = True
    with pytest.raises(NoResponse, match="PARAM_RESPONSE"):
        robot.param_get("speed_kp", timeout=0.1)
    with pytest.raises(NoResponse):
        robot.param_save(timeout=0.1)


def test_drive_without_heartbeat_is_no_response(bus: can.BusABC) -> None:
    with Robot(bus, response_timeout=0.1) as robot, pytest.raises(NoResponse):
        robot.drive(0.1, 0.0, 0.1)


def test_wait_after_bus_failure_is_a_bus_error(channel: str) -> None:
    bus = can.Bus(interface="virtual", channel=channel)
    robot = Robot(bus)
    try:
        bus.shutdown()  # the notifier's next recv fails
        with pytest.raises(BusError, match="closed bus"):
            robot.wait_heartbeat(1.0)
    finally:
        robot.close()


def test_closed_robot_refuses_to_send(bus: can.BusABC) -> None:
    robot = Robot(bus)
    robot.close()
    with pytest.raises(DdriveError, match="closed"):
        robot.set_velocity(0.0, 0.0)


def test_second_robot_on_one_bus_is_a_bus_error(robot: Robot, bus: can.BusABC) -> None:
    with pytest.raises(BusError, match="Notifier"):
        Robot(bus, node_id=2)


# ---------------------------------------------------------------- parameters
def test_param_get_scales_raw_to_physical(robot: Robot, fake: FakeRobot) -> None:
    fake.params[1] = 51234
    assert robot.param_get("wheel_radius") == pytest.approx(0.051234, abs=1e-12)
    assert robot.param_get("speed_kp") == pytest.approx(PARAMS[8].default * 1e-3)
    assert robot.param_get("encoder_cpr") == 1920


def test_param_set_round_trip_with_scaling(robot: Robot, fake: FakeRobot) -> None:
    assert robot.param_set("wheel_radius", 0.0512) == pytest.approx(0.0512)
    assert fake.params[1] == 51200
    assert robot.param_set("cmd_timeout", 0.5) == pytest.approx(0.5)
    assert fake.params[11] == 500
    assert robot.param_set("timeout_action", "COAST") == 1
    assert fake.params[12] == 1
    assert robot.param_get("timeout_action") == 1


def test_param_list_reads_all_in_index_order(robot: Robot, fake: FakeRobot) -> None:
    values = robot.param_list()
    assert list(values) == [row.name for row in PARAMS]
    for index, row in enumerate(PARAMS):
        assert values[row.name] == pytest.approx(fake.params[index] * row.scale)


def test_param_out_of_range_keeps_old_value(robot: Robot, fake: FakeRobot) -> None:
    with pytest.raises(ParamError, match="out of range") as info:
        robot.param_set("wheel_radius", 0.9)
    assert info.value.status == "OUT_OF_RANGE"
    assert info.value.value == pytest.approx(0.05)
    assert fake.params[1] == 50000
    assert fake.frames(0x08)  # the robot judged it, not the host


@pytest.mark.parametrize(
    ("status", "name"),
    [
        (UNKNOWN_INDEX, "UNKNOWN_INDEX"),
        (OUT_OF_RANGE, "OUT_OF_RANGE"),
        (READ_ONLY, "READ_ONLY"),
        (NOT_IN_THIS_STATE, "NOT_IN_THIS_STATE"),
        (NVM_ERROR, "NVM_ERROR"),
    ],
)
def test_each_param_status_is_a_param_error(
    robot: Robot, fake: FakeRobot, status: int, name: str
) -> None:
    fake.param_status = status
    with pytest.raises(ParamError) as info:
        robot.param_get("speed_ki")
    assert info.value.status == name
    assert info.value.name == "speed_ki"


def test_param_read_only(robot: Robot) -> None:
    with pytest.raises(ParamError, match="read-only") as info:
        robot.param_set("firmware_version", 5)
    assert info.value.status == "READ_ONLY"


def test_param_idle_only_while_active(robot: Robot) -> None:
    robot.enable()
    with pytest.raises(ParamError, match="ddrive disable") as info:
        robot.param_set("wheel_separation", 0.25)
    assert info.value.status == "NOT_IN_THIS_STATE"
    assert robot.param_set("max_linear_speed", 1.0) == pytest.approx(1.0)


def test_param_save_nvm_error(robot: Robot, fake: FakeRobot) -> None:
    robot.param_save()
    fake.nvm_fail = True
    with pytest.raises(ParamError, match="NVM") as info:
        robot.param_save()
    assert info.value.status == "NVM_ERROR"


def test_param_defaults(robot: Robot, fake: FakeRobot) -> None:
    robot.param_set("speed_kp", 1.5)
    robot.param_defaults()
    assert fake.params[8] == PARAMS[8].default


def test_param_unknown_name_sends_nothing(robot: Robot, fake: FakeRobot) -> None:
    with pytest.raises(ParamError, match="unknown parameter"):
        robot.param_get("nope")
    assert not fake.frames(0x08)


def test_param_value_that_fits_no_int32(robot: Robot) -> None:
    with pytest.raises(OutOfRange):
        robot.param_set("wheel_radius", 1e9)


# ---------------------------------------------------------------- motion
def test_drive_streams_at_rate_then_stops(robot: Robot, fake: FakeRobot) -> None:
    robot.enable()
    robot.drive(0.2, 0.1, duration=0.4, rate_hz=50)
    frames = velocity_frames(fake)
    moving = [f for f in frames if f[1:] != (0.0, 0.0)]
    assert len(moving) == 20
    assert all(f[1:] == pytest.approx((0.2, 0.1)) for f in moving)
    assert frames[-1][1:] == (0.0, 0.0)
    # Frame k is never sent before t0 + k / rate: 19 periods at least (clock granularity aside).
    assert moving[-1][0] - moving[0][0] >= 19 / 50 - 0.005
    assert frames[-1][0] - moving[0][0] >= 0.4 - 0.005
    robot.wait_for(lambda r: r.twist is not None and r.twist.linear == 0, PATIENCE, "stop")
    assert fake.v == 0.0


def test_drive_wheels_streams_and_stops(robot: Robot, fake: FakeRobot) -> None:
    robot.enable()
    robot.drive_wheels(2.0, -2.0, duration=0.1, rate_hz=100)
    received = fake.wait_frames(CMD_WHEELS, lambda f: bool(f) and not any(f[-1].data[:6]))
    frames = [tuple(int.from_bytes(m.data[k:k + 3], "little", signed=True) for k in (0, 3))
              for m in received]
    assert frames[:-1] == [(2000, -2000)] * 10
    assert frames[-1] == (0, 0)


def test_drive_when_idle_is_a_state_error_and_sends_nothing(robot: Robot, fake: FakeRobot) -> None:
    with pytest.raises(StateError, match="ddrive enable"):
        robot.drive(0.1, 0.0, 0.2)
    assert not fake.frames(CMD_VELOCITY)


def test_drive_stops_when_robot_leaves_active(robot: Robot, fake: FakeRobot) -> None:
    robot.enable()
    fake.state, fake.faults = FAULT, 16
    with pytest.raises(StateError, match="ENCODER_RIGHT"):
        robot.drive(0.1, 0.0, 2.0)
    assert velocity_frames(fake)[-1][1:] == (0.0, 0.0)


def test_drive_out_of_range_is_out_of_range(robot: Robot) -> None:
    robot.enable()
    with pytest.raises(OutOfRange, match="linear"):
        robot.drive(20.0, 0.0, 0.1)


def test_set_velocity_moves_and_context_exit_stops(bus: can.BusABC, fake: FakeRobot) -> None:
    with Robot(bus) as robot:
        robot.enable()
        robot.set_velocity(0.3, 0.0)
        robot.wait_for(lambda r: r.twist is not None and r.twist.linear > 0.29, PATIENCE, "motion")
    assert velocity_frames(fake)[-1][1:] == (0.0, 0.0)


def test_context_exit_without_motion_sends_no_command(bus: can.BusABC, fake: FakeRobot) -> None:
    with Robot(bus) as robot:
        robot.wait_heartbeat()
        robot.param_get("speed_kp")
    assert not fake.frames(CMD_VELOCITY)


def test_set_pose_resets_odometry(robot: Robot, fake: FakeRobot) -> None:
    robot.set_pose(1.5, -2.25, -math.pi / 2)
    robot.wait_for(lambda r: r.pose is not None and r.pose.x == pytest.approx(1.5), PATIENCE)
    assert robot.pose is not None
    assert robot.pose.y == pytest.approx(-2.25)
    assert robot.pose.theta == pytest.approx(-math.pi / 2, abs=1e-4)


class _LaggingBus(can.BusABC):
    """A bus on which heartbeats the robot sent before a SET_STATE reach us only after it
    (a loaded host's receive lag): three stale IDLE ones, then the ACTIVE answer."""

    def __init__(self) -> None:
        import queue

        self.rx: queue.Queue[can.Message] = queue.Queue()
        self.counter = 0
        super().__init__(channel="lagging")
        self.channel_info = "lagging"

    def heartbeat(self, state: int, timestamp: float) -> can.Message:
        self.counter += 1
        data = struct.pack("<BBBHB", state, 0, 0, 0, self.counter & 0xFF)
        return can.Message(
            arbitration_id=(1 << 5) | 0x01, data=data, is_extended_id=False, timestamp=timestamp
        )

    def send(self, msg: can.Message, timeout: float | None = None) -> None:  # noqa: ARG002
        import threading

        if msg.arbitration_id == (1 << 5) | SET_STATE:
            before = time.time() - 0.25
            for k in range(3):
                self.rx.put(self.heartbeat(IDLE, before + 0.01 * k))
            # the answer comes a while later (a stimulus, not a wait: any delay will do)
            answer = self.heartbeat(ACTIVE, time.time())
            self.answer = threading.Timer(0.3, self.rx.put, (answer,))
            self.answer.start()

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        import queue

        try:
            return self.rx.get(timeout=timeout), False
        except queue.Empty:
            return None, False


def test_heartbeats_from_before_a_request_do_not_refuse_it() -> None:
    bus = _LaggingBus()
    try:
        with Robot(bus, response_timeout=PATIENCE) as robot:
            bus.rx.put(bus.heartbeat(IDLE, time.time()))
            robot.wait_heartbeat()
            assert robot.enable().state == "ACTIVE"
    finally:
        bus.answer.join()
        bus.shutdown()


# ---------------------------------------------------------------- issue 28: the API's defects
class _ClosingBus(can.interfaces.virtual.VirtualBus):
    """A virtual bus that fails as a shut-down SocketCAN bus does: ValueError on send."""

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self._is_shutdown:
            raise ValueError("file descriptor cannot be a negative integer (-1)")
        super().send(msg, timeout)


def test_bus_shut_down_mid_goal_is_a_bus_error_and_close_is_safe(
    channel: str, fake: FakeRobot
) -> None:
    """Issue 28.2: bus.shutdown() from another thread while a goal runs: BusError, and
    close() (and leaving a with block) raises nothing over it."""
    import threading

    bus = _ClosingBus(channel=channel)
    fake.state = ACTIVE
    robot = Robot(bus, response_timeout=PATIENCE)
    shut: list[threading.Thread] = []

    def on_frame(name: str, value: object) -> None:
        if name == "GOAL_STATUS" and not shut:
            shut.append(threading.Thread(target=bus.shutdown))
            shut[0].start()

    robot.add_listener(on_frame)
    with pytest.raises(BusError):
        robot.goto(5.0, 0.0, timeout=PATIENCE)
    shut[0].join()
    robot.close()  # nothing raised
    with pytest.raises(KeyError), Robot(bus) as again:  # the original exception stays
        again._moved = True
        raise KeyError("the user's")


@pytest.mark.parametrize(
    "call",
    [
        lambda r: r.set_velocity(math.nan, 0.0),
        lambda r: r.set_wheels(0.0, math.inf),
        lambda r: r.drive(0.1, math.nan, 0.1),
        lambda r: r.drive(0.1, 0.0, math.nan),
        lambda r: r.set_pose(math.nan, 0.0, 0.0),
        lambda r: r.goto(0.1, 0.0, timeout=math.nan),
        lambda r: r.goto(math.nan, 0.0),
        lambda r: r.goto(0.0, 0.0, 90),  # issue 28.4: degrees given as radians
        lambda r: r.set_pose(0.0, 0.0, -4.0),
        lambda r: r.follow([(0.1 * k, 0.0) for k in range(1, 19)] + [(math.nan, 0.0), (2.0, 0.0)]),
        lambda r: r.follow([(0.1, 0.0), (0.2, 0.0, 7.0)]),
        lambda r: r.follow([]),
        lambda r: r.wait_for(lambda _r: True, math.nan),
    ],
)
def test_bad_numbers_are_refused_before_anything_is_sent(
    robot: Robot, fake: FakeRobot, call: Any
) -> None:
    """Issues 28.3 and 28.4: NaN, inf and headings outside -pi..pi are OutOfRange before
    any frame leaves (a whole path is checked first)."""
    robot.enable()
    before = len(fake.received)
    with pytest.raises(OutOfRange):
        call(robot)
    sent = [m.arbitration_id & 0x1F for m in fake.received[before:]]
    assert not {CMD_VELOCITY, CMD_WHEELS, CMD_GOTO, SET_POSE} & set(sent), sent


def test_close_from_another_thread_mid_goal_says_closed(robot: Robot, fake: FakeRobot) -> None:
    """Issue 28.8: not "aborted by the robot (MOTION_COMMAND)"."""
    import threading

    robot.enable()
    closer: list[threading.Thread] = []

    def on_frame(name: str, value: object) -> None:
        if name == "GOAL_STATUS" and not closer:
            closer.append(threading.Thread(target=robot.close))
            closer[0].start()

    robot.add_listener(on_frame)
    with pytest.raises(RobotClosed, match="closed"):
        robot.goto(5.0, 0.0, timeout=PATIENCE)
    closer[0].join()


def test_enable_when_active_and_disable_when_idle_send_nothing(
    robot: Robot, fake: FakeRobot
) -> None:
    """Issue 28.9: a no-op request is not sent (the firmware would count it)."""
    assert robot.disable().state == "IDLE"
    assert robot.enable().state == "ACTIVE"
    assert robot.enable().state == "ACTIVE"
    assert robot.disable().state == "IDLE"
    assert robot.disable().state == "IDLE"
    assert len(fake.frames(SET_STATE)) == 2
    robot.wait_heartbeat()
    assert fake.rx_errors == 0


def test_type_hints_of_the_api_resolve() -> None:
    """Issue 28.11: typing.get_type_hints works on every public method of Robot."""
    import typing

    from ddrive.telemetry import Goal

    for name in dir(Robot):
        attr = getattr(Robot, name)
        if not name.startswith("_") and callable(attr):
            typing.get_type_hints(attr)
    mixed: list[Goal] = [(0.0, 0.0), (1.0, 0.0, 0.5), (1.0, 1.0, None)]  # mypy takes it
    assert len(mixed) == 3


def test_param_values_are_the_dbc_s_decimals_and_integers_are_int(robot: Robot) -> None:
    """Issue 28.12: 0.45, not 0.44999999999999996; encoder_cpr an int."""
    assert robot.param_set("wheel_separation", 0.45) == 0.45
    assert robot.param_get("wheel_separation") == 0.45
    cpr = robot.param_get("encoder_cpr")
    assert isinstance(cpr, int) and not isinstance(cpr, bool)


def test_wall_clock_robot_without_heartbeat_hints_at_lockstep(bus: can.BusABC) -> None:
    """Issue 28.15: a lockstepped simulator is silent until granted: say so."""
    with Robot(bus) as robot, pytest.raises(NoResponse, match="SimClock"):
        robot.wait_heartbeat(0.05)


# ---------------------------------------------------------------- typed states, exports
def test_states_faults_warnings_are_enums_from_the_dbc(channel: str, bus: can.BusABC) -> None:
    import enum

    import ddrive
    from ddrive.dbc import Protocol

    p = Protocol.load()
    for kind, (message, signal) in {
        ddrive.RobotState: ("HEARTBEAT", "state"),
        ddrive.RobotFault: ("HEARTBEAT", "faults"),
        ddrive.RobotWarning: ("HEARTBEAT", "warnings"),
        ddrive.GoalState: ("GOAL_STATUS", "status"),
    }.items():
        assert {m.value: m.name for m in kind} == p.choices(message, signal)
    assert issubclass(ddrive.RobotFault, enum.IntFlag)
    fake = FakeRobot(channel)
    fake.state, fake.faults, fake.warnings = FAULT, 0b10101, 0b101
    with fake, Robot(bus) as robot:
        robot.wait_for(lambda r: r.heartbeat is not None, PATIENCE, "a heartbeat")
        assert robot.state == ddrive.RobotState.FAULT
        assert robot.faults == 0b10101 and ddrive.RobotFault.UNDERVOLTAGE in robot.faults
        assert robot.warnings == ddrive.RobotWarning.CMD_TIMEOUT | ddrive.RobotWarning.RX_OVERRUN


def test_every_exported_name_is_there_and_the_errors_derive_from_one_base() -> None:
    """Issue 28.6: GoalAborted, GoalResult, GoalStatus, RobotFileError are exported."""
    import ddrive

    for name in ("GoalAborted", "GoalResult", "GoalStatus", "RobotFileError", "GoalTimeout"):
        assert name in ddrive.__all__
    for name in ddrive.__all__:
        value = getattr(ddrive, name)
        if isinstance(value, type) and issubclass(value, Exception):
            assert issubclass(value, ddrive.DdriveError), name


# ---------------------------------------------------------------- ownership (lock.py)
@pytest.fixture
def lock_dir(tmp_path: Any, monkeypatch: pytest.MonkeyPatch) -> Any:
    monkeypatch.setenv("DDRIVE_LOCK_DIR", str(tmp_path))
    return tmp_path


def test_second_robot_on_a_node_is_refused_in_one_line(channel: str, lock_dir: Any) -> None:
    from ddrive import NodeBusy

    with can.Bus(interface="virtual", channel=channel) as one, can.Bus(
        interface="virtual", channel=channel
    ) as two, Robot(one):
        with pytest.raises(NodeBusy) as err:
            Robot(two)
        text = str(err.value)
        assert "\n" not in text and "node 1" in text and "take_over=True" in text
        with Robot(two, node_id=2):  # another node is free
            pass
    with can.Bus(interface="virtual", channel=channel) as bus, Robot(bus):  # released
        assert list(lock_dir.glob("*.lock"))
    assert not list(lock_dir.glob("*.lock"))  # no stale file


def test_robot_in_another_process_is_refused_and_its_exit_frees_the_node(
    channel: str, lock_dir: Any
) -> None:
    import subprocess
    import sys

    from ddrive import NodeBusy

    code = (
        "import can, ddrive, sys\n"
        f"bus = can.Bus(interface='virtual', channel={channel!r})\n"
        "robot = ddrive.Robot(bus)\n"
        "print('locked', flush=True)\n"
        "sys.stdin.read()\n"
    )
    other = subprocess.Popen(
        [sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        assert other.stdout is not None and other.stdout.readline().strip() == "locked"
        with can.Bus(interface="virtual", channel=channel) as bus:
            with pytest.raises(NodeBusy, match=f"pid {other.pid}"):
                Robot(bus)
            other.kill()  # however it ends, the kernel frees its lock
            other.wait()
            with Robot(bus):
                pass
    finally:
        if other.poll() is None:
            other.kill()
            other.wait()
        for f in (other.stdin, other.stdout):
            if f:
                f.close()


def test_take_over_stops_the_first_robot_with_a_clear_reason(
    channel: str, fake: FakeRobot, lock_dir: Any
) -> None:
    from ddrive import NodeBusy

    fake.state = ACTIVE
    with can.Bus(interface="virtual", channel=channel) as one, can.Bus(
        interface="virtual", channel=channel
    ) as two:
        first = Robot(one, response_timeout=PATIENCE)
        first.set_velocity(0.1, 0.0)
        with Robot(two, take_over=True, disable_on_close=False) as second:
            with pytest.raises(NodeBusy, match="taken over"):
                first.wait_heartbeat()
            with pytest.raises(NodeBusy, match="taken over"):
                first.set_velocity(0.2, 0.0)
            stops = len(fake.frames(CMD_VELOCITY))
            first.close()  # the node is the second's now: no stop, no DISABLE from here
            second.wait_heartbeat()
            assert len(fake.frames(CMD_VELOCITY)) == stops
            assert fake.state == ACTIVE


def test_close_disables_a_robot_this_robot_enabled(bus: can.BusABC, fake: FakeRobot) -> None:
    with Robot(bus, response_timeout=PATIENCE) as robot:
        robot.enable()
    fake.wait_frames(SET_STATE, lambda f: len(f) == 2)
    robot_state = fake.state
    assert robot_state == IDLE


# ---------------------------------------------------------------- goal handles
def test_start_goto_returns_a_handle_that_reaches_the_goal(robot: Robot, fake: FakeRobot) -> None:
    robot.enable()
    handle = robot.start_goto(0.2, 0.0, timeout=PATIENCE)
    assert handle.status in ("PENDING", "ACTIVE")
    result = handle.result(PATIENCE)
    assert handle.done and handle.status == "REACHED"
    assert result.odom_error[0] < 0.01


def test_cancel_from_another_thread_stops_the_robot(robot: Robot, fake: FakeRobot) -> None:
    import threading

    from ddrive import GoalCancelled

    robot.enable()
    handle = robot.start_goto(5.0, 0.0, timeout=PATIENCE)
    robot.wait_for(lambda r: handle.status == "ACTIVE", PATIENCE, "the goal to start")
    threading.Thread(target=handle.cancel).start()
    with pytest.raises(GoalCancelled):
        handle.result(PATIENCE)
    assert handle.status == "CANCELLED"
    frames = velocity_frames(fake)  # it ends with a stop
    assert frames[-1][1:] == (0.0, 0.0)


def test_goal_timeout_is_its_own_exception(robot: Robot, fake: FakeRobot) -> None:
    from ddrive import GoalTimeout

    robot.enable()
    with pytest.raises(GoalTimeout, match="not reached within"):
        robot.goto(5.0, 0.0, timeout=0.2)
    handle = robot.start_goto(5.0, 0.0, timeout=PATIENCE)
    assert handle.wait(0.05) is False  # still on its way: False, no exception
    handle.cancel()
    handle.wait(PATIENCE)


# ---------------------------------------------------------------- truth frame (28.13, 23.20)
def test_truth_error_goes_through_the_odometry_frame_after_set_pose(
    channel: str, bus: can.BusABC
) -> None:
    """After SET_POSE the odometry frame no longer coincides with the truth frame: the
    goal reached within millimetres is compared with SIM_TRUTH through the frame."""
    fake = FakeRobot(channel, truth=True, truth_offset=(0.3, -0.2, 0.4))
    fake.truth_world = True
    with fake, Robot(bus, response_timeout=PATIENCE) as robot:
        robot.wait_for(lambda r: r.world_from_odom is not None, PATIENCE, "the frame")
        assert robot.world_from_odom == pytest.approx((0.3, -0.2, 0.4), abs=2e-4)
        robot.enable()
        robot.set_pose(1.0, 2.0, math.pi / 2)
        assert robot.world_from_odom is None  # until the next pair
        robot.wait_for(lambda r: r.world_from_odom is not None, PATIENCE, "the frame again")
        res = robot.goto(1.0, 2.2, math.pi / 2, timeout=PATIENCE)
    assert res.odom_error[0] < 0.005
    truth = res.truth_error
    assert truth is not None and truth[0] < 0.005 and abs(truth[1] or 0) < 0.005
    assert res.goal_in_world is not None
    # the goal itself lies ~2 m from where the truth frame puts it
    assert math.hypot(res.goal_in_world[0] - 1.0, res.goal_in_world[1] - 2.2) > 1.0


def test_history_gives_recent_telemetry_as_arrays_on_the_robot_s_clock(robot: Robot) -> None:
    """Issue 28 (one time base): samples stamped on the Robot's clock, recent ones as
    numpy arrays, so a rate needs no logger."""
    import numpy as np

    first = robot.wait_heartbeat().timestamp
    robot.wait_for(
        lambda r: r.heartbeat is not None and r.heartbeat.timestamp - first >= 0.5, PATIENCE
    )
    h = robot.history(0.4)
    pose_t = h["pose"]["timestamp"]
    assert isinstance(pose_t, np.ndarray) and pose_t.dtype == float
    assert np.all(np.diff(pose_t) >= 0) and pose_t[-1] - pose_t[0] <= 0.4
    assert len(h["pose"]["x"]) == len(pose_t) >= 2
    assert h["heartbeat"]["state"][-1] == "IDLE"
    assert pose_t[-1] <= robot.clock.now()
    with pytest.raises(OutOfRange):
        robot.history(math.nan)


# ---------------------------------------------------------------- files, discovery
def test_configure_from_file_writes_the_robot_file_and_saves(robot: Robot, fake: FakeRobot) -> None:
    """Issue 28.15 / configuration from a file: robot_file.load and configure_from_file."""
    from ddrive import robot_file

    wanted = robot_file.load(ROOT / "robots" / "small.ini")
    robot.configure_from_file(ROOT / "robots" / "small.ini")
    assert fake.saved is not None
    for name, value in wanted.items():
        assert fake.params[fake.index[name]] == round(value / fake.scale(name)), name


def test_robot_file_load_of_a_missing_file_or_a_directory_names_it(tmp_path: Any) -> None:
    from ddrive import RobotFileError, robot_file

    with pytest.raises(RobotFileError, match="does not exist"):
        robot_file.load(tmp_path / "none.ini")
    with pytest.raises(RobotFileError, match="is a directory"):
        robot_file.load(tmp_path)


def test_scan_lists_the_nodes_answering_with_state_and_firmware(
    channel: str, bus: can.BusABC
) -> None:
    import ddrive

    one, five = FakeRobot(channel, node=1), FakeRobot(channel, node=5)
    five.state = ACTIVE
    with one, five:
        nodes = ddrive.scan(bus, timeout=0.3)
    assert [(n.node, n.state) for n in nodes] == [(1, "IDLE"), (5, "ACTIVE")]
    version = PARAMS[[p.name for p in PARAMS].index("firmware_version")]
    assert all(n.firmware_version == version.default * version.scale for n in nodes)


# ---------------------------------------------------------------- asyncio
def test_async_robot_drives_a_goal_and_streams_telemetry(bus: can.BusABC, fake: FakeRobot) -> None:
    import asyncio

    import ddrive

    async def main() -> tuple[str, list[str], float]:
        async with ddrive.AsyncRobot(bus, response_timeout=PATIENCE) as robot:
            names: list[str] = []
            hb = await robot.enable()
            async for name, _value in robot.telemetry():
                names.append(name)
                if len(names) >= 10:
                    break
            result = await robot.goto(0.2, 0.0, timeout=PATIENCE)
            return hb.state, names, result.odom_error[0]

    state, names, error = asyncio.run(main())
    assert state == "ACTIVE" and "ODOM_POSE" in names and error < 0.01
    assert fake.state == IDLE  # closed: disabled (disable_on_close)
