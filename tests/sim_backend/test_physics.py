"""The emulated plant: integration accuracy, the motor model, quantization, lazy integration."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sim_backend.physics import (
    RAD_PER_TICK,
    RAD_S_PER_VELOCITY_UNIT,
    TICKS_PER_REV,
    FrictionParams,
    InertiaLoad,
    PendulumLoad,
    PhysicsParams,
    PhysicsState,
    ServoPhysics,
    equations_of_motion,
    position_ticks,
    velocity_units,
)

PAPER_RIG = PhysicsParams(load=PendulumLoad(mass=0.11, length=0.20, damping=0.11, mount_angle=0.3))
BARE = PhysicsParams(load=InertiaLoad(inertia=0.0))
BACKLASH = math.radians(0.33)  # the datasheet's
BACKLASH_RIG = PhysicsParams(load=PAPER_RIG.load, friction=FrictionParams(backlash=BACKLASH))


def _stick_slip_reference(
    j: float, torque, budget: float, x0: tuple[float, float], t_end: float, ts: np.ndarray
) -> np.ndarray:
    """Exact Coulomb friction by events: J th'' = torque(th, om) - s * budget with s = sign(om) while
    moving; at each stop (an event om = 0) the joint stays at rest if |torque(th, 0)| <= budget (for good:
    torque depends on the state only), else leaves toward the net torque. Returns (theta, omega) at ts."""
    out = np.full((2, ts.size), np.nan)
    t0, th, om = 0.0, float(x0[0]), float(x0[1])
    while t0 < t_end:
        if om == 0.0:
            net = torque(th, 0.0)
            if abs(net) <= budget:
                out[:, ts >= t0] = [[th], [0.0]]
                break
            s = math.copysign(1.0, net)
        else:
            s = math.copysign(1.0, om)

        def stop(_t: float, x: np.ndarray) -> float:
            return x[1]

        stop.terminal, stop.direction = True, -s  # type: ignore[attr-defined]
        sol = solve_ivp(
            lambda _t, x, s=s: [x[1], (torque(x[0], x[1]) - s * budget) / j],
            (t0, t_end), [th, om], method="DOP853", rtol=1e-12, atol=1e-13, events=stop, dense_output=True,
        )  # fmt: skip
        t1 = sol.t[-1]
        sel = (ts >= t0) & (ts <= t1)
        out[:, sel] = sol.sol(ts[sel])
        t0, th, om = t1, float(sol.y[0, -1]), 0.0 if sol.status == 1 else float(sol.y[1, -1])
    return out


def _reference(params: PhysicsParams, x0: tuple[float, float], t_end: float, volts: float | None, ts):
    f = equations_of_motion(params)
    sol = solve_ivp(
        f, (0.0, t_end), list(x0), method="DOP853", t_eval=ts, rtol=1e-11, atol=1e-12, args=(volts,)
    )
    assert sol.success
    return sol.y


# -- the model itself ---------------------------------------------------------------------------------------


def test_equations_of_motion_are_the_papers_pendulum_plus_the_servo():
    """J th'' = -m g l sin(th - mount) - k l^2 th' - tau_f(th') + k_t (V - k_e th') / R,
    J = J_rotor N^2 + m l^2."""
    p = PAPER_RIG
    m, l, k, g = 0.11, 0.20, 0.11, 9.81
    j = 8.7e-8 * 193.0**2 + m * l**2
    f = equations_of_motion(p)
    rng = np.random.default_rng(3)
    for th, om, volts in zip(
        rng.uniform(-4, 4, 20), rng.uniform(-6, 6, 20), rng.uniform(-12, 12, 20), strict=True
    ):
        tau_f = 0.03 * math.tanh(om / 5e-3) + 0.005 * om
        tau_m = 1.79 * (volts - 2.08 * om) / 8.6
        expected = (tau_m - m * g * l * math.sin(th - 0.3) - k * l**2 * om - tau_f) / j
        dx = f(0.0, np.array([th, om]), float(volts))
        assert dx[0] == pytest.approx(om, rel=1e-14)
        assert dx[1] == pytest.approx(expected, rel=1e-12, abs=1e-12)
        assert f(0.0, np.array([th, om]), None)[1] == pytest.approx(expected - tau_m / j, rel=1e-12, abs=1e-9)


def test_datasheet_stall_torque_current_and_no_load_speed_at_12_v():
    """The default motor reproduces the MX-28 datasheet at 12 V: 2.5 N m, 1.4 A stall; 55 rpm no load."""
    stalled = ServoPhysics(BARE).advance_to(1e-7, 1.0)  # from rest: omega ~ 1e-4 rad/s
    assert stalled.torque_motor == pytest.approx(2.5, rel=0.01)
    assert stalled.current == pytest.approx(1.4, rel=0.01)
    frictionless = PhysicsParams(load=InertiaLoad(), friction=FrictionParams(coulomb=0.0, viscous=0.0))
    free = ServoPhysics(frictionless).advance_to(0.5, 1.0)
    assert free.omega * 60 / (2 * math.pi) == pytest.approx(55.0, rel=0.01)


# -- integration accuracy -----------------------------------------------------------------------------------


def test_free_pendulum_torque_off_matches_an_exact_stick_slip_reference_to_1e6_rad_over_5_s():
    """Bridge open: the pendulum swings, loses amplitude to Coulomb and viscous friction and sticks for good
    where gravity falls within the Coulomb budget. Reference: the same equation with sign(omega) friction,
    integrated by scipy between stops and stuck exactly (events), written out here."""
    m, l, k, g, mount = 0.11, 0.20, 0.11, 9.81, 0.3
    j = 8.7e-8 * 193.0**2 + m * l**2

    def torque(th: float, om: float) -> float:
        return -m * g * l * math.sin(th - mount) - (k * l**2 + 0.005) * om

    x0 = (0.3 + 1.2, -0.5)
    ts = np.arange(0.0, 5.0 + 1e-9, 1e-3)
    ref = _stick_slip_reference(j, torque, 0.03, x0, 5.0, ts)
    plant = ServoPhysics(PAPER_RIG, theta0=x0[0], omega0=x0[1])
    # Sampled like the loop samples it: the emulator advances lazily to each 1 ms read.
    got = np.array([[s.theta, s.omega] for s in (plant.advance_to(t, None) for t in ts[1:])]).T
    assert np.abs(got[0] - ref[0, 1:]).max() < 1e-6
    assert np.abs(got[1] - ref[1, 1:]).max() < 1e-4
    # It really swung, and it really stuck (off the bottom: held by friction, not resting on gravity).
    assert np.ptp(ref[0]) > 1.0
    assert ref[1, -1] == 0.0 and got[1, -1] == 0.0 and abs(got[0, -1] - mount) > 0.01
    assert plant.state.current == 0.0 and plant.state.torque_motor == 0.0


def test_driven_pendulum_with_stiction_matches_solve_ivp():
    p = PhysicsParams(load=PendulumLoad(), friction=FrictionParams(coulomb=0.03, viscous=0.01, stiction=0.06))
    ts = np.arange(0.0, 3.0 + 1e-9, 1e-3)
    ref = _reference(p, (0.0, 0.0), 3.0, 0.1 * 12.0, ts)
    plant = ServoPhysics(p)
    got = np.array([plant.advance_to(t, 0.1).theta for t in ts[1:]])
    assert np.abs(got - ref[0, 1:]).max() < 1e-4
    assert np.ptp(ref[0]) > 0.1


def test_duty_zero_brakes_through_back_emf_torque_off_does_not():
    """Goal PWM 0 shorts the winding (i = -k_e omega / R) and over-damps the pendulum; torque off leaves the
    bridge open and it swings through the bottom."""
    braked = ServoPhysics(PAPER_RIG, theta0=1.3)
    free = ServoPhysics(PAPER_RIG, theta0=1.3)
    ts = np.arange(1e-3, 1.0, 1e-3)
    b = [braked.advance_to(t, 0.0) for t in ts]
    f = [free.advance_to(t, None) for t in ts]
    assert all(s.current == pytest.approx(-2.08 * s.omega / 8.6, rel=1e-12) for s in b)
    assert all(s.torque_motor == pytest.approx(1.79 * s.current, rel=1e-12) for s in b)
    assert min(s.theta for s in b) > 0.3  # never passes the bottom
    assert min(s.theta for s in f) < 0.3 - 0.2
    assert all(s.current == 0.0 for s in f)


def _backlash_swing_reference(h: float, t_end: float, x0: float) -> np.ndarray:
    """Torque off, the two-inertia model written out again and integrated by small semi-implicit Euler steps
    with BAM's clipping of the gear's stopping torque to its Coulomb budget (bam/simulate.py): theta each
    1 ms. Gear: J_m = 8.7e-8 * 193^2, friction 0.03 + 0.005 w; load: the paper's rig; contact 100 N m/rad,
    0.05 N m s/rad beyond +-0.33 deg / 2, pushing only."""
    jm, jl, bl, mgl, hb = 8.7e-8 * 193.0**2, 0.11 * 0.2**2, 0.11 * 0.2**2, 0.11 * 9.81 * 0.2, BACKLASH / 2
    th, om, tg, wg = x0, 0.0, x0, 0.0
    out, every = [], round(1e-3 / h)
    for k in range(round(t_end / h)):
        gap, rel = tg - th, wg - om
        tc = max(100 * (gap - hb) + 0.05 * rel, 0.0) if gap > hb else 0.0
        tc = min(100 * (gap + hb) + 0.05 * rel, 0.0) if gap < -hb else tc
        net = -tc - 0.005 * wg
        stop = jm * wg / h + net
        wg += (net - math.copysign(min(abs(stop), 0.03), stop)) / jm * h
        om += (tc - bl * om - mgl * math.sin(th - 0.3)) / jl * h
        tg, th = tg + wg * h, th + om * h
        if (k + 1) % every == 0:
            out.append(th)
    return np.array(out)


def test_backlash_pendulum_matches_a_fine_step_reference():
    """Torque off, the swinging pendulum drags the gear train (its friction) on one flank, then the other,
    until it sticks. Against 4 us Euler steps of the same model written out here: within 1e-4 rad (a
    fifteenth of a tick; the reference's own error at 4 us is ~2e-5 rad)."""
    plant = ServoPhysics(BACKLASH_RIG, theta0=1.3)
    got, gaps = [], []
    for k in range(1, 1501):
        got.append(plant.advance_to(k * 1e-3, None).theta)
        gaps.append(plant.gear_angle - plant.state.theta)
    ref = _backlash_swing_reference(4e-6, 1.5, 1.3)
    assert np.abs(np.array(got) - ref).max() < 1e-4
    assert max(gaps) > BACKLASH / 2 and min(gaps) < -BACKLASH / 2  # both flanks were in contact
    assert np.ptp(ref) > 1.0


def test_backlash_is_a_dead_band_the_output_does_not_move_until_the_play_is_taken_up():
    params = PhysicsParams(load=InertiaLoad(inertia=1e-3), friction=FrictionParams(backlash=BACKLASH))
    plant = ServoPhysics(params)
    s = plant.advance_to(2e-3, 0.3)
    assert 0.0 < plant.gear_angle < BACKLASH / 2
    assert s.theta == 0.0 and s.omega == 0.0
    rigid = ServoPhysics(PhysicsParams(load=InertiaLoad(inertia=1e-3))).advance_to(2e-3, 0.3)
    assert rigid.theta > 1e-4
    s = plant.advance_to(0.1, 0.3)
    assert s.theta > 0.05  # the gear caught up with the load and drove it
    # Reversing: the gear crosses the play (2 * half-play) before it pushes the other way.
    plant.set_state(0.0, 0.0)
    plant.advance_to(0.1 + 2e-3, -0.3)
    assert plant.state.theta == 0.0


def test_pendulum_rests_at_its_mount_angle():
    plant = ServoPhysics(PAPER_RIG, theta0=0.3)
    s = plant.advance_to(2.0, None)
    assert s.theta == pytest.approx(0.3, abs=1e-12) and s.omega == pytest.approx(0.0, abs=1e-12)


def test_friction_holds_a_pendulum_below_breakaway_without_chatter_or_creep():
    """Gravity torque below the Coulomb level: the joint stays exactly where it is (exact sticking, no tanh
    creep), and the state the duty source sees never has a speed."""
    p = PhysicsParams(
        load=PendulumLoad(mount_angle=0.0), friction=FrictionParams(coulomb=0.03, viscous=0.005)
    )
    assert p.load.gravity_torque_max * math.sin(0.1) < 0.03
    omegas: list[float] = []

    def record(s: PhysicsState) -> None:
        omegas.append(s.omega)

    plant = ServoPhysics(p, theta0=0.1)
    s = plant.advance_to(1.0, record)
    assert len(omegas) == 10000 and set(omegas) == {0.0}
    assert s.theta == 0.1 and s.omega == 0.0


@pytest.mark.parametrize("duty", [1.0, 0.5, -0.7, 0.2])
def test_steady_speed_at_constant_duty_matches_the_motor_model_within_1_percent(duty):
    """At steady state k_t (d V - k_e w) / R = F_c sign(w) + b_v w,
    so w = (k_t d V / R - F_c) / (k_t k_e / R + b_v)."""
    p = PhysicsParams(load=InertiaLoad(inertia=2e-3), friction=FrictionParams(coulomb=0.03, viscous=0.005))
    s = ServoPhysics(p).advance_to(1.0, duty)
    kt, ke, r, v = 1.79, 2.08, 8.6, 12.0
    predicted = math.copysign((kt * abs(duty) * v / r - 0.03) / (kt * ke / r + 0.005), duty)
    assert s.omega == pytest.approx(predicted, rel=0.01)
    assert s.torque_motor == pytest.approx(0.03 * math.copysign(1, duty) + 0.005 * s.omega, rel=0.01)


def test_duty_is_clipped_to_full_scale_and_nan_is_refused():
    over = ServoPhysics(BARE).advance_to(0.2, 3.0)
    full = ServoPhysics(BARE).advance_to(0.2, 1.0)
    assert over == full
    under = ServoPhysics(BARE).advance_to(0.2, lambda s: -7.0)
    assert under.omega == pytest.approx(-full.omega, rel=1e-12)
    with pytest.raises(ValueError, match="NaN"):
        ServoPhysics(BARE).advance_to(0.2, math.nan)


def test_supply_voltage_change_sets_the_new_no_load_speed():
    plant = ServoPhysics(BARE)
    plant.advance_to(0.5, 1.0)
    plant.set_supply_voltage(14.8)
    s = plant.advance_to(1.0, 1.0)
    assert s.voltage == 14.8
    assert s.omega == pytest.approx((1.79 * 14.8 / 8.6 - 0.03) / (1.79 * 2.08 / 8.6 + 0.005), rel=0.01)


def test_winding_temperature_follows_the_first_order_model():
    """tau_th dT/dt = T_amb - T + R_th I^2 R: one time constant at steady current: 63 % of the rise."""
    p = PhysicsParams(load=InertiaLoad(inertia=1e-3), thermal_resistance=30.0, thermal_time_constant=0.5)
    plant = ServoPhysics(p)
    plant.advance_to(0.2, 0.6)  # spin up to the steady speed first (mechanical time constant ~10 ms)
    t0, temp0 = plant.state.t, plant.state.temperature
    s = plant.advance_to(t0 + 0.5, 0.6)
    rise = 30.0 * s.current**2 * 8.6
    expected = 25.0 + rise + (temp0 - 25.0 - rise) * math.exp(-1.0)
    assert s.temperature == pytest.approx(expected, rel=1e-6)
    assert rise > 0.1
    s = plant.advance_to(t0 + 5.0, None)  # bridge open: no copper loss, cools back toward ambient
    assert s.temperature - 25.0 < 0.01 * (temp0 - 25.0 + rise)


# -- lazy integration ---------------------------------------------------------------------------------------


class _Pd:
    """A stateful, state-dependent duty source (like the servo's own PID): counts its calls."""

    def __init__(self) -> None:
        self.calls = 0
        self.times: list[float] = []

    def __call__(self, s: PhysicsState) -> float:
        self.calls += 1
        self.times.append(s.t)
        return -2.0 * (s.theta - 1.0) - 0.1 * s.omega + 0.01 * (self.calls % 7)


@pytest.mark.parametrize("params", [PAPER_RIG, BACKLASH_RIG], ids=["rigid", "backlash"])
def test_one_call_and_many_uneven_calls_give_the_same_state(params):
    t_end = 0.8
    one_src, many_src = _Pd(), _Pd()
    one = ServoPhysics(params, t0=2.0).advance_to(2.0 + t_end, one_src)
    many = ServoPhysics(params, t0=2.0)
    rng = np.random.default_rng(7)
    cuts = np.sort(rng.uniform(2.0, 2.0 + t_end, 2000))
    for t in cuts:
        s = many.advance_to(float(t), many_src)
        assert s.t == float(t)
    many.advance_to(2.0 + t_end, many_src)
    last = many.state
    assert abs(last.theta - one.theta) <= 1e-12 and abs(last.omega - one.omega) <= 1e-12
    assert abs(last.temperature - one.temperature) <= 1e-12
    # The duty source sees each internal step exactly once, at the same grid times, in both cases.
    assert one_src.calls == many_src.calls == round(t_end / 1e-4)
    assert one_src.times == many_src.times
    assert abs(one.theta - 1.0) < 0.5  # the PD did move the pendulum toward 1 rad


def test_the_duty_source_sees_the_grid_state_as_a_frozen_physics_state():
    seen: list[PhysicsState] = []
    plant = ServoPhysics(PAPER_RIG, theta0=1.0)
    s = plant.advance_to(0.5, 0.1)
    plant.advance_to(0.5 + 1e-4, lambda st: seen.append(st) or 0.1)
    assert seen == [s]  # 0.5 is a grid point: the source is shown exactly the state reported there
    with pytest.raises(AttributeError):
        seen[0].theta = 0.0  # type: ignore[misc]


def test_advancing_backwards_or_to_the_same_time_is_a_no_op():
    plant = ServoPhysics(PAPER_RIG, theta0=1.0)
    s = plant.advance_to(0.123, None)
    src = _Pd()
    assert plant.advance_to(0.1, src) is s
    assert plant.advance_to(0.123, src) is s
    assert src.calls == 0


def test_set_state_takes_effect_at_the_current_time():
    plant = ServoPhysics(PAPER_RIG, theta0=1.0)
    plant.advance_to(0.25, None)
    plant.set_state(0.3, 0.0)
    assert plant.state.t == 0.25 and plant.state.theta == 0.3
    s = plant.advance_to(1.0, None)
    assert s.theta == pytest.approx(0.3, abs=1e-12)


# -- quantization -------------------------------------------------------------------------------------------


def test_units():
    assert TICKS_PER_REV == 4096
    assert pytest.approx(2 * math.pi / 4096) == RAD_PER_TICK
    assert pytest.approx(0.229 * 2 * math.pi / 60) == RAD_S_PER_VELOCITY_UNIT


@pytest.mark.parametrize(
    ("ticks", "expected"),
    [
        (0.0, 0),
        (0.49, 0),
        (0.51, 1),
        (1.0, 1),
        (-0.49, 0),
        (-0.51, -1),
        (-1.0, -1),
        (2048.0, 2048),
        (4095.6, 4096),
        (3 * 4096 + 0.2, 12288),
        (-4096.0, -4096),
        (0.5, 1),
        (-0.5, -1),
    ],
)
def test_position_ticks_round_to_the_4096_grid_with_sign(ticks, expected):
    assert position_ticks(ticks * RAD_PER_TICK) == expected


def test_position_ticks_at_known_angles():
    assert position_ticks(math.pi) == 2048
    assert position_ticks(-math.pi / 2) == -1024
    assert position_ticks(math.radians(90.0) + 0.4 * RAD_PER_TICK) == 1024


@pytest.mark.parametrize(
    ("units", "expected"),
    [
        (0.0, 0),
        (0.99, 0),
        (-0.99, 0),
        (1.001, 1),
        (-1.001, -1),
        (1.999, 1),
        (-1.999, -1),
        (-2.5, -2),
        (1000.4, 1000),
    ],
)
def test_velocity_units_truncate_toward_zero(units, expected):
    assert velocity_units(units * RAD_S_PER_VELOCITY_UNIT) == expected


def test_velocity_units_at_the_no_load_speed():
    assert velocity_units(55.0 * 2 * math.pi / 60) == 240  # 55 / 0.229 = 240.17
