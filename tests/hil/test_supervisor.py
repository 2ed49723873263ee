"""The supervisor's decisions, one by one: each limit at, just inside and just beyond its bound, the exit
reason and the text the user reads, the missed-read count, the fault table and the safe stop.

The supervisor is plain logic over real inputs (Command, JointStates, LimitsConfig); where it needs a
joint group it gets the real TorqueServo, through dynamixel_sdk, on the in-process emulator in virtual
time. Two thin wrappers inject what the emulator cannot produce: a port whose close fails (an adapter
unplugged during the stop) and signals that arrive while the stop runs.
"""

from __future__ import annotations

import math
import signal
from dataclasses import dataclass, field

import numpy as np
import pytest

from drivers.dynamixel import Bus
from drivers.errors import PortError
from drivers.servo import DriverSettings, TorqueServo
from drivers.state import JointStates, StopReport
from hil.clock import VirtualClock
from hil.config.app import LimitsConfig
from hil.controllers.base import Command, Plan
from hil.runtime.outcome import ExitReason, StopRun
from hil.runtime.supervisor import Outcome, Supervisor
from hil.telemetry.schema import Phase
from sim_backend import EmulatedPortHandler, EmulatorConfig, build_bus

PERIOD = 1e-3
LIMITS = LimitsConfig(
    angle_window=(-1.0, 4.0),
    speed_max=5.0,
    max_run_s=10.0,
    torque_clamp_trip_s=0.0025,  # trips on the 3rd clamped 1 ms cycle: 3 ms > 2.5 ms
    max_missed_reads=3,
    tracking_error_max=0.5,
)


def command(
    tau: list[float],
    q: list[float] | None = None,
    dq: list[float] | None = None,
    tracking: list[float] | None = None,
    done: bool = False,
) -> Command:
    m = len(tau)
    return Command(
        tau=np.array(tau, dtype=float),
        q=np.array(q if q is not None else [0.5] * m, dtype=float),
        dq=np.array(dq if dq is not None else [0.0] * m, dtype=float),
        phase=Phase.MOVE,
        done=done,
        tracking=None if tracking is None else np.array(tracking, dtype=float),
    )


def armed(m: int = 1, limits: LimitsConfig = LIMITS, **kw: object) -> Supervisor:
    sup = Supervisor(limits, PERIOD, m, **kw)  # type: ignore[arg-type]
    sup.armed = True
    return sup


# ---------------------------------------------------------------- the run's clock: t_arm, --duration


def test_before_arming_there_is_no_arm_time_and_no_duration_end() -> None:
    sup = Supervisor(LIMITS, PERIOD, 1, duration=1.0)
    assert sup.armed is False and math.isnan(sup.t_arm) and sup.missed_reads == 0
    assert sup.check(100.0, command([0.0])).stop is None  # unarmed: run time is undefined, no end
    assert math.isnan(sup.t_arm)


def test_the_duration_counts_from_the_first_armed_cycle_and_ends_at_it() -> None:
    sup = armed(duration=1.0)
    assert sup.check(5.0, command([0.0])).stop is None
    assert sup.t_arm == 5.0
    assert sup.check(5.999, command([0.0])).stop is None
    assert sup.t_arm == 5.0  # set once, not moved by later cycles
    verdict = sup.check(6.0, command([0.0]))
    assert verdict.stop == (ExitReason.DURATION, "--duration 1 s reached")
    assert verdict.clamped.tolist() == [False]
    assert armed(duration=0.25).check(0.0, command([0.0])).stop is None


def test_the_duration_is_printed_as_given() -> None:
    sup = armed(duration=0.125)
    sup.check(2.0, command([0.0]))
    assert sup.check(2.125, command([0.0])).stop == (ExitReason.DURATION, "--duration 0.125 s reached")


def test_the_max_run_time_counts_from_arming() -> None:
    sup = armed()
    sup.check(5.0, command([0.0]))
    assert sup.check(15.0, command([0.0])).stop is None  # 10 s run: at the bound, inclusive
    verdict = sup.check(16.5, command([0.0]))
    assert verdict.stop == (ExitReason.LIMIT, "max run time limit: 11.5 s beyond 10 s")


# ---------------------------------------------------------------- the end of the plan, a broken demand


def test_a_finished_plan_completes_even_when_the_duration_is_reached_on_the_same_cycle() -> None:
    sup = armed(duration=1.0)
    sup.set_clamp(np.array([0.5]))
    sup.check(0.0, command([0.0]))
    verdict = sup.check(1.0, command([2.0], q=[9.0], done=True))
    assert verdict.stop == (ExitReason.COMPLETED, "move and hold completed")
    assert verdict.clamped.dtype == bool and verdict.clamped.tolist() == [False]


def test_a_non_finite_demand_is_a_control_error_that_names_it() -> None:
    sup = armed(m=2)
    verdict = sup.check(0.0, command([1.0, math.inf], q=[9.0, 9.0]))  # before the limits: the law broke
    assert verdict.stop == (ExitReason.CONTROL_ERROR, "non-finite torque demand [1.0, inf]")
    assert verdict.clamped.tolist() == [False, False]
    assert armed().check(0.0, command([math.nan])).stop == (
        ExitReason.CONTROL_ERROR,
        "non-finite torque demand [nan]",
    )


# ---------------------------------------------------------------- the clamp and its trip


def test_without_a_clamp_any_finite_demand_passes_unchanged() -> None:
    verdict = armed(m=2).check(0.0, command([100.0, -100.0]))
    assert verdict.stop is None
    assert verdict.tau.tolist() == [100.0, -100.0] and verdict.clamped.tolist() == [False, False]


def test_the_clamp_is_per_joint_symmetric_and_a_demand_at_it_is_not_clamped() -> None:
    sup = armed(m=2)
    sup.set_clamp(np.array([1.0, 2.0]))
    v = sup.check(0.0, command([1.5, -2.0]))
    assert v.tau.tolist() == [1.0, -2.0] and v.clamped.tolist() == [True, False]
    v = sup.check(0.001, command([-1.25, 2.5]))
    assert v.tau.tolist() == [-1.0, 2.0] and v.clamped.tolist() == [True, True]
    v = sup.check(0.002, command([1.0, -1.5]))
    assert v.tau.tolist() == [1.0, -1.5] and v.clamped.tolist() == [False, False]


def test_a_clamp_held_beyond_the_trip_time_is_a_limit_with_the_clamped_torque() -> None:
    sup = armed()
    sup.set_clamp(np.array([1.0]))
    verdicts = [sup.check(k * PERIOD, command([3.0])) for k in range(3)]
    assert [v.stop for v in verdicts[:2]] == [None, None]  # 1 ms, 2 ms: tolerated
    stop = verdicts[2].stop
    assert stop is not None and stop[0] is ExitReason.LIMIT
    assert stop[1] == "torque clamp duration limit: 0.003 s beyond 0.0025 s"
    assert verdicts[2].tau.tolist() == [1.0] and verdicts[2].clamped.tolist() == [True]


def test_an_unsaturated_write_never_counts_toward_the_clamp_trip() -> None:
    sup = armed()
    sup.written(np.array([False]))
    assert [sup.check(k * PERIOD, command([0.1])).stop for k in range(10)] == [None] * 10


def test_pwm_saturation_of_the_last_write_counts_toward_the_clamp_trip() -> None:
    """The torque is inside the clamp but the driver clipped the duty (back-EMF at speed): that counts as
    clamped for the trip, not for the torque written."""
    sup = armed()
    sup.set_clamp(np.array([1.0]))
    out = []
    for k in range(3):
        out.append(sup.check(k * PERIOD, command([0.5])))
        sup.written(np.array([True]))
    assert [v.stop for v in out] == [None, None, None]  # the first cycle follows no saturated write
    v = sup.check(3 * PERIOD, command([0.5]))
    assert v.stop == (ExitReason.LIMIT, "torque clamp duration limit: 0.003 s beyond 0.0025 s")
    assert v.tau.tolist() == [0.5] and v.clamped.tolist() == [False]


def test_an_unsaturated_write_resets_the_clamp_count() -> None:
    sup = armed()
    stops = []
    for k, sat in enumerate([True, True, False, True, True, False]):
        sup.written(np.array([sat]))
        stops.append(sup.check(k * PERIOD, command([0.5])).stop)
    assert stops == [None] * 6


def test_saturation_trips_only_the_joint_that_saturated() -> None:
    sup = armed(m=2)
    for k in range(2):
        sup.written(np.array([False, True]))
        assert sup.check(k * PERIOD, command([0.5, 0.5])).stop is None
    sup.written(np.array([False, True]))
    assert sup.check(2 * PERIOD, command([0.5, 0.5])).stop == (
        ExitReason.LIMIT,
        "joint 2: torque clamp duration limit: 0.003 s beyond 0.0025 s",
    )


# ---------------------------------------------------------------- angle, speed, tracking error


def test_the_angle_window_is_inclusive_and_a_violation_names_value_and_bound() -> None:
    sup = armed()
    assert sup.check(0.0, command([0.0], q=[4.0])).stop is None
    assert sup.check(0.001, command([0.0], q=[-1.0])).stop is None
    assert sup.check(0.002, command([0.0], q=[4.25])).stop == (
        ExitReason.LIMIT,
        "angle limit: 4.25 rad beyond 4 rad",
    )
    assert armed().check(0.0, command([0.0], q=[-1.5])).stop == (
        ExitReason.LIMIT,
        "angle limit: -1.5 rad beyond -1 rad",
    )


def test_the_speed_limit_is_on_the_magnitude_and_inclusive() -> None:
    sup = armed()
    assert sup.check(0.0, command([0.0], dq=[-5.0])).stop is None
    assert sup.check(0.001, command([0.0], dq=[5.0])).stop is None
    assert sup.check(0.002, command([0.0], dq=[-5.5])).stop == (
        ExitReason.LIMIT,
        "speed limit: 5.5 rad/s beyond 5 rad/s",
    )


def test_the_tracking_error_limit_is_on_the_magnitude_and_inclusive() -> None:
    sup = armed()
    assert sup.check(0.0, command([0.0], tracking=[0.5])).stop is None
    assert sup.check(0.001, command([0.0], tracking=[-0.5])).stop is None
    verdict = sup.check(0.002, command([0.0], tracking=[-0.625]))
    assert verdict.stop == (ExitReason.LIMIT, "tracking error limit: 0.625 rad beyond 0.5 rad")


def test_without_a_reference_there_is_no_tracking_limit() -> None:
    assert armed().check(0.0, command([0.0], tracking=None)).stop is None


def test_the_angle_is_reported_before_the_tracking_error() -> None:
    verdict = armed().check(0.0, command([0.0], q=[5.0], tracking=[2.0]))
    assert verdict.stop == (ExitReason.LIMIT, "angle limit: 5 rad beyond 4 rad")


def test_each_joint_is_checked_against_its_own_limits_and_named() -> None:
    wide = LIMITS
    narrow = LimitsConfig(angle_window=(0.0, 1.0), speed_max=2.0, tracking_error_max=0.125)
    sup = armed(m=2, joint_limits=(wide, narrow))
    assert sup.check(0.0, command([0.0, 0.0], q=[3.0, 0.5], dq=[4.0, 1.5], tracking=[0.4, 0.1])).stop is None
    assert sup.check(0.001, command([0.0, 0.0], q=[3.0, 1.5])).stop == (
        ExitReason.LIMIT,
        "joint 2: angle limit: 1.5 rad beyond 1 rad",
    )
    sup = armed(m=2, joint_limits=(wide, narrow))
    assert sup.check(0.0, command([0.0, 0.0], dq=[0.0, 3.0])).stop == (
        ExitReason.LIMIT,
        "joint 2: speed limit: 3 rad/s beyond 2 rad/s",
    )
    sup = armed(m=2, joint_limits=(wide, narrow))
    assert sup.check(0.0, command([0.0, 0.0], tracking=[0.4, 0.25])).stop == (
        ExitReason.LIMIT,
        "joint 2: tracking error limit: 0.25 rad beyond 0.125 rad",
    )


def test_without_joint_limits_every_joint_has_the_run_limits_and_the_first_violation_is_named() -> None:
    sup = armed(m=2)
    inside = command([0.0, 0.0], q=[3.5, 3.5], dq=[4.5, -4.5], tracking=[0.5, -0.5])
    assert sup.check(0.0, inside).stop is None
    assert sup.check(0.001, command([0.0, 0.0], q=[4.5, 0.0], dq=[0.0, 6.0])).stop == (
        ExitReason.LIMIT,
        "joint 1: angle limit: 4.5 rad beyond 4 rad",
    )
    assert armed(m=2).check(0.0, command([0.0, 0.0], tracking=[0.0, 0.75])).stop == (
        ExitReason.LIMIT,
        "joint 2: tracking error limit: 0.75 rad beyond 0.5 rad",
    )


# ---------------------------------------------------------------- the plan


def test_a_feasible_plan_is_approved_and_its_notes_are_logged_in_order() -> None:
    events: list[tuple[str, str]] = []
    sup = Supervisor(LIMITS, PERIOD, 1, event=lambda text, level: events.append((text, level)))
    sup.approve(Plan(notes=("first", "second")))
    assert events == [("first", "info"), ("second", "info")]


def test_an_infeasible_plan_stops_the_run_with_every_problem_and_the_remedy() -> None:
    events: list[tuple[str, str]] = []
    sup = Supervisor(LIMITS, PERIOD, 1, event=lambda text, level: events.append((text, level)))
    with pytest.raises(StopRun) as info:
        sup.approve(Plan(problems=("move 1 too fast", "move 2 too fast"), notes=("n",)))
    assert info.value.reason is ExitReason.INFEASIBLE
    assert info.value.detail == "move 1 too fast; move 2 too fast; raise tau_s or pass --force"
    assert events == [("n", "info")]


def test_force_runs_an_infeasible_plan_with_a_warning() -> None:
    events: list[tuple[str, str]] = []
    sup = Supervisor(LIMITS, PERIOD, 1, force=True, event=lambda text, level: events.append((text, level)))
    sup.approve(Plan(problems=("a", "b")))
    assert events == [("infeasible plan run anyway (--force): a; b", "warn")]


def test_without_an_event_sink_the_plan_is_still_judged() -> None:
    Supervisor(LIMITS, PERIOD, 1, force=True).approve(Plan(problems=("a",), notes=("n",)))
    with pytest.raises(StopRun):
        Supervisor(LIMITS, PERIOD, 1).approve(Plan(problems=("a",)))


# ---------------------------------------------------------------- reads: the real servo on the emulator


@dataclass
class Rig:
    clock: VirtualClock
    emu: object  # sim_backend.transport.EmulatedBus
    port: EmulatedPortHandler
    servo: TorqueServo


def rig(ids: tuple[int, ...] = (1,), tolerance: int = 5) -> Rig:
    """An armed TorqueServo on the in-process emulator (lock step, virtual time), a few cycles in. The bus
    owns its port, as it does when opened from a device path (so closing the group closes the port)."""
    clock = VirtualClock()
    emu = build_bus(EmulatorConfig(ids=ids, baud=1_000_000), clock, wire_timing=False)
    port = EmulatedPortHandler(emu)
    opened = Bus.open(port, 1_000_000, 2)
    bus = Bus(port, 2, 1_000_000, opened.latency_ms, opened.margin_ms, owns_port=True)
    servo = TorqueServo(bus, list(ids), clock, DriverSettings(failure_tolerance=tolerance))
    servo.configure()
    servo.enable()
    for _ in range(3):
        clock.advance(PERIOD)
        servo.read()
        servo.write(np.full(len(ids), 0.2))
    return Rig(clock, emu, port, servo)


def admit(sup: Supervisor, r: Rig) -> JointStates | None:
    r.clock.advance(PERIOD)
    return sup.admit(r.servo)


def test_a_good_read_is_passed_on() -> None:
    r = rig(ids=(1, 2))
    states = admit(armed(m=2), r)
    assert states is not None and states.valid and states.m == 2
    truth = [r.emu.servo(i).true_state().theta for i in (1, 2)]  # type: ignore[attr-defined]
    np.testing.assert_allclose(states.theta, truth, atol=2 * math.pi / 4096)


def test_missed_reads_in_a_row_up_to_the_limit_end_the_run_as_comm_lost() -> None:
    r = rig()
    sup = armed()
    r.emu.faults.drop_next(3)  # type: ignore[attr-defined]
    assert admit(sup, r) is None and admit(sup, r) is None  # stale states (driver tolerance 5): counted
    assert sup.missed_reads == 2
    with pytest.raises(StopRun) as info:
        admit(sup, r)
    assert info.value.reason is ExitReason.COMM_LOST
    assert info.value.detail == "3 consecutive reads failed; last: stale or non-finite state"
    assert sup.missed_reads == 3


def test_a_good_read_resets_the_run_of_missed_reads_but_not_their_count() -> None:
    r = rig()
    sup = armed()
    for _ in range(3):
        r.emu.faults.drop_next(2)  # type: ignore[attr-defined]
        assert admit(sup, r) is None and admit(sup, r) is None
        assert admit(sup, r) is not None
    assert sup.missed_reads == 6


def test_a_failed_read_beyond_the_drivers_tolerance_is_a_missed_read_with_its_reason() -> None:
    r = rig(tolerance=0)
    sup = armed(limits=LimitsConfig(max_missed_reads=1))
    r.emu.faults.drop_next(1)  # type: ignore[attr-defined]
    with pytest.raises(StopRun) as info:
        admit(sup, r)
    assert info.value.reason is ExitReason.COMM_LOST
    assert info.value.detail.startswith("1 consecutive reads failed; last: no reply from servo ID 1 to READ")
    sup = armed(limits=LimitsConfig(max_missed_reads=2))
    r.emu.faults.drop_next(1)  # type: ignore[attr-defined]
    assert admit(sup, r) is None and sup.missed_reads == 1


def test_an_unplugged_adapter_ends_the_run_at_once() -> None:
    r = rig()
    sup = armed()
    r.emu.faults.close_port()  # type: ignore[attr-defined]
    with pytest.raises(StopRun) as info:
        admit(sup, r)
    assert info.value.reason is ExitReason.COMM_LOST
    assert info.value.detail.startswith("port emu://bus0: ")  # the driver's PortError, not a missed read
    assert sup.missed_reads == 0


def test_a_hardware_alarm_while_armed_is_a_hardware_error() -> None:
    r = rig()
    r.emu.faults.raise_hardware_error(1, 0x20)  # type: ignore[attr-defined]
    with pytest.raises(StopRun) as info:
        admit(armed(), r)
    assert info.value.reason is ExitReason.HARDWARE_ERROR
    assert "servo ID 1 hardware error: overload" in info.value.detail


def test_a_watchdog_trip_while_armed_is_a_watchdog_end() -> None:
    r = rig()
    r.clock.advance(0.25)  # the host stalled 250 ms with torque on (Bus Watchdog 100 ms)
    with pytest.raises(StopRun) as info:
        admit(armed(), r)
    assert info.value.reason is ExitReason.WATCHDOG
    assert "bus watchdog tripped" in info.value.detail


@dataclass
class ReportingGroup:
    """A joint group whose state carries Hardware Error Status bits (the JointGroup contract allows it;
    the TorqueServo raises HardwareError instead)."""

    ids: tuple[int, ...]
    states: JointStates
    reads: int = 0

    def read(self) -> JointStates:
        self.reads += 1
        return self.states


def _states(bits: list[int]) -> JointStates:
    m = len(bits)
    ones = np.ones(m)
    return JointStates(0.0, ones, 0 * ones, 0 * ones, 0 * ones, 12 * ones, 30 * ones, np.array(bits))


@pytest.mark.parametrize(
    ("bits", "text"),
    [
        ([0, 0x24], "servo ID 7 reports Hardware Error Status 0x24"),
        ([0x05, 0x20], "servo ID 3 reports Hardware Error Status 0x05"),  # the first servo, two digits
    ],
)
def test_hardware_error_bits_in_the_state_name_the_servo(bits: list[int], text: str) -> None:
    with pytest.raises(StopRun) as info:
        armed(m=2).admit(ReportingGroup((3, 7), _states(bits)))  # type: ignore[arg-type]
    assert (info.value.reason, info.value.detail) == (ExitReason.HARDWARE_ERROR, text)


def test_a_clean_state_is_admitted_and_resets_the_missed_run() -> None:
    group = ReportingGroup((3, 7), _states([0, 0]))
    sup = armed(m=2, limits=LimitsConfig(max_missed_reads=2))
    nan_angle = JointStates(0.0, np.array([1.0, math.nan]), *[np.zeros(2)] * 5, np.zeros(2, dtype=int))
    stale = ReportingGroup((3, 7), nan_angle)  # a non-finite state is a missed read, not a fault
    for _ in range(3):
        assert sup.admit(stale) is None  # type: ignore[arg-type]
        assert sup.admit(group) is group.states  # type: ignore[arg-type]
    assert sup.missed_reads == 3


def test_a_stop_request_ends_the_run_before_the_next_read() -> None:
    sup = armed()
    group = ReportingGroup((1,), _states([0]))
    with sup.signals.installed():
        signal.raise_signal(signal.SIGTERM)
        with pytest.raises(StopRun) as info:
            sup.admit(group)  # type: ignore[arg-type]
    assert (info.value.reason, info.value.detail) == (ExitReason.TERMINATED, "received SIGTERM")
    assert group.reads == 0


# ---------------------------------------------------------------- the stop


def test_the_stop_turns_torque_off_and_releases_the_port() -> None:
    r = rig()
    assert r.emu.servo(1).register("Torque Enable") == 1  # type: ignore[attr-defined]
    assert r.emu.servo(1).register("Goal PWM") != 0  # type: ignore[attr-defined]
    events: list[tuple[str, str]] = []
    sup = Supervisor(LIMITS, PERIOD, 1, event=lambda text, level: events.append((text, level)))
    outcome = sup.stop(r.servo, ExitReason.LIMIT, "speed limit: 9 rad/s beyond 8 rad/s")
    assert outcome == Outcome(ExitReason.LIMIT, "speed limit: 9 rad/s beyond 8 rad/s", StopReport(True, ()))
    assert outcome.exit_code == 1
    assert r.emu.servo(1).register("Torque Enable") == 0  # type: ignore[attr-defined]
    assert r.emu.servo(1).register("Goal PWM") == 0  # type: ignore[attr-defined]
    assert not r.port.is_open
    assert events == [] and sup.signals.stopping


def test_a_stop_before_any_servo_was_opened_reports_no_stop() -> None:
    outcome = Supervisor(LIMITS, PERIOD, 1).stop(None, ExitReason.SETUP_ERROR, "no servo on the port")
    assert outcome == Outcome(ExitReason.SETUP_ERROR, "no servo on the port", None)
    assert outcome.exit_code == 2


@dataclass
class UnpluggedOnClose:
    """The real servo, whose port then fails to close (the adapter pulled during the stop)."""

    servo: TorqueServo
    ids: tuple[int, ...] = field(init=False)

    def __post_init__(self) -> None:
        self.ids = self.servo.ids

    def safe_stop(self) -> StopReport:
        return self.servo.safe_stop()

    def close(self) -> None:
        self.servo.close()
        raise PortError("emu://bus0", "closing failed (errno 5)", "replug the adapter")


def test_a_port_that_fails_to_close_is_a_warning_and_the_stop_stands() -> None:
    r = rig()
    events: list[tuple[str, str]] = []
    sup = Supervisor(LIMITS, PERIOD, 1, event=lambda text, level: events.append((text, level)))
    outcome = sup.stop(UnpluggedOnClose(r.servo), ExitReason.COMM_LOST, "gone")  # type: ignore[arg-type]
    assert outcome == Outcome(ExitReason.COMM_LOST, "gone", StopReport(True, ()))
    assert events == [
        ("closing the port failed: port emu://bus0: closing failed (errno 5): replug the adapter", "warn")
    ]
    assert r.emu.servo(1).register("Torque Enable") == 0  # type: ignore[attr-defined]
    Supervisor(LIMITS, PERIOD, 1).stop(UnpluggedOnClose(rig().servo), ExitReason.COMM_LOST, "x")  # type: ignore[arg-type]


@dataclass
class CtrlCDuringStop:
    """The real servo; the user presses Ctrl-C twice while its safe stop runs."""

    servo: TorqueServo
    ids: tuple[int, ...] = field(init=False)

    def __post_init__(self) -> None:
        self.ids = self.servo.ids

    def safe_stop(self) -> StopReport:
        signal.raise_signal(signal.SIGINT)
        signal.raise_signal(signal.SIGINT)  # outside the stop, the second would raise KeyboardInterrupt
        return self.servo.safe_stop()

    def close(self) -> None:
        self.servo.close()


def test_signals_during_the_stop_are_deferred_and_reported() -> None:
    r = rig()
    events: list[tuple[str, str]] = []
    sup = Supervisor(LIMITS, PERIOD, 1, event=lambda text, level: events.append((text, level)))
    with sup.signals.installed():
        outcome = sup.stop(CtrlCDuringStop(r.servo), ExitReason.COMPLETED, "done")  # type: ignore[arg-type]
    assert outcome == Outcome(ExitReason.COMPLETED, "done", StopReport(True, ()))
    assert outcome.exit_code == 0
    assert events == [("deferred during the safe stop: SIGINT, SIGINT", "warn")]
    assert r.emu.servo(1).register("Torque Enable") == 0  # type: ignore[attr-defined]
