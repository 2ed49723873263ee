"""hil.identify.friction_fit on data from the emulator's own integrator (sim_backend.physics: RK4 at 0.1 ms
with exact stops, code apart from the fit's clipped Euler), read through the servo's quantization: position
to the nearest tick, velocity truncated. The plant is an MX-28 with M6-like terms inside the fitted family
(Stribeck with alpha = 1, directional load-dependent; no quadratic term, backlash pinned off)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hil.identify.experiments import Trace
from hil.identify.friction_fit import choose_friction
from sim_backend.physics import FrictionParams, MotorParams, PendulumLoad, PhysicsParams, ServoPhysics

TICK = 2 * math.pi / 4096
LSB = 0.229 * 2 * math.pi / 60
V = 12.0
TERMS = {
    "coulomb": 0.01, "stribeck": 0.04, "stribeck_velocity": 1.5, "load_motor": 0.15, "load_external": 0.03,
    "load_motor_stribeck": 0.1, "load_external_stribeck": 0.05,
}  # fmt: skip
PLANT = PhysicsParams(
    motor=MotorParams(supply_voltage=V),
    friction=FrictionParams(
        coulomb=0.01, stiction=0.05, stribeck_velocity=1.5, stribeck_exponent=1.0, load_motor=0.15,
        load_external=0.03, load_motor_stribeck=0.1, load_external_stribeck=0.05, viscous=0.005, backlash=0.0,
    ),
    load=PendulumLoad(mass=0.11, length=0.2, damping=0.11, gravity=9.81),
)  # fmt: skip


def _leg(kind: str, duty: list[float | None], x0: tuple[float, float]) -> Trace:
    """The duties held over consecutive 1 ms periods from state x0, sampled at each period's start."""
    plant = ServoPhysics(PLANT)
    plant.set_state(*x0)
    t0 = plant.state.t
    th, om = [], []
    for k, d in enumerate(duty):
        s = plant.state
        th.append(s.theta)
        om.append(s.omega)
        plant.advance_to(t0 + (k + 1) * 1e-3, d)
    n = len(duty)
    theta = np.round(np.array(th) / TICK) * TICK
    omega = np.trunc(np.array(om) / LSB) * LSB
    d = np.array([np.nan if x is None else x for x in duty])
    return Trace(kind, kind, np.arange(n) * 1e-3, d, theta, omega, np.full(n, V))


def _records() -> list[Trace]:
    ramp = np.concatenate(
        [np.linspace(0, 0.09, 1500), np.linspace(0.09, -0.09, 3000), np.linspace(-0.09, 0, 1500)]
    )
    bits = np.where(np.random.default_rng(3).random(60) < 0.5, -0.1, 0.1)
    return [
        _leg("ramp", list(ramp), (0.0, 0.0)),
        _leg("prbs", list(np.repeat(bits, 40)), (0.0, 0.0)),
        _leg("swing", [None] * 3000, (1.1, 0.0)),
        _leg("rotation", [0.35] * 2000 + [-0.35] * 2000, (0.0, 0.0)),
        _leg("swing", [None] * 2500, (-0.9, 0.0)),
    ]


@pytest.fixture(scope="module")
def choice():
    m, l, g = 0.11, 0.2, 9.81
    truth = {
        "J": PLANT.motor.reflected_inertia + m * l**2, "b": 0.005 + 0.11 * l**2, "k_e": PLANT.motor.k_e,
        "coulomb": 0.03, "mgl": m * g * l, "mount": 0.0, "a": PLANT.motor.k_t / PLANT.motor.resistance,
    }  # fmt: skip
    guess = {
        **truth,
        "J": 1.15 * truth["J"],
        "b": 1.3 * truth["b"],
        "k_e": 0.9 * truth["k_e"],
        "mgl": 0.9 * truth["mgl"],
    }
    return choose_friction(_records(), True, guess, ("a",), 1e-3), truth


PWM_TORQUE = V / 885 * PLANT.motor.k_t / PLANT.motor.resistance  # one Goal PWM count: 2.8 mN m


def _friction(p: dict[str, float], tau_m: np.ndarray, tau_e: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The whole friction the joint feels moving at w: BAM's budget (the plant's alpha 1, a fit's own) plus
    the viscous b |w|."""
    s = np.exp(-((np.abs(w) / p["stribeck_velocity"]) ** p.get("stribeck_exponent", 1.0)))
    motor = np.abs(p["load_external"] * tau_e - p["load_motor"] * tau_m)
    stribeck = s * np.abs(p["load_external_stribeck"] * tau_e - p["load_motor_stribeck"] * tau_m)
    return p["coulomb"] + s * p["stribeck"] + motor + stribeck + p["b"] * np.abs(w)


def test_the_richer_fit_recovers_the_plants_friction_to_one_pwm_count(choice) -> None:
    """The plant's whole friction (budget + viscous) over the states the records span (motor torque +-0.4
    N m, load +-0.2 N m, 0-2 rad/s) is recovered to one Goal PWM count of torque (the finest step the
    controller can command); the Coulomb-viscous fit is off by more than five. The individual terms are
    not all separable from these readings (K_c against K_cs, b against the Stribeck decay: e.g. K_c 0.024
    for 0.010 with K_cs 0.026 for 0.040, the sum at rest 0.0504 for 0.050), so their sum is asserted,
    and the rigid-body terms within 2 %."""
    ch, truth = choice
    got = ch.rich.params
    for name in ("J", "mgl", "k_e"):
        assert got[name] == pytest.approx(truth[name], rel=0.02), name
    tau_m, tau_e, w = np.meshgrid(np.linspace(-0.4, 0.4, 17), np.linspace(-0.2, 0.2, 9), np.linspace(0, 2, 9))
    plant = {**TERMS, "b": truth["b"]}
    err_rich = np.abs(_friction(got, tau_m, tau_e, w) - _friction(plant, tau_m, tau_e, w)).max()
    err_cv = np.abs(_friction(ch.cv.params, tau_m, tau_e, w) - _friction(plant, tau_m, tau_e, w)).max()
    assert err_rich < PWM_TORQUE < err_cv / 5.0, (err_rich, err_cv)
    for name in ("load_motor", "load_external", "load_motor_stribeck", "load_external_stribeck"):
        assert got[name] == pytest.approx(TERMS[name], abs=0.025), name  # the directional split is seen


def test_the_held_out_data_pick_the_richer_model_and_the_coulomb_viscous_one_misses(choice) -> None:
    ch, _ = choice
    assert ch.chosen == "stribeck-load"
    assert ch.held_out_rich < 0.5 * ch.held_out_cv
    assert ch.held_out_rich < TICK  # the richer model explains the held-out data to the quantization
    assert ch.rich.s2 < 3.0 < ch.cv.s2
