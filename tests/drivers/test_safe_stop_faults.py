"""drivers/safe_stop.py when the bus fails part-way through a stop (issue 17 survivors), through the real SDK
against the emulator. MX-28(2.0) e-manual control table: Torque Enable 64, Bus Watchdog 98, Goal PWM 100.

The stop with an armed watchdog sends, in this order: (1) WRITE Goal PWM 0, (2) WRITE Torque Enable 0,
(3) READ Torque Enable, then, once torque off is confirmed, (4) WRITE Bus Watchdog 0, (5) READ Goal PWM,
(6) WRITE Goal PWM 0 when (5) did not read 0 (drivers/safe_stop.py docstring)."""

from __future__ import annotations

from drivers.control_table import MX28_P2
from drivers.dynamixel import Bus
from drivers.safe_stop import stop_servo
from drivers.servo import DriverSettings, TorqueServo
from hil.clock import VirtualClock
from sim_backend.transport import EmulatedBus
from tests.drivers.conftest import RigFactory
from tests.drivers.wire import TapPort, tapped


def _armed_on_unplugging_port() -> tuple[EmulatedBus, TapPort, Bus, VirtualClock]:
    clock = VirtualClock()
    port = tapped(clock)
    emu = port.bus
    bus = Bus.open(port, 1_000_000, 2)
    servo = TorqueServo(bus, [1], clock, DriverSettings(watchdog_s=0.1))
    servo.configure()
    servo.enable()
    for _ in range(5):
        clock.advance(1e-3)
        servo.read_all()
        servo.command_torques((0.5,))
    assert emu.servo(1).register("Goal PWM") != 0 and emu.servo(1).register("Bus Watchdog") == 5
    return emu, port, bus, clock


def test_a_port_lost_after_torque_off_was_confirmed_ends_the_stop_without_raising() -> None:
    """The adapter vanishes between the confirmed read-back (3) and the watchdog clear (4): the stop still
    returns True (torque off is confirmed) and names each later step that failed, without raising (a raise
    here would skip the stop of the servos after this one)."""
    emu, port, bus, clock = _armed_on_unplugging_port()
    port.unplug_before(4)
    failures: list[str] = []
    assert stop_servo(bus, MX28_P2, 1, True, failures, clock) is True
    assert len(failures) == 3
    assert failures[0].startswith("servo ID 1: bus_watchdog := 0 failed: port emu://bus0: writing failed")
    # the read-back's failure is the port's, with its fix (not an error of the flush before it)
    assert failures[1].startswith("servo ID 1: reading back goal_pwm failed: port emu://bus0: writing failed")
    assert failures[1].endswith("check the adapter and cable")
    assert failures[2].startswith("servo ID 1: goal_pwm := 0 failed: port emu://bus0: writing failed")
    servo = emu.servo(1)
    # what reached the servo before the adapter went: Goal PWM 0 and torque off; the watchdog stays armed
    assert servo.register("Torque Enable") == 0 and servo.register("Goal PWM") == 0
    assert servo.register("Bus Watchdog") == 5 and servo.true_state().duty == 0.0


def test_a_port_lost_after_the_watchdog_clear_still_reports_the_goal_pwm_steps() -> None:
    """The adapter vanishes after the watchdog clear (4), before the Goal PWM read-back (5): (5) and the
    rewrite (6) it calls for both fail and are named; torque off stands."""
    emu, port, bus, clock = _armed_on_unplugging_port()
    port.unplug_before(5)
    failures: list[str] = []
    assert stop_servo(bus, MX28_P2, 1, True, failures, clock) is True
    assert [f.split(" failed:")[0] for f in failures] == [
        "servo ID 1: reading back goal_pwm",
        "servo ID 1: goal_pwm := 0",
    ]
    servo = emu.servo(1)
    assert servo.register("Bus Watchdog") == 0 and servo.register("Torque Enable") == 0


def test_a_lost_torque_off_write_is_named_with_the_value_read_back_and_retried(rig: RigFactory) -> None:
    """The Torque Enable 0 write (never acknowledged) is lost on the wire once: the read-back says 1, the
    report names attempt 1 and that value, and attempt 2 turns torque off."""
    r = rig(settings=DriverSettings(watchdog_s=0.1))
    r.servo.configure()
    r.servo.enable()
    r.cycles(5, tau=0.5)
    r.emu.faults.drop_instructions(1, instruction="WRITE", address=64)
    r.emu.counters.reset()
    failures: list[str] = []
    assert stop_servo(r.bus, MX28_P2, 1, True, failures, r.clock) is True
    assert failures == ["servo ID 1: torque_enable read back 1, not 0"]
    # attempt 1: 2 writes (one lost) + read; attempt 2: 2 writes + read; watchdog clear + Goal PWM read
    assert r.emu.counters.dropped == 1
    assert dict(r.emu.counters.received) == {"WRITE": 4, "READ": 3}
    assert r.emu.servo(1).register("Torque Enable") == 0
