"""Current mode with backlash: the winding turns with the gear side, so the ideal current loop's back-EMF
term, the winding current and Present Current follow the gear (motor) speed, while Present Position and
Present Velocity stay the output shaft's, what the output-side encoder reads (e-manual X series and MX
series specifications: "Position Sensor: Contactless absolute encoder (12Bit, 360 [deg])", "Resolution
4096 [pulse/rev]", one turn of the horn; XM430-W350 and MX-64 "Backlash" 0.25 and 0.33 deg).

The scene: a pendulum hanging still at the bottom (no gravity torque there, no contact in the centred
play), Goal Current stepped to 0.1 A. Inside the play the gear alone accelerates, a pure torque source
k_t I against the gear friction, while the load stands exactly still. The expected gear speed and duty
are written out here from the DC-motor equation and Newton's law on the reflected rotor.
"""

from __future__ import annotations

import math

import pytest
from dynamixel_sdk import COMM_SUCCESS

from sim_backend.firmware_models import firmware_model
from sim_backend.physics import FrictionParams, PendulumLoad, PhysicsParams

OPERATING_MODE, TORQUE_ENABLE, GOAL_CURRENT = 11, 64, 102
PRESENT_CURRENT, PRESENT_VELOCITY, PRESENT_POSITION = 126, 128, 132
COULOMB, VISCOUS = 0.03, 0.005  # [N m], [N m s/rad]: the gear friction of this scene
# e-manual "Goal Current(102)" / "Present Current(126)" units [A]; specification tables' backlash [deg]
MODELS = {"XM430-W350": (2.69e-3, 0.25), "MX-64(2.0)": (3.36e-3, 0.33)}


def _s16(v: int) -> int:
    return v - 65536 if v >= 32768 else v


def _s32(v: int) -> int:
    return v - 2**32 if v >= 2**31 else v


@pytest.mark.parametrize("name", sorted(MODELS))
def test_inside_the_play_the_current_loop_follows_the_gear_speed(make_rig, name: str) -> None:
    unit, play_deg = MODELS[name]
    m = firmware_model(name).motor
    friction = FrictionParams(coulomb=COULOMB, viscous=VISCOUS, backlash=math.radians(play_deg))
    plant = PhysicsParams(motor=m, load=PendulumLoad(), friction=friction)
    r = make_rig(model=name, plant=plant)
    goal = round(0.1 / unit)
    i_goal = goal * unit
    assert r.ph.write1ByteTxRx(r.port, 1, OPERATING_MODE, 0) == (COMM_SUCCESS, 0)
    assert r.ph.write2ByteTxRx(r.port, 1, GOAL_CURRENT, goal) == (COMM_SUCCESS, 0)
    t0 = r.clock.now()
    assert r.ph.write1ByteTxRx(r.port, 1, TORQUE_ENABLE, 1) == (COMM_SUCCESS, 0)

    # The gear side alone: J_m dw/dt = k_t I - K_c - K_v w from rest, w(t) = a / b (1 - exp(-b t / J_m)).
    jm = m.reflected_inertia
    a, b = m.k_t * i_goal - COULOMB, VISCOUS
    half_play = 0.5 * math.radians(play_deg)
    checked = 0
    for _ in range(15):
        r.run(1e-3)
        sv = r.bus.servo(1)
        truth, s = sv.true_state(), sv.physics.state
        t = s.t - t0
        gear = sv.physics.gear_angle
        assert abs(gear - s.theta) < half_play  # still inside the play: no contact
        assert s.theta == 0.0 and s.omega == 0.0  # the load stands still
        w_expected = a / b * (1.0 - math.exp(-b * t / jm))
        assert s.motor_speed == pytest.approx(w_expected, rel=0.02, abs=2e-3)
        # the ideal loop's duty: d = (R I* + k_e w_gear) / V (in 1/885), what the bridge holds
        d_expected = (m.resistance * i_goal + m.k_e * s.motor_speed) / s.voltage
        assert truth.duty == pytest.approx(d_expected, abs=1.5 / 885)
        assert truth.current == pytest.approx(i_goal, abs=0.5 * unit)  # the winding carries Goal Current
        # over the bus: Present Current is Goal Current, Present Velocity / Position the still output shaft
        cur, res, _ = r.ph.read2ByteTxRx(r.port, 1, PRESENT_CURRENT)
        vel, res2, _ = r.ph.read4ByteTxRx(r.port, 1, PRESENT_VELOCITY)
        pos, res3, _ = r.ph.read4ByteTxRx(r.port, 1, PRESENT_POSITION)
        assert res == res2 == res3 == COMM_SUCCESS
        assert abs(_s16(cur) - goal) <= 1
        assert _s32(vel) == 0 and _s32(pos) == 0
        # and the back-EMF the load's speed would give (the old loop) is far off: the test can tell
        if m.k_e * s.motor_speed / m.resistance > 5 * unit:
            checked += 1
    assert checked >= 5  # several instants where a load-speed back-EMF would be > 5 units off
