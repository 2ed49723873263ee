"""Conversions that need no bus: control table, motor model, latency timer, error messages."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from drivers import latency
from drivers.control_table import MX28_P1, MX28_P2, TABLES
from drivers.errors import (
    BenchError,
    FirmwareUnsupported,
    HardwareError,
    UnsupportedServo,
    decode_hardware_error,
)
from drivers.models import model_by_number
from drivers.motor_model import MotorModel
from hil.config.schema import from_mapping
from hil.errors import ConfigError


def test_p2_addresses_match_the_e_manual() -> None:
    expected = {
        "operating_mode": (11, 1),
        "return_delay_time": (9, 1),
        "pwm_limit": (36, 2),
        "torque_enable": (64, 1),
        "status_return_level": (68, 1),
        "hardware_error_status": (70, 1),
        "bus_watchdog": (98, 1),
        "goal_pwm": (100, 2),
        "present_pwm": (124, 2),
        "present_load": (126, 2),
        "present_velocity": (128, 4),
        "present_position": (132, 4),
        "present_input_voltage": (144, 2),
        "present_temperature": (146, 1),
    }
    for name, (address, size) in expected.items():
        reg = MX28_P2[name]
        assert (reg.address, reg.size) == (address, size), name
    assert MX28_P2.span("present_pwm", "present_position") == (124, 12)


def test_registers_do_not_overlap() -> None:
    for table in TABLES.values():
        regs = sorted(table.registers.values(), key=lambda r: r.address)
        for a, b in itertools.pairwise(regs):
            assert a.address + a.size <= b.address, (table.name, a.name, b.name)


@given(st.integers(-(2**31), 2**31 - 1))
def test_signed_32_bit_round_trip(value: int) -> None:
    reg = MX28_P2["present_position"]
    wire = reg.encode(value)
    assert 0 <= wire < 2**32  # what dynamixel_sdk returns: unsigned
    assert reg.decode(wire) == value
    assert reg.decode(reg.from_bytes(reg.to_bytes(value), reg.address)) == value


def test_sign_conversion_of_unsigned_sdk_values() -> None:
    assert MX28_P2["present_velocity"].decode(0xFFFFFFFF) == -1
    assert MX28_P2["goal_pwm"].decode(0x10000 - 885) == -885
    assert MX28_P2["bus_watchdog"].decode(0xFF) == -1  # a tripped watchdog reads -1
    assert MX28_P2["present_input_voltage"].decode(120) == 120  # unsigned registers stay unsigned


def test_si_scales() -> None:
    assert MX28_P2["present_position"].to_si(1024) == pytest.approx(math.pi / 2)
    assert MX28_P2["present_velocity"].to_si(100) == pytest.approx(100 * 0.229 * 2 * math.pi / 60)
    assert MX28_P2["goal_pwm"].to_si(885) == pytest.approx(1.0)
    assert MX28_P2["present_load"].to_si(MX28_P2["present_load"].encode(-500)) == pytest.approx(-0.5)
    assert MX28_P2["return_delay_time"].to_si(250) == pytest.approx(500e-6)
    assert MX28_P2["bus_watchdog"].from_si(0.1) == 5


def test_p1_speed_is_sign_magnitude() -> None:
    reg = MX28_P1["present_speed"]
    assert reg.decode(1024 + 100) == -100  # bit 10 = clockwise
    assert reg.decode(100) == 100
    assert reg.encode(-100) == 1124


def test_encode_refuses_values_that_do_not_fit() -> None:
    with pytest.raises(ValueError):
        MX28_P2["goal_pwm"].encode(40000)
    with pytest.raises(ValueError):
        MX28_P2["operating_mode"].encode(-1)


def test_models_are_recognized_by_number() -> None:
    assert model_by_number(30).name == "MX-28(2.0)"
    assert model_by_number(30).table.registers == MX28_P2.registers
    assert model_by_number(1020, 3).name == "XM430-W350"
    with pytest.raises(
        UnsupportedServo,
        match=r"model number 4242 \(not a known DYNAMIXEL model\): this driver drives MX-106",
    ):
        model_by_number(4242, 3)


def test_baud_codes() -> None:
    assert MX28_P2.baud_codes[7] == 4_500_000
    assert MX28_P2.baud_code(57600) == 1
    assert MX28_P1.baud_code(1_000_000) == 1
    with pytest.raises(ValueError, match="choose one of"):
        MX28_P2.baud_code(12345)


# ---------------------------------------------------------------- motor model


def _reference_torque(duty: float, omega: float, volts: float, c: float, b: float) -> float:
    """The motor equation of drivers/motor_model.py's docstring, written out again from the datasheet
    constants (k_t 1.79 N m/A, k_e 2.08 V s/rad, R 8.6 ohm) with its own friction term: Coulomb
    c sign(omega), faded in linearly below 0.05 rad/s, plus viscous b omega."""
    k_t, k_e, R = 1.79, 2.08, 8.6
    coulomb = c * (omega / 0.05 if abs(omega) < 0.05 else (1.0 if omega > 0 else -1.0))
    return k_t / R * duty * volts - k_t * k_e / R * omega - (coulomb + b * omega)  # the supply as measured


@given(st.floats(-3, 3), st.floats(-7, 7), st.floats(0.1, 16))  # no supply (0 V): test_supply_exact.py
def test_duty_and_torque_follow_the_motor_equation(tau: float, omega: float, voltage: float) -> None:
    """Both directions against the independently written equation (not against each other: they share
    the friction code, so a wrong friction term would cancel)."""
    m = MotorModel(friction_coulomb=0.03, friction_viscous=0.005)
    d = m.duty_for_torque(tau, omega, voltage)
    assert _reference_torque(d, omega, voltage, 0.03, 0.005) == pytest.approx(tau, abs=1e-9)
    assert m.torque_for_duty(0.4, omega, voltage) == pytest.approx(
        _reference_torque(0.4, omega, voltage, 0.03, 0.005), abs=1e-12
    )


@pytest.mark.parametrize("omega", [0.01, 0.025, 0.049, -0.01, -0.025, -0.049, 0.05, -0.05, 0.2, -3.0])
def test_coulomb_friction_keeps_the_sign_of_the_speed_in_the_deadband(omega: float) -> None:
    """Issue 17 survivor: the Coulomb sign flipped inside +-0.05 rad/s. Friction opposes motion, so
    tau_f has the sign of omega and is c * omega / 0.05 there (c = 0.04: 0.025 rad/s -> 0.02 N m)."""
    m = MotorModel(friction_coulomb=0.04)
    expect = 0.04 * omega / 0.05 if abs(omega) < 0.05 else math.copysign(0.04, omega)
    assert m.friction(omega) == pytest.approx(expect, rel=1e-12)
    assert math.copysign(1.0, m.friction(omega)) == math.copysign(1.0, omega)


def test_model_matches_the_datasheet_stall_and_no_load() -> None:
    m = MotorModel()
    assert m.torque_for_duty(1.0, 0.0, 12.0) == pytest.approx(2.5, rel=0.01)  # stall torque at 12 V
    no_load = 55 * 2 * math.pi / 60
    assert m.torque_for_duty(1.0, no_load, 12.0) == pytest.approx(0.0, abs=0.02)


def test_friction_and_back_emf_are_compensated() -> None:
    m = MotorModel(friction_coulomb=0.05, friction_viscous=0.01)
    still = m.duty_for_torque(0.5, 0.0, 12.0)
    moving = m.duty_for_torque(0.5, 2.0, 12.0)
    # Moving forward, the same torque needs more duty: back-EMF (0.433*2) + Coulomb + viscous.
    assert moving - still == pytest.approx((m.damping * 2 + 0.05 + 0.02) / (m.torque_per_volt * 12.0))


def test_brown_out_saturates_the_command_instead_of_dividing_by_zero() -> None:
    """No supply (0 V): no duty makes torque, so the duty is unbounded (no ZeroDivisionError) and the PWM
    actuation writes its limit and reports saturation; the torque it claims is none at rest."""
    from drivers.actuation import PwmActuation
    from drivers.models import model_by_name

    m = MotorModel()
    assert m.duty_for_torque(1.0, 0.0, 0.0) == math.inf
    goal, cmd = PwmActuation(model_by_name("MX-28(2.0)"), m, 0.5).command(1.0, 0.0, 0.0)
    assert goal == round(0.5 * 885) and cmd.saturated and cmd.tau_commanded == 0.0


def test_motor_model_from_mapping_names_the_bad_key() -> None:
    m = from_mapping(MotorModel, {"k_t": 1.5, "R": 9.0}, "rig.toml")
    assert (m.k_t, m.R) == (1.5, 9.0)
    with pytest.raises(ConfigError, match=r"rig.toml: R = -1"):
        from_mapping(MotorModel, {"R": -1.0}, "rig.toml")
    with pytest.raises(ConfigError, match="unknown key"):
        from_mapping(MotorModel, {"kt": 1.0}, "rig.toml")


# ---------------------------------------------------------------- latency timer


def _fake_sysfs(tmp_path: Path, value: int) -> Path:
    dev = tmp_path / "ttyUSB7"
    dev.mkdir()
    (dev / "latency_timer").write_text(f"{value}\n")
    return tmp_path


def test_latency_timer_is_lowered_when_writable(tmp_path: Path) -> None:
    root = _fake_sysfs(tmp_path, 16)
    report = latency.ensure_low_latency("/dev/ttyUSB7", sysfs_root=root)
    assert report.ok and report.changed and report.value_ms == 1
    assert (root / "ttyUSB7" / "latency_timer").read_text().strip() == "1"


def test_latency_timer_not_writable_says_how(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    root = _fake_sysfs(tmp_path, 16)

    def refuse(self: Path, *args: object, **kwargs: object) -> int:
        raise PermissionError(13, "Permission denied", str(self))  # sysfs as a normal user

    monkeypatch.setattr(Path, "write_text", refuse)
    report = latency.ensure_low_latency("/dev/ttyUSB7", sysfs_root=root)
    assert not report.ok and report.value_ms == 16
    assert str(root / "ttyUSB7" / "latency_timer") in report.advice
    assert "udev" in report.advice and 'ATTR{latency_timer}="1"' in report.advice


def test_pty_has_no_latency_timer(tmp_path: Path) -> None:
    report = latency.ensure_low_latency("/dev/pts/99", sysfs_root=tmp_path)
    assert report.ok and report.value_ms is None


# ---------------------------------------------------------------- errors


def test_hardware_error_decodes_bits_and_says_what_to_do() -> None:
    assert decode_hardware_error(0x20 | 0x04) == ["overheating", "overload"]
    exc = HardwareError(3, 0x20)
    assert isinstance(exc, BenchError) and exc.exit_code == 2
    assert "servo ID 3" in str(exc) and "overload" in str(exc) and "reboot" in str(exc)


def test_firmware_message_names_the_tool() -> None:
    text = str(FirmwareUnsupported(1))
    assert "2.0 firmware" in text and "DYNAMIXEL Wizard 2.0" in text and "Firmware Recovery" in text
