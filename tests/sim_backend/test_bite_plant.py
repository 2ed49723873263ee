"""sim_backend/plant.py's cross-field checks: each refusal at its boundary with its whole message (what is
wrong and how to fix it), and the RK4 stability check of the two-inertia joint term by term (issue 28,
round 5: the plant's first mutation run left these unchecked).

RK4's real-axis stability limit is 2.785 h |lambda|; the plant refuses a step above half of it, 1.4, where
|lambda| is the largest torque slope over the inertia it acts on. With backlash the joint is two bodies:
the gear side (reflected rotor J_m) with the back-EMF, the viscous friction and the Coulomb tanh's slope
peak / smoothing_velocity; the contact across the play with its reduced inertia mu = J_m J_l / (J_m + J_l),
c_g / mu + sqrt(k_g / mu); the load side. The numbers below are computed here from those terms."""

from __future__ import annotations

import math

import pytest

from sim_backend.plant import FrictionParams, InertiaLoad, MotorParams, PendulumLoad, PhysicsParams

STEP = 1e-4
JM = MotorParams().reflected_inertia  # 8.7e-8 x 193^2 = 3.24e-3 kg m^2
JL = PendulumLoad().inertia  # 0.11 x 0.2^2 = 4.4e-3
MU = JM * JL / (JM + JL)
TOO_STIFF = (
    r"is too stiff for RK4 \(max 1.4\): raise friction.smoothing_velocity, lower step or "
    r"friction.gear_stiffness, or add inertia"
)


def test_stiction_below_coulomb_is_refused_with_the_fix_and_equal_is_allowed() -> None:
    with pytest.raises(ValueError) as info:
        FrictionParams(coulomb=0.03, stiction=0.02)
    assert (
        str(info.value)
        == "stiction = 0.02 is below coulomb = 0.03: use stiction >= coulomb, or 0 to turn it off"
    )
    assert FrictionParams(coulomb=0.03, stiction=0.03).peak == 0.03
    assert FrictionParams(coulomb=0.03, stiction=0.0).peak == 0.03


@pytest.mark.parametrize("step", [0.0, 1.5e-4, 1.0])
def test_a_step_outside_0_to_0_1_ms_is_refused(step: float) -> None:
    with pytest.raises(ValueError) as info:
        PhysicsParams(step=step)
    assert str(info.value) == f"step = {step} s: use 0 < step <= 1e-4"
    assert PhysicsParams(step=1e-4).step == 1e-4


def test_a_joint_without_inertia_is_refused() -> None:
    with pytest.raises(ValueError) as info:
        PhysicsParams(motor=MotorParams(rotor_inertia=0.0), load=InertiaLoad(0.0))
    assert str(info.value) == "the joint has no inertia: give motor.rotor_inertia > 0 or a load with inertia"


@pytest.mark.parametrize(
    ("motor", "load"), [(MotorParams(rotor_inertia=0.0), PendulumLoad()), (MotorParams(), InertiaLoad(0.0))]
)
def test_backlash_needs_inertia_on_both_sides(motor: MotorParams, load: object) -> None:
    with pytest.raises(ValueError) as info:
        PhysicsParams(motor=motor, load=load, friction=FrictionParams(backlash=0.005))
    assert str(info.value) == (
        "backlash splits the joint into a gear side (motor.rotor_inertia) and a load side (the load's "
        "inertia): both must be > 0"
    )


def _with_play(**friction: float) -> PhysicsParams:
    return PhysicsParams(friction=FrictionParams(backlash=0.005, **friction))


def test_a_stiff_contact_is_refused_a_soft_one_allowed() -> None:
    assert STEP * math.sqrt(1e6 / MU) > 2.0 and STEP * math.sqrt(1e5 / MU) < 0.8
    with pytest.raises(ValueError, match=TOO_STIFF):
        _with_play(gear_stiffness=1e6)
    _with_play(gear_stiffness=1e5)


def test_a_heavily_damped_contact_is_refused() -> None:
    assert STEP * 50.0 / MU > 2.0 and STEP * 5.0 / MU < 0.3
    with pytest.raises(ValueError, match=TOO_STIFF):
        _with_play(gear_damping=50.0)
    _with_play(gear_damping=5.0)


def test_the_gear_sides_coulomb_slope_is_judged_on_the_rotor_alone() -> None:
    """smoothing_velocity 0.6 mm/s: the tanh slope 0.03 / 6e-4 = 50 N m s/rad plus the back-EMF and viscous
    slopes is too stiff for the rotor alone (> 1.4) though not for the load (< 1.4) nor for the rigid
    joint's whole inertia; refused with play, allowed without."""
    m = MotorParams()
    gear_side = m.k_t * m.k_e / m.resistance + 0.005 + 0.03 / 6e-4
    assert STEP * gear_side / JM > 1.5 and STEP * (gear_side + 0.11 * 0.04) / JL < 1.2
    assert STEP * (gear_side + 0.11 * 0.04) / (JM + JL) < 0.7
    with pytest.raises(ValueError, match=TOO_STIFF):
        _with_play(smoothing_velocity=6e-4)
    PhysicsParams(friction=FrictionParams(smoothing_velocity=6e-4))
