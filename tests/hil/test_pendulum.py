"""The controller's pendulum model: computed torque linearizes the plant to ddq = v."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hil.models.pendulum import (
    PendulumParams,
    acceleration,
    computed_torque,
    computed_torque_scalar,
    error_state,
)

finite = st.floats(min_value=-20.0, max_value=20.0, allow_nan=False)


def test_defaults_are_the_papers_rig() -> None:
    p = PendulumParams()
    assert (p.mass, p.length, p.damping) == (0.11, 0.20, 0.11)
    # The paper's k [kg/s] acts at the bob: the joint torque coefficient is k l^2.
    assert math.isclose(p.viscous, 0.11 * 0.20**2)
    assert math.isclose(p.inertia, 0.11 * 0.20**2 + p.rotor_inertia)


@settings(max_examples=200, deadline=None)
@given(q=finite, dq=finite, v=finite)
def test_computed_torque_makes_the_model_a_double_integrator(q: float, dq: float, v: float) -> None:
    p = PendulumParams(mass=0.13, length=0.25, damping=0.2, rotor_inertia=1e-3)
    tau = computed_torque(p, q, dq, v)
    assert np.isclose(acceleration(p, q, dq, tau), v, rtol=1e-9, atol=1e-9)
    assert math.isclose(computed_torque_scalar(p, q, dq, v), float(tau), rel_tol=1e-12, abs_tol=1e-12)


def test_gravity_torque_vanishes_hanging_and_upright_and_peaks_horizontal() -> None:
    p = PendulumParams()
    hold = computed_torque(p, np.array([0.0, math.pi / 2, math.pi]), 0.0, 0.0)
    assert np.allclose(hold, [0.0, p.mass * p.gravity * p.length, 0.0], atol=1e-12)


def test_mount_angle_maps_servo_to_pendulum_angle() -> None:
    p = PendulumParams(mount_angle=1.0)
    assert math.isclose(float(p.pendulum_angle(1.0)), 0.0)
    assert math.isclose(float(p.servo_angle(math.pi)), math.pi + 1.0)


def test_error_state_is_offset_angle_and_speed() -> None:
    assert np.allclose(error_state(0.5, -0.2, math.pi), [0.5 - math.pi, -0.2])
