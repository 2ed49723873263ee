"""A duty written between two physics steps acts from that instant (issue 23, deliverable 1).

The reference is the pendulum's equation written out here and integrated by scipy in two pieces that switch
duty exactly at the write instant; the plant is advanced as the emulator advances it (lazily, to each
packet's time), with the write landing between two of its 0.1 ms grid points. A plant that keeps the old
duty up to the next grid point (the bug this guards against) is off by ~1e-4 rad after 50 ms; the correct
one agrees to RK4's truncation error (~1e-10 rad)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sim_backend.coupled import CoupledArm, TwoLinkParams
from sim_backend.physics import FrictionParams, MotorParams, PendulumLoad, PhysicsParams, ServoPhysics

# Smooth friction (viscous only) so that the reference needs no event handling.
MOTOR = MotorParams()
LOAD = PendulumLoad(mass=0.11, length=0.20, damping=0.11, mount_angle=0.0)
PARAMS = PhysicsParams(motor=MOTOR, friction=FrictionParams(coulomb=0.0, viscous=0.005), load=LOAD)
TOL = 1e-8  # rad; the late-by-a-partial-step bug is off by > 1e-5 rad in every case below


def _rhs(_t: float, x: np.ndarray, d: float | None) -> list[float]:
    th, om = x
    j = MOTOR.rotor_inertia * MOTOR.gear_ratio**2 + LOAD.mass * LOAD.length**2
    tau_m = 0.0 if d is None else MOTOR.k_t * (d * MOTOR.supply_voltage - MOTOR.k_e * om) / MOTOR.resistance
    tau = (
        tau_m
        - (0.005 + LOAD.damping * LOAD.length**2) * om
        - LOAD.mass * LOAD.gravity * LOAD.length * math.sin(th)
    )
    return [om, tau / j]


def _reference(segments: list[tuple[float, float, float | None]], x0: tuple[float, float]) -> np.ndarray:
    """Integrate (t_start, t_end, duty) pieces one after the other: the duty switches exactly at each
    boundary."""
    x = np.array(x0, dtype=float)
    for a, b, d in segments:
        sol = solve_ivp(_rhs, (a, b), x, method="DOP853", rtol=1e-12, atol=1e-13, args=(d,))
        assert sol.success
        x = sol.y[:, -1]
    return x


T_W = 0.01234567  # the write instant: between grid points 123 and 124 (0.1 ms grid from t = 0)
T_END = 0.06


def _advance_in_1ms_packets(plant: ServoPhysics, t_from: float, duty: object) -> None:
    k = math.floor(t_from * 1000) + 1
    while k * 1e-3 <= T_END + 1e-12:
        plant.advance_to(k * 1e-3, duty)  # type: ignore[arg-type]
        k += 1


@pytest.mark.parametrize(
    ("before", "after"),
    [
        (0.1, 0.8),  # held -> held (PWM mode, a new Goal PWM)
        (lambda s: 0.1, 0.8),  # per-step firmware loop -> held
        (0.1, lambda s: 0.8),  # held -> per-step firmware loop
        (lambda s: 0.1, lambda s: 0.8),  # one per-step source -> another
        (0.1, None),  # torque off mid-step: the bridge opens at the instant
    ],
    ids=["held-held", "step-held", "held-step", "step-step", "held-off"],
)
def test_a_duty_written_mid_step_acts_from_that_instant(before: object, after: object) -> None:
    assert 123e-4 < T_W < 124e-4
    plant = ServoPhysics(PARAMS, theta0=0.2)
    d0 = before(None) if callable(before) else before  # type: ignore[operator]
    d1 = after(None) if callable(after) else after  # type: ignore[operator]
    for k in range(1, 13):
        plant.advance_to(k * 1e-3, before)  # type: ignore[arg-type]
    plant.advance_to(T_W, before)  # the packet that carries the write arrives mid-step
    _advance_in_1ms_packets(plant, T_W, after)
    ref = _reference([(0.0, T_W, d0), (T_W, T_END, d1)], (0.2, 0.0))
    late = _reference([(0.0, 124e-4, d0), (124e-4, T_END, d1)], (0.2, 0.0))
    assert abs(late[0] - ref[0]) > 100 * TOL  # the bug is visible at this tolerance
    assert plant.state.theta == pytest.approx(ref[0], abs=TOL)
    assert plant.state.omega == pytest.approx(ref[1], abs=1e3 * TOL)


def test_several_writes_inside_one_grid_step_each_act_from_their_instant() -> None:
    plant = ServoPhysics(PARAMS, theta0=0.2)
    plant.advance_to(0.01, 0.1)
    times, duties = [0.01002, 0.01005, 0.01007], [0.9, -0.4, 0.6]
    prev = 0.1
    for t, d in zip(times, duties, strict=True):
        plant.advance_to(t, prev)  # the packet arrives: physics to now under the duty in force
        prev = d
    for k in range(11, 61):
        plant.advance_to(k * 1e-3, 0.6)
    bounds = [0.0, *times, T_END]
    ref = _reference(list(zip(bounds[:-1], bounds[1:], [0.1, *duties], strict=True)), (0.2, 0.0))
    assert plant.state.theta == pytest.approx(ref[0], abs=TOL)


def test_lock_step_times_with_float_error_still_switch_at_the_write() -> None:
    """VirtualClock.advance accumulates float error (1.9999999999998905 for 2.0), so the lock-step loop's
    writes land a hair off the grid: the switch happens at the write, and the hair does not leave a
    spurious sliver of a step behind (the grid snap)."""
    plant = ServoPhysics(PARAMS, theta0=0.2)
    t, writes = 0.0, []
    for k in range(60):
        t += 1e-3
        d = 0.1 if k < 12 else 0.8
        plant.advance_to(t, d)
        if k == 11:
            writes.append(t)
    assert writes[0] != 12e-3  # really off the grid
    ref = _reference([(0.0, writes[0], 0.1), (writes[0], t, 0.8)], (0.2, 0.0))
    assert plant.state.theta == pytest.approx(ref[0], abs=TOL)


def test_an_unchanged_duty_does_not_split_the_grid() -> None:
    """The same duty (or source) across calls: the trajectory does not depend on where the calls cut."""
    one = ServoPhysics(PARAMS, theta0=0.2).advance_to(0.05, 0.3)
    many = ServoPhysics(PARAMS, theta0=0.2)
    for t in np.sort(np.random.default_rng(1).uniform(0.0, 0.05, 500)):
        many.advance_to(float(t), 0.3)
    assert many.advance_to(0.05, 0.3) == one


def test_the_per_step_source_is_asked_at_the_write_instant_with_the_state_there() -> None:
    plant = ServoPhysics(PARAMS, theta0=0.2)
    plant.advance_to(T_W, 0.1)
    at_write = plant.state
    seen = []
    plant.advance_to(0.0125, lambda s: seen.append(s) or 0.8)
    assert seen[0] == at_write  # asked once at the instant, then on the grid (12.4 ms)
    assert [s.t for s in seen[1:]] == pytest.approx([0.0124])


# -- the coupled arm ----------------------------------------------------------------------------------------


def _arm_rhs(_t: float, x: np.ndarray, d: tuple[float, float]) -> list[float]:
    """(B + diag(J_m)) q'' = tau_m - b_v q' - C q' - g (Spong's closed form, written out again)."""
    a, m = TwoLinkParams(), MOTOR
    q1, q2, w1, w2 = x
    jm = m.rotor_inertia * m.gear_ratio**2
    c2, s2 = math.cos(q2), math.sin(q2)
    b11 = a.mass1 * a.com1**2 + a.mass2 * (a.length1**2 + a.com2**2 + 2 * a.length1 * a.com2 * c2)
    b11 += a.inertia1 + a.inertia2 + jm
    b12 = a.mass2 * (a.com2**2 + a.length1 * a.com2 * c2) + a.inertia2
    b22 = a.mass2 * a.com2**2 + a.inertia2 + jm
    h = -a.mass2 * a.length1 * a.com2 * s2
    g1 = (a.mass1 * a.com1 + a.mass2 * a.length1) * a.gravity * math.sin(q1)
    g2 = a.mass2 * a.com2 * a.gravity * math.sin(q1 + q2)
    tau = [
        m.k_t * (dj * m.supply_voltage - m.k_e * w) / m.resistance - 0.005 * w
        for dj, w in zip(d, (w1, w2), strict=True)
    ]
    r1 = tau[0] - h * (2 * w1 * w2 + w2 * w2) - g1 - g2
    r2 = tau[1] + h * w1 * w1 - g2
    det = b11 * b22 - b12 * b12
    return [w1, w2, (b22 * r1 - b12 * r2) / det, (b11 * r2 - b12 * r1) / det]


@pytest.mark.parametrize("per_step", [False, True], ids=["held", "per-step"])
def test_coupled_arm_a_duty_written_mid_step_acts_from_that_instant(per_step: bool) -> None:
    params = PhysicsParams(motor=MOTOR, friction=FrictionParams(coulomb=0.0, viscous=0.005))
    plant = CoupledArm(TwoLinkParams(), params, 0.0, (0.3, -0.2))

    def src(d: float) -> object:
        return (lambda s: d) if per_step else d

    before0, before1 = src(0.1), src(-0.05)
    plant.advance_to(0.0, 0, before0)  # each joint's first duty (no servo bound: the last one given)
    for k in range(1, 13):
        plant.advance_to(k * 1e-3, k % 2, before0 if k % 2 == 0 else before1)
    plant.advance_to(T_W, 1, before1)
    after0 = src(0.7)
    plant.advance_to(T_W, 0, after0)  # joint 1's write lands mid-step; joint 2 keeps its duty
    for k in range(13, 61):
        plant.advance_to(k * 1e-3, k % 2, after0 if k % 2 == 0 else before1)
    x0 = [0.3, -0.2, 0.0, 0.0]
    sol = solve_ivp(_arm_rhs, (0.0, T_W), x0, method="DOP853", rtol=1e-12, atol=1e-13, args=((0.1, -0.05),))
    sol = solve_ivp(
        _arm_rhs, (T_W, T_END), sol.y[:, -1], method="DOP853", rtol=1e-12, atol=1e-13, args=((0.7, -0.05),)
    )
    ref = sol.y[:, -1]
    assert plant.state(0).theta == pytest.approx(ref[0], abs=TOL)
    assert plant.state(1).theta == pytest.approx(ref[1], abs=TOL)


# -- through the bus: a Goal PWM packet that lands between two grid points -----------------------------------


def test_a_goal_pwm_packet_between_two_physics_steps_acts_from_its_arrival(make_rig) -> None:
    """dynamixel-sdk writes Goal PWM at 12.345 ms (lock step, no wire time: the packet arrives then) to a
    servo in PWM mode; the joint follows the two-piece reference that switches duty exactly there."""
    rig = make_rig(baud=1_000_000, plant=PARAMS, theta0=0.2)
    ph, port = rig.ph, rig.port
    assert ph.write1ByteTxRx(port, 1, 11, 16)[1] == 0  # Operating Mode: PWM
    assert ph.write2ByteTxRx(port, 1, 100, 100)[1] == 0  # Goal PWM 100 / 885
    t_on = rig.clock.now()
    assert ph.write1ByteTxRx(port, 1, 64, 1)[1] == 0  # Torque Enable
    rig.run(0.012)
    rig.clock.advance(T_W - 0.012 - t_on)
    t_w = rig.clock.now()
    assert ph.write2ByteTxRx(port, 1, 100, 700)[1] == 0
    while rig.clock.now() < T_END - 1e-9:
        rig.clock.advance(min(1e-3, T_END - rig.clock.now()))
        rig.bus.tick()
    truth = rig.bus.servo(1).true_state()
    ref = _reference([(0.0, t_on, None), (t_on, t_w, 100 / 885), (t_w, truth.t, 700 / 885)], (0.2, 0.0))
    assert truth.theta == pytest.approx(ref[0], abs=TOL)
