"""TorqueServo on emulated current-sensing models: current mode configured, Goal Current sent, Present
Current read in the cycle's one read; the model named in the settings checked at connect."""

from __future__ import annotations

import math

import pytest

from drivers.dynamixel import Bus
from drivers.errors import ModelMismatch
from drivers.motor_model import MotorModel
from drivers.servo import DriverSettings, ServoSettings, TorqueServo
from hil.clock import VirtualClock
from sim_backend import EmulatedPortHandler, EmulatorConfig, build_bus
from sim_backend.firmware_models import firmware_model
from sim_backend.physics import InertiaLoad, PhysicsParams


def _servo(model: str, settings: list[ServoSettings], ids=(1,)):
    clock = VirtualClock()
    plant = PhysicsParams(motor=firmware_model(model).motor, load=InertiaLoad(0.05))
    emu = build_bus(
        EmulatorConfig(ids=ids, baud=1_000_000, model=model, plant=plant), clock, wire_timing=False
    )
    bus = Bus.open(EmulatedPortHandler(emu), 1_000_000, 2)
    servo = TorqueServo(bus, settings, clock=clock, settings=DriverSettings(watchdog_s=0.1))
    return clock, emu, servo


@pytest.mark.parametrize(
    ("model", "unit", "k_t"), [("XM430-W350", 2.69e-3, 4.1 / 2.3), ("XL330-M288", 1e-3, 0.52 / 1.47)]
)
def test_current_mode_sends_tau_over_k_t_and_reads_present_current(
    model: str, unit: float, k_t: float
) -> None:
    clock, emu, servo = _servo(model, [ServoSettings(id=1)])
    servo.configure()
    servo.enable()
    sv = emu.servo(1)
    assert sv.register("Operating Mode") == 0 and sv.register("Goal Current") == 0
    assert sv.register("Goal PWM") == sv.register("PWM Limit")  # Goal PWM caps the bridge outside PWM mode
    tau = 0.1
    for _ in range(20):
        clock.advance(1e-3)
        states = servo.read()
        cmd = servo.write([tau])
    goal = round(tau / k_t / unit)  # the model's default constants: k_t = stall torque / stall current
    assert sv.register("Goal Current") == goal
    assert cmd.current[0] == pytest.approx(goal * unit) and not cmd.saturated[0]
    assert math.isnan(cmd.telemetry["goal_pwm"][0])
    # Present Current came with position and velocity: the emulator's winding current, in amperes
    assert states.current[0] == pytest.approx(goal * unit, abs=2 * unit)
    assert math.isnan(states.load[0])


def test_pwm_actuation_on_a_current_model_when_asked() -> None:
    clock, emu, servo = _servo("XM430-W350", [ServoSettings(id=1, actuation="pwm")])
    servo.configure()
    servo.enable()
    assert emu.servo(1).register("Operating Mode") == 16
    clock.advance(1e-3)
    servo.read()
    cmd = servo.write([0.2])
    assert emu.servo(1).register("Goal PWM") == cmd.telemetry["goal_pwm"][0] > 0


def test_a_model_key_is_checked_against_model_number() -> None:
    _, _, servo = _servo("XM430-W350", [ServoSettings(id=1, model="XL330-M288")])
    with pytest.raises(
        ModelMismatch, match=r"servo ID 1 is a XM430-W350 \(model number 1020\).*'XL330-M288'"
    ):
        servo.configure()
    _, _, servo = _servo("XM430-W350", [ServoSettings(id=1, model="xm430-w350")])
    servo.configure()  # case and punctuation do not matter


def test_current_limit_clamps_a_large_request() -> None:
    clock, emu, servo = _servo(
        "XM430-W350", [ServoSettings(id=1, motor=MotorModel(k_t=1.78, k_e=2.49, R=5.2))]
    )
    servo.configure()
    servo.enable()
    clock.advance(1e-3)
    servo.read()
    cmd = servo.write([20.0])
    assert emu.servo(1).register("Goal Current") == 1193 and cmd.saturated[0]
    assert emu.servo(1).register("Hardware Error Status") == 0  # no Data Limit refusal: the driver clamped
