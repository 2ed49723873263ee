"""drivers/safe_stop.py step by step, through the real SDK against the emulator (issue 17's mutants).

Addresses from the MX-28(2.0) e-manual control table: Torque Enable 64, Bus Watchdog 98, Goal PWM 100."""

from __future__ import annotations

from drivers.control_table import MX28_P1, MX28_P2
from drivers.safe_stop import stop_servo
from drivers.servo import DriverSettings
from tests.drivers.conftest import Rig, RigFactory


def _armed(rig: RigFactory) -> Rig:
    r = rig(settings=DriverSettings(watchdog_s=0.1))
    r.servo.configure()
    r.servo.enable()
    r.cycles(5, tau=0.5)
    assert r.emu.servo(1).register("Goal PWM") != 0
    return r


def test_a_stop_in_the_middle_of_a_transaction_clears_the_sdk_busy_flag(rig: RigFactory) -> None:
    """Issue 17 survivor: a stop that comes while the SDK's port is marked busy (a signal in the middle
    of txRxPacket) must still land; the SDK refuses every packet with COMM_PORT_BUSY otherwise."""
    r = _armed(rig)
    r.port.is_using = True
    report = r.servo.safe_stop()
    assert report.confirmed and report.failures == ()
    emu = r.emu.servo(1)
    assert emu.register("Torque Enable") == 0 and emu.register("Goal PWM") == 0


def test_the_stop_writes_goal_pwm_zero_and_torque_off_in_three_writes_and_two_reads(rig: RigFactory) -> None:
    """Armed watchdog, no trip: Goal PWM := 0, Torque Enable := 0, read back Torque Enable, Bus Watchdog
    := 0, read back Goal PWM (already 0: no second write)."""
    r = _armed(rig)
    r.emu.counters.reset()
    failures: list[str] = []
    assert stop_servo(r.bus, MX28_P2, 1, True, failures, r.clock) is True
    assert failures == []
    assert dict(r.emu.counters.received) == {"WRITE": 3, "READ": 2}
    emu = r.emu.servo(1)
    assert [emu.register(n) for n in ("Goal PWM", "Torque Enable", "Bus Watchdog")] == [0, 0, 0]


def test_without_an_armed_watchdog_the_watchdog_is_not_touched(rig: RigFactory) -> None:
    r = _armed(rig)
    r.emu.counters.reset()
    failures: list[str] = []
    assert stop_servo(r.bus, MX28_P2, 1, False, failures, r.clock) is True
    assert dict(r.emu.counters.received) == {"WRITE": 2, "READ": 1}
    emu = r.emu.servo(1)
    assert emu.register("Goal PWM") == 0 and emu.register("Bus Watchdog") == 5  # 100 ms / 20 ms, untouched


def test_protocol_1_has_no_goal_pwm_or_watchdog_to_write(rig: RigFactory) -> None:
    r = rig(protocol=1, torque_servo=False)
    failures: list[str] = []
    assert stop_servo(r.bus, MX28_P1, 1, True, failures, r.clock) is True
    assert failures == []
    assert dict(r.emu.counters.received) == {"WRITE": 1, "READ": 1}  # Torque Enable and its read-back


def test_a_lost_read_back_is_named_and_the_next_attempt_confirms(rig: RigFactory) -> None:
    r = _armed(rig)
    r.emu.faults.drop_instructions(3, instruction="READ", address=64)  # and its 2 retries
    failures: list[str] = []
    assert stop_servo(r.bus, MX28_P2, 1, True, failures, r.clock) is True
    assert len(failures) == 1 and failures[0].startswith("servo ID 1: reading back torque_enable failed:")


def test_a_lost_goal_pwm_read_back_after_the_watchdog_is_cleared_is_named(rig: RigFactory) -> None:
    r = _armed(rig)
    r.emu.faults.drop_instructions(3, instruction="READ", address=100)  # and its 2 retries
    failures: list[str] = []
    assert stop_servo(r.bus, MX28_P2, 1, True, failures, r.clock) is True  # torque off was confirmed before
    assert len(failures) == 1 and failures[0].startswith("servo ID 1: reading back goal_pwm failed:")
    assert r.emu.servo(1).register("Goal PWM") == 0  # None != 0: written again


def test_a_port_that_fails_ends_the_stop_at_once_in_one_line(rig: RigFactory) -> None:
    """Issue 25 item 7: an unplugged adapter. One line (not the same I/O error for each write of each try),
    saying the adapter is gone and that the armed Bus Watchdog stops the motor; no tries while nothing can
    reach the servo."""
    r = _armed(rig)
    r.emu.faults.close_port()
    failures: list[str] = []
    t0 = r.clock.now()
    assert stop_servo(r.bus, MX28_P2, 1, True, failures, r.clock) is False
    (line,) = failures
    assert line.startswith("servo ID 1: the adapter is gone (port emu://bus0: writing failed")
    assert line.endswith("its Bus Watchdog stops the motor once the host is silent")
    assert r.clock.now() == t0
    failures.clear()
    assert stop_servo(r.bus, MX28_P2, 1, False, failures, r.clock) is False
    assert failures[0].endswith("no Bus Watchdog is armed: switch the servo's power off")


def test_a_host_that_loses_replies_for_0_2_s_still_confirms(rig: RigFactory) -> None:
    """Issue 25 item 12: the servo hears the stop but its replies are lost for the first 0.2 s (as when the
    host is descheduled on a loaded laptop): the servo did stop, and the stop says so. A budget of 3 tries
    (the old rule: 9 reads, with the driver's 2 retries each) would have called it NOT confirmed."""
    r = _armed(rig)
    r.emu.faults.muted.add(1)  # hears and executes, never answers
    t0 = r.clock.now()

    class Host:  # the rig's clock; the replies come back from 0.2 s on
        def now(self) -> float:
            return r.clock.now()

        def sleep_until(self, t: float) -> None:
            r.clock.sleep_until(t)
            if r.clock.now() - t0 >= 0.2:
                r.emu.faults.muted.discard(1)

    failures: list[str] = []
    assert stop_servo(r.bus, MX28_P2, 1, True, failures, Host()) is True
    assert 0.2 <= r.clock.now() - t0 < 0.5
    (line,) = failures  # one line with its count, not one per try
    assert line.startswith("servo ID 1: reading back torque_enable failed:") and line.endswith(" tries)")
    emu = r.emu.servo(1)
    assert emu.register("Torque Enable") == 0 and emu.register("Bus Watchdog") == 0


def test_unconfirmed_means_no_read_back_of_0_within_the_confirmation_time(rig: RigFactory) -> None:
    """Every Torque Enable 0 write lost: the stop keeps trying for 0.5 s of the injected clock (not a
    count), then reports NOT confirmed, says so in time, and leaves the watchdog armed."""
    r = _armed(rig)
    r.emu.faults.drop_instructions(10**6, instruction="WRITE", address=64)
    failures: list[str] = []
    t0 = r.clock.now()
    assert stop_servo(r.bus, MX28_P2, 1, True, failures, r.clock, confirm_s=0.5) is False
    elapsed = r.clock.now() - t0
    assert 0.5 - 1e-9 <= elapsed < 0.5 + 0.02  # not before the budget, nor long after it
    assert failures[0].startswith("servo ID 1: torque_enable read back 1, not 0 (")
    assert failures[-1].startswith(
        "servo ID 1: torque off NOT confirmed: the servo did not read back Torque Enable 0 within 0.50 s"
    )
    assert failures[-1].endswith("its Bus Watchdog is left armed: it stops the motor once the host is silent")
    assert r.emu.servo(1).true_state().torque_enable
    assert r.emu.servo(1).register("Bus Watchdog") == 5
    # a longer budget is longer in time
    t1 = r.clock.now()
    assert stop_servo(r.bus, MX28_P2, 1, True, [], r.clock, confirm_s=1.0) is False
    assert 1.0 - 1e-9 <= r.clock.now() - t1 < 1.02


def test_a_clock_that_never_moves_still_ends_the_stop(rig: RigFactory) -> None:
    """A frozen clock (now() only, never advancing): the stop still ends, after a bounded number of tries."""
    r = _armed(rig)
    r.emu.faults.drop_instructions(10**6, instruction="WRITE", address=64)

    class Frozen:
        def now(self) -> float:
            return 0.0

        def sleep_until(self, t: float) -> None:
            pass

    r.emu.counters.reset()
    assert stop_servo(r.bus, MX28_P2, 1, True, [], Frozen(), confirm_s=0.05) is False
    tries = round(0.05 / 0.01) + 1  # one at t = 0, then one per 10 ms of the budget
    assert r.emu.counters.received["WRITE"] == tries  # Goal PWM 0, per try
    assert r.emu.counters.dropped == tries  # Torque Enable 0, per try
