"""hil.identify.friction_fit on data from the emulator's own integrator (sim_backend.physics: RK4 at 0.1 ms
with exact stops, code apart from the fit's clipped Euler), read through the servo's quantization: position
to the nearest tick, velocity truncated. The plant is an MX-28 with M6-like terms inside the fitted family
(Stribeck with alpha = 1, directional load-dependent; no quadratic term, backlash pinned off)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hil.identify.experiments import Trace
from hil.identify.fit import fit_model
from hil.identify.friction_fit import RIGID, choose_friction, fit_friction, held_out_rms, split, windows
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


M, L, G = 0.11, 0.2, 9.81
TRUTH = {
    "J": PLANT.motor.reflected_inertia + M * L**2,
    "b": 0.005 + 0.11 * L**2,
    "k_e": PLANT.motor.k_e,
    "coulomb": 0.03,
    "mgl": M * G * L,
    "mount": 0.0,
    "a": PLANT.motor.k_t / PLANT.motor.resistance,
}  # fmt: skip  (the plant's rigid body; "coulomb" only a start, the plant's K_c is TERMS')


@pytest.fixture(scope="module")
def records() -> list[Trace]:
    return _records()


@pytest.fixture(scope="module")
def main(records):
    """The main fit (hil.identify.fit, the Coulomb-viscous model, as identify runs it) from a guess off the
    truth: identify's rigid body."""
    guess = {
        **TRUTH,
        "J": 1.15 * TRUTH["J"],
        "b": 1.3 * TRUTH["b"],
        "k_e": 0.9 * TRUTH["k_e"],
        "mgl": 0.9 * TRUTH["mgl"],
    }
    return fit_model(records, True, guess, ("a",), 1e-3).params


@pytest.fixture(scope="module")
def choice(records, main):
    """identify's choice: the richer friction on the main fit's rigid body against the main fit."""
    return choose_friction(records, True, main, 1e-3)


@pytest.fixture(scope="module")
def on_truth(records):
    """The richer fit (alpha 1, the plant's) with the rigid body given as the plant's TRUE one: what the
    friction terms' fit recovers when the rigid body it is given is right. With its held-out RMS."""
    fit_seg, held = split(windows(records, True, 1e-3))
    fit = fit_friction(fit_seg, TRUTH, alpha=1.0)
    return fit, held_out_rms(fit.params, held)


PWM_TORQUE = V / 885 * PLANT.motor.k_t / PLANT.motor.resistance  # one Goal PWM count: 2.8 mN m


def _friction(p: dict[str, float], tau_m: np.ndarray, tau_e: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The whole friction the joint feels moving at w: BAM's budget (the plant's alpha 1, a fit's own) plus
    the viscous b |w|."""
    s = np.exp(-((np.abs(w) / p["stribeck_velocity"]) ** p.get("stribeck_exponent", 1.0)))
    motor = np.abs(p["load_external"] * tau_e - p["load_motor"] * tau_m)
    stribeck = s * np.abs(p["load_external_stribeck"] * tau_e - p["load_motor_stribeck"] * tau_m)
    return p["coulomb"] + s * p["stribeck"] + motor + stribeck + p["b"] * np.abs(w)


def test_on_the_true_rigid_body_the_richer_fit_recovers_the_plants_friction_to_one_pwm_count(
    on_truth, main
) -> None:
    """Given the plant's rigid body, the plant's whole friction (budget + viscous) over the states the
    records span (motor torque +-0.4 N m, load +-0.2 N m, 0-2 rad/s) is recovered to one Goal PWM count of
    torque (the finest step the controller can command; measured 2.4 mN m), where the main fit's
    Coulomb-viscous friction is off by more than five; and so are the terms one by one (measured: K_c
    0.0103 for 0.010, K_cs 0.0397 for 0.040, omega_s 1.486 for 1.5; the load coefficients within 0.01).
    With the rigid body fitted alongside (before 2026-12-22) K_c and K_cs traded (0.024 and 0.026)."""
    fit, held_out = on_truth
    got = fit.params
    tau_m, tau_e, w = np.meshgrid(np.linspace(-0.4, 0.4, 17), np.linspace(-0.2, 0.2, 9), np.linspace(0, 2, 9))
    plant = {**TERMS, "b": TRUTH["b"]}
    cv = {**{n: 0.0 for n in TERMS}, "stribeck_velocity": 1.0, "coulomb": main["coulomb"], "b": main["b"]}
    err_rich = np.abs(_friction(got, tau_m, tau_e, w) - _friction(plant, tau_m, tau_e, w)).max()
    err_cv = np.abs(_friction(cv, tau_m, tau_e, w) - _friction(plant, tau_m, tau_e, w)).max()
    assert err_rich < PWM_TORQUE < err_cv / 5.0, (err_rich, err_cv)
    for name in ("load_motor", "load_external", "load_motor_stribeck", "load_external_stribeck"):
        assert got[name] == pytest.approx(TERMS[name], abs=0.025), name  # the directional split is seen
    for name in ("coulomb", "stribeck", "stribeck_velocity"):
        assert got[name] == pytest.approx(TERMS[name], rel=0.1), name
    assert held_out < 0.5 * TICK  # the plant's model explains the held-out data to the quantization
    assert fit.s2 < 3.0


def test_the_richer_fit_frees_only_the_friction_and_holds_the_main_fits_rigid_body(choice, main) -> None:
    """identify's rigid body is the main fit's whichever friction model is chosen: the richer fit carries
    it unchanged (to the bit) and the Coulomb-viscous candidate is the main fit itself."""
    assert set(choice.rich.free) == set(TERMS)  # K_c and the richer terms, nothing of the rigid body
    for name in RIGID:
        assert choice.rich.params[name] == main[name], name
        assert choice.cv[name] == main[name], name
    assert choice.cv["coulomb"] == main["coulomb"]
    assert all(choice.cv[n] == 0.0 for n in TERMS if n not in ("coulomb", "stribeck_velocity"))


def test_the_held_out_data_pick_the_richer_model_on_the_main_fits_rigid_body(choice) -> None:
    """On this plant the main fit's rigid body is off: its Coulomb-viscous model takes the drive the gears
    lose (K_lm 0.15) as a heavier joint (measured: J 1.17 x, m g l 1.15 x the truth, about 1 / (1 - K_lm)),
    and b 85 % low. The richer terms on that rigid body cannot undo it, so they explain the held-out data
    less well than on the true one (above: within half a tick); still within a tick, and better than the
    Coulomb-viscous model by the rule's margin (measured: 1.06 vs 1.48 mrad)."""
    assert choice.chosen == "stribeck-load"
    assert choice.held_out_rich <= 0.9 * choice.held_out_cv
    assert choice.held_out_rich < TICK
