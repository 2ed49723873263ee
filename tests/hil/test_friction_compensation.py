"""The loop's friction feed-forward (hil.models.pendulum.FrictionCompensation) and its configuration."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from drivers.control_table import RAD_S_PER_P2_VEL
from hil.config.app import loads_config
from hil.errors import ConfigError
from hil.models.pendulum import FrictionCompensation
from hil.wiring.experiment import driver_motor_model, friction_compensation

FC = FrictionCompensation(coulomb=0.03, viscous=0.005, deadband=0.003, back_emf=0.433, velocity_lsb=0.024)
speeds = st.floats(-5.0, 5.0, allow_nan=False)


@given(dq_ref=speeds.filter(lambda x: abs(x) > 1e-9))
def test_tracking_compensates_friction_of_the_reference_velocity_even_at_rest(dq_ref: float) -> None:
    """While the reference moves, Coulomb + viscous follow dq_ref, however slow, and also when the joint
    reads zero speed (the stiction that stopped the slow final approach)."""
    tau = FC.torque(dq_ref, e1=-0.05, dq=0.0, v=0.0)
    expected = (0.03 if dq_ref > 0 else -0.03) + 0.005 * dq_ref
    speed = max(-0.024, min(0.024, dq_ref))  # a zero reading: the speed is within one LSB
    assert tau == pytest.approx(expected + 0.433 * speed)


@given(dq=st.integers(-200, 200), frac=st.floats(0.0, 0.999))
def test_speed_interval_contains_the_true_speed_of_a_truncated_reading(dq: int, frac: float) -> None:
    true = (abs(dq) + frac) * 0.024 * (1 if dq >= 0 else -1)
    reading = int(true / 0.024) * 0.024  # the firmware truncates toward zero
    lo, hi = FC.speed_interval(reading)
    assert lo - 1e-12 <= true <= hi + 1e-12


def test_back_emf_correction_is_bounded_by_one_velocity_lsb() -> None:
    """A reference far from the reading is not believed beyond the reading's interval."""
    for dq_ref in (-3.0, 3.0):
        tau = FC.torque(dq_ref, e1=0.0, dq=1.2, v=0.0)
        friction = (0.03 if dq_ref > 0 else -0.03) + 0.005 * dq_ref
        assert 0.0 <= tau - friction <= 0.433 * 0.024 + 1e-12


@given(e1=st.floats(-0.0029, 0.0029), dq=speeds, v=speeds)
def test_regulation_inside_the_deadband_adds_nothing(e1: float, dq: float, v: float) -> None:
    """Once the reference has stopped, static friction holds the target: no push, so no limit cycle."""
    assert FC.torque(0.0, e1, dq, v) == 0.0


def test_regulation_at_rest_pushes_in_the_direction_of_the_feedback() -> None:
    assert FC.torque(0.0, e1=-0.02, dq=0.0, v=0.5) == 0.03
    assert FC.torque(0.0, e1=0.02, dq=0.024, v=-0.5) == -0.03
    moving = FC.torque(0.0, e1=-0.02, dq=0.5, v=-1.0)  # moving: oppose the friction of the motion
    assert moving == pytest.approx(0.03 + 0.005 * 0.5 + 0.433 * 0.012)


def _cfg(extra: str = "") -> str:
    return "[motor]\nfriction_coulomb = 0.03\nfriction_viscous = 0.005\n" + extra


@pytest.mark.parametrize("mode", ["reference", "off"])
def test_driver_gets_no_friction_unless_mode_measured(mode: str) -> None:
    """The friction is compensated once: in the loop ("reference"), in the driver ("measured"), or not."""
    cfg = loads_config(_cfg(f'[controller]\nfriction_compensation = "{mode}"\n'))
    motor = driver_motor_model(cfg)
    assert motor.friction_coulomb == 0.0 and motor.friction_viscous == 0.0
    ff = friction_compensation(cfg)
    if mode == "off":
        assert ff is None
    else:
        assert ff is not None and (ff.coulomb, ff.viscous) == (0.03, 0.005)
        assert ff.velocity_lsb == RAD_S_PER_P2_VEL and ff.back_emf == pytest.approx(motor.damping)


def test_mode_measured_leaves_the_driver_compensation() -> None:
    cfg = loads_config(_cfg('[controller]\nfriction_compensation = "measured"\n'))
    assert driver_motor_model(cfg).friction_coulomb == 0.03 and friction_compensation(cfg) is None


def test_default_is_reference() -> None:
    assert loads_config(_cfg()).controller.friction_compensation == "reference"


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ('[controller]\nfriction_compensation = "desired"\n', "controller.friction_compensation"),
        ("[controller]\nfriction_deadband = -0.1\n", "controller.friction_deadband"),
        ('[controller]\nlaw = "polyakov"\n', "polyakov.tuning"),  # first_start needs a start
        ('[controller]\nlaw = "polyakov"\n[polyakov]\ntuning = "bound"\nK = [2.0, -3.0]\n', "polyakov"),
        ('[comparison]\nlaws = ["zuo"]\n', "comparison"),
    ],
)
def test_bad_settings_name_the_key(text: str, key: str) -> None:
    with pytest.raises(ConfigError) as err:
        loads_config(text, "x.toml")
    assert key in str(err.value) and "x.toml" in str(err.value)
