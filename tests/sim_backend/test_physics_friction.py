"""Friction as BAM's family (M1-M6), exact sticking, and the published fits (issue 23, deliverables 2-3).

The oracles are written out here from the source's equations (arXiv 2410.08650; Rhoban/bam `bam/model.py`
`compute_frictions`, `bam/simulate.py` `Simulator.step`): the friction budget at rest and while moving, and
BAM's own integration (semi-implicit Euler at 0.1 ms, the stopping torque clipped to the budget). The plant
integrates differently (RK4 between stops, a step split at a stop), so agreement tests the model, not a copy
of the code."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from sim_backend.physics import (
    RAD_PER_TICK,
    FrictionParams,
    InertiaLoad,
    MotorParams,
    PendulumLoad,
    PhysicsParams,
    ServoPhysics,
)
from sim_backend.presets import PRESETS, preset_params

G = 9.80665
BENCH = PendulumLoad(mass=0.5, length=0.15, damping=0.0, gravity=G, rod_mass=0.02)  # BAM's bench pendulum


def _bam_budget(f: dict[str, float], tau_m: float, tau_e: float, dq: float) -> float:
    """bam/model.py compute_frictions (M6 with every term; the lighter models have zeros), viscous aside."""
    s = math.exp(-(abs(dq / f.get("vs", 1.0)) ** f.get("alpha", 2.0)))
    out = f.get("kc", 0.0) + s * f.get("kcs", 0.0)
    out += abs(tau_e * f.get("kle", 0.0) - tau_m * f.get("klm", 0.0))
    out += s * abs(tau_e * f.get("kles", 0.0) - tau_m * f.get("klms", 0.0))
    if np.sign(tau_e) != np.sign(tau_m):
        if abs(tau_e) < abs(tau_m):
            out += s * f.get("kqe", 0.0) * tau_e**2
        elif abs(tau_e) > abs(tau_m):
            out += s * f.get("kqm", 0.0) * tau_m**2
    return out


def _ours(f: dict[str, float]) -> FrictionParams:
    kc = f.get("kc", 0.0)
    return FrictionParams(
        coulomb=kc,
        stiction=kc + f["kcs"] if f.get("kcs") else 0.0,
        viscous=f.get("kv", 0.0),
        stribeck_velocity=f.get("vs", 1.0),
        stribeck_exponent=f.get("alpha", 2.0),
        load_motor=f.get("klm", 0.0),
        load_external=f.get("kle", 0.0),
        load_motor_stribeck=f.get("klms", 0.0),
        load_external_stribeck=f.get("kles", 0.0),
        quadratic_motor=f.get("kqm", 0.0),
        quadratic_external=f.get("kqe", 0.0),
    )


def _bam_rollout(
    kt: float, r: float, arm: float, f: dict[str, float], duty, t_end: float, volts: float = 15.0
):
    """BAM's Simulator.step on the bench pendulum, 0.1 ms steps; theta at every 1 ms."""
    m, a, length = BENCH.mass, BENCH.rod_mass, BENCH.length
    j = (m + a / 3) * length**2 + arm
    q = dq = 0.0
    dt, out = 1e-4, []
    for k in range(round(t_end / dt)):
        tau_e = -(m + a / 2) * G * length * math.sin(q)
        tau_m = kt * duty(k * dt) * volts / r - kt**2 * dq / r
        budget = _bam_budget(f, tau_m, tau_e, dq) + f.get("kv", 0.0) * abs(dq)
        net = tau_m + tau_e
        stop = j / dt * dq + net
        net -= math.copysign(min(abs(stop), budget), stop)
        acc = net / j
        dq += acc * dt
        q += dq * dt + 0.5 * acc * dt**2
        if (k + 1) % 10 == 0:
            out.append(q)
    return np.array(out)


def _ramp(t: float) -> float:
    """Goal PWM 0 -> 100 over 1 s, then held (PWM 885 = full duty)."""
    return min(t, 1.0) * 100.0 / 885.0


# -- the hold against gravity (the check) -----------------------------------------------------------


@pytest.mark.parametrize(
    ("preset", "at_3_5", "at_5"),
    [("bam-mx64-m6", 0.650, 0.653), ("bam-mx64-m1", 0.848, 0.908)],
)
def test_hold_against_gravity_on_the_bench_pendulum_matches_the_source_to_one_tick(preset, at_3_5, at_5):
    """MX-64 at 15 V raising BAM's bench pendulum from rest: M6 sticks near 0.650 rad, M1 creeps on to
    0.908 rad (the source's simulator, facts/actuator-models.md). 2.5 s and 4 s into the hold."""
    plant = ServoPhysics(preset_params(preset, load=BENCH))
    src = PRESETS[preset]
    assert src.motor["supply_voltage"] == 15.0

    def duty(s):
        return _ramp(s.t)

    got = [plant.advance_to(3.5, duty).theta, plant.advance_to(5.0, duty).theta]
    assert got[0] == pytest.approx(at_3_5, abs=RAD_PER_TICK)
    assert got[1] == pytest.approx(at_5, abs=RAD_PER_TICK)
    # And against BAM's integration of the same fit, written out here.
    fr = src.friction
    kcs = fr["stiction"] - fr["coulomb"] if "stiction" in fr else 0.0
    f = {
        "kc": fr["coulomb"], "kv": fr["viscous"], "kcs": kcs,
        "vs": fr.get("stribeck_velocity", 1.0), "alpha": fr.get("stribeck_exponent", 2.0),
        "klm": fr.get("load_motor", 0.0), "kle": fr.get("load_external", 0.0),
        "klms": fr.get("load_motor_stribeck", 0.0), "kles": fr.get("load_external_stribeck", 0.0),
        "kqm": fr.get("quadratic_motor", 0.0), "kqe": fr.get("quadratic_external", 0.0),
    }  # fmt: skip
    arm = src.motor["rotor_inertia"] * src.motor["gear_ratio"] ** 2
    ref = _bam_rollout(src.motor["k_t"], src.motor["resistance"], arm, f, _ramp, 5.0)
    assert got[0] == pytest.approx(ref[3499], abs=0.1 * RAD_PER_TICK)
    assert got[1] == pytest.approx(ref[4999], abs=0.1 * RAD_PER_TICK)


# -- each term against the budget written out here ----------------------------------------------------------

TERMS = {
    "coulomb": {"kc": 0.09},
    "stribeck": {"kc": 0.02, "kcs": 0.12, "vs": 0.5, "alpha": 0.84},
    "load-dependent": {"kc": 0.02, "klm": 0.15, "kle": 0.15, "klms": 0.1, "kles": 0.1, "vs": 2.0},
    "directional": {
        "kc": 0.01,
        "klm": 0.31,
        "kle": 0.02,
        "klms": 0.19,
        "kles": 0.014,
        "vs": 2.5,
        "alpha": 0.84,
    },
    "quadratic": {"kc": 0.01, "klm": 0.05, "kqm": 0.8, "kqe": 0.6, "vs": 2.5},
}
WITHOUT = {
    "coulomb": ("kc",),
    "stribeck": ("kcs",),
    "load-dependent": ("klm", "kle", "klms", "kles"),
    "directional": (),
    "quadratic": ("kqm", "kqe"),
}
MX64 = MotorParams(
    k_t=1.6, k_e=1.6, resistance=2.3, gear_ratio=200.0, rotor_inertia=0.0122 / 200**2, supply_voltage=15.0
)


@pytest.mark.parametrize("term", list(TERMS))
def test_a_joint_at_rest_breaks_away_exactly_when_the_net_torque_exceeds_the_budget(term):
    """At rest the Stribeck factor is 1 and tau_m = k_t d V / R: the joint on the bench pendulum at angle
    theta0 under duty d stays put iff |tau_m + tau_e| <= tau_fm(tau_m, tau_e, 0). Random (theta0, d), both
    driving (motor against gravity) and back-driving (gravity winning) cases."""
    f = TERMS[term]
    params = PhysicsParams(motor=MX64, friction=_ours(f), load=BENCH)
    mgl = (BENCH.mass + BENCH.rod_mass / 2) * G * BENCH.length
    rng = np.random.default_rng(5)
    outcomes = {True: 0, False: 0}
    for th0, duty in zip(rng.uniform(-1.2, 1.2, 60), rng.uniform(-0.06, 0.06, 60), strict=True):
        tau_m = 1.6 * duty * 15.0 / 2.3
        tau_e = -mgl * math.sin(th0)
        margin = _bam_budget(f, tau_m, tau_e, 0.0) - abs(tau_m + tau_e)
        if abs(margin) < 1e-3:
            continue  # too close to call after one step's motion
        plant = ServoPhysics(params, theta0=float(th0))
        moved = plant.advance_to(0.02, float(duty)).theta != th0
        assert moved == (margin < 0), (th0, duty, margin)
        outcomes[moved] += 1
    assert outcomes[True] >= 10 and outcomes[False] >= 10  # both sides of the budget were exercised


@pytest.mark.parametrize("term", list(TERMS))
def test_steady_speed_under_a_held_duty_balances_the_moving_budget(term):
    """A bare inertia spun at duty d settles where tau_m = tau_fm(tau_m, 0, w) + K_v w with tau_m = k_t (d V
    - k_e w) / R and the Stribeck factor of w: solved here by root finding."""
    f = {**TERMS[term], "kv": 0.0253}
    params = PhysicsParams(motor=MX64, friction=_ours(f), load=InertiaLoad(inertia=2e-3))
    d = 0.3

    def residual(w: float) -> float:
        tau_m = 1.6 * (d * 15.0 - 1.6 * w) / 2.3
        return tau_m - _bam_budget(f, tau_m, 0.0, w) - 0.0253 * w

    w_ss = brentq(residual, 1e-6, 15.0 * d / 1.6)
    s = ServoPhysics(params).advance_to(2.0, d)
    assert s.omega == pytest.approx(w_ss, rel=1e-6)


@pytest.mark.parametrize("term", list(TERMS))
def test_each_term_drives_and_back_drives_like_bams_integration(term):
    """A swinging duty on the bench pendulum (driving, back-driving, reversals, stops) for 3 s: the plant
    against BAM's integration written out here, within one tick; and the term matters: with it
    removed the trajectory differs by many ticks."""
    f = {**TERMS[term], "kv": 0.012}

    def duty(t: float) -> float:
        return 0.11 * math.sin(2 * math.pi * 0.7 * t) + 0.03 * math.sin(2 * math.pi * 2.3 * t)

    params = PhysicsParams(motor=MX64, friction=_ours(f), load=BENCH)
    plant = ServoPhysics(params)
    got = np.array([plant.advance_to(k * 1e-3, lambda s: duty(s.t)).theta for k in range(1, 3001)])
    ref = _bam_rollout(1.6, 2.3, MX64.reflected_inertia, f, duty, 3.0)
    assert np.abs(got - ref).max() < RAD_PER_TICK
    lighter = {k: v for k, v in f.items() if k not in WITHOUT[term]}
    if term == "directional":  # the same motor-side coefficients on both sides: not directional
        lighter |= {"kle": f["klm"], "kles": f["klms"]}
    without = _bam_rollout(1.6, 2.3, MX64.reflected_inertia, lighter, duty, 3.0)
    assert np.abs(without - ref).max() > 3 * RAD_PER_TICK
    assert np.ptp(ref) > 0.3


# -- sticking -----------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "params",
    [
        PhysicsParams(load=PendulumLoad(mount_angle=0.0)),  # the MX-28 default, datasheet constants
        preset_params("bam-mx64-m6", load=BENCH),
        preset_params("bam-xl330-m1", load=PendulumLoad(mass=0.05, length=0.1)),
    ],
    ids=["mx28-default", "mx64-m6", "xl330-m1"],
)
def test_a_joint_at_rest_under_a_torque_below_the_budget_does_not_move_one_tick_in_10_s(params):
    """Gravity at 95 % of the budget at rest, torque off (no back-EMF brake to help): stuck exactly. With
    tau_m = 0 the budget is K_c + K_cs + (K_le + K_les) |tau_e|, so it holds |tau_e| up to
    (K_c + K_cs) / (1 - K_le - K_les)."""
    f, load = params.friction, params.load
    holds = max(f.coulomb, f.stiction) / (1.0 - f.load_external - f.load_external_stribeck)
    theta0 = math.asin(0.95 * holds / load.gravity_torque_max)
    plant = ServoPhysics(params, theta0=theta0)
    start = plant.state.theta
    for k in range(1, 10001):
        s = plant.advance_to(k * 1e-3, None)
        assert abs(s.theta - start) < RAD_PER_TICK and s.omega == 0.0
    assert s.theta == start  # not a creep below a tick: no motion at all
    assert load.gravity_torque_max * math.sin(theta0) > 0.9 * f.peak  # a real load was held
    # and 10 % more gravity than the budget holds does move it (the budget is not larger than stated)
    theta_over = math.asin(1.05 * holds / load.gravity_torque_max)
    over = ServoPhysics(params, theta0=theta_over)
    assert abs(over.advance_to(1.0, None).theta - theta_over) > RAD_PER_TICK


def test_the_quadratic_term_acts_only_when_motor_and_load_torques_oppose():
    """M6's quadratic friction needs tau_m and tau_e of opposite signs (bam/model.py `enable_quadratic`),
    and squares the smaller side. Oversized coefficients (10 / N m) make the rule decide the outcome."""
    f = {"kc": 0.01, "kqm": 10.0, "kqe": 10.0, "vs": 1.0}
    params = PhysicsParams(motor=MX64, friction=_ours(f), load=BENCH)
    mgl = (BENCH.mass + BENCH.rod_mass / 2) * G * BENCH.length

    def stays(tau_m: float, tau_e: float) -> bool:
        theta0 = math.asin(-tau_e / mgl)
        plant = ServoPhysics(params, theta0=theta0)
        return plant.advance_to(0.02, tau_m * 2.3 / (1.6 * 15.0)).theta == theta0

    # opposite signs, |tau_e| < |tau_m|: budget 0.01 + 10 * 0.25^2 = 0.635 > |net| = 0.05
    assert _bam_budget(f, 0.3, -0.25, 0.0) > 0.05 and stays(0.3, -0.25)
    # same signs: no quadratic term, budget 0.01 < |net| = 0.58 (with the term it would be 0.79)
    assert _bam_budget(f, 0.3, 0.28, 0.0) == pytest.approx(0.01) and not stays(0.3, 0.28)
    # opposite signs, |tau_e| > |tau_m|: 10 * tau_m^2 = 0.1 + 0.01 > |net| = 0.08
    assert stays(0.1, -0.18)
    # and it is the smaller side that is squared: 10 * 0.1^2, not 10 * 0.25^2 (which would hold 0.15)
    assert not stays(0.1, -0.25)


@pytest.mark.parametrize(
    ("params", "theta0"),
    [
        (
            PhysicsParams(
                load=PendulumLoad(mount_angle=0.0), friction=FrictionParams(backlash=math.radians(0.33))
            ),
            0.1,
        ),
        (preset_params("bam-mx64-m6", load=BENCH, backlash=math.radians(0.33)), 0.15),
    ],
    ids=["mx28-default", "mx64-m6"],
)
def test_with_backlash_a_joint_held_by_the_gear_friction_stays_within_a_tick_for_10_s(params, theta0):
    """Gravity below the gear's budget, torque off: the load falls through the play onto the gear (and
    knocks it a little: the first second), then the gear sticks and the load rests on the contact, not
    drifting by one tick over the next 10 s (the contact spring's ringing decays in place)."""
    plant = ServoPhysics(params, theta0=theta0)
    settled = plant.advance_to(1.0, None).theta
    assert abs(plant.gear_angle - settled) > params.friction.backlash / 2  # in contact, not floating
    worst = max(abs(plant.advance_to(1.0 + k * 1e-3, None).theta - settled) for k in range(1, 10001))
    assert worst < RAD_PER_TICK
    assert abs(settled - theta0) < 0.05  # held well off the bottom
