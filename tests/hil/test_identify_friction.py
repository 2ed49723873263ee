"""The fit's Coulomb friction is the gears' (issue 24, item 3: the common bias of docs/identify_coverage.md).

The record here comes from an independent integration of a pendulum on a servo with exact Coulomb friction:
scipy's solve_ivp of the smooth equation with the friction's sign fixed, an event at every zero of the
speed, and there the stick-or-reverse decision written out in this file (stuck while |net torque| <= c).
That is what geared servos do and what the emulator does (sim_backend.stepper), and it is what the fit
must model: the old fit's smoothed sign, c tanh(dq / (LSB / 2)) stepped at 1 ms, fitted the Coulomb
friction 1 % high and the viscous term 2 % low on this record read exactly (the direction of the bias
on every emulated truth).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hil.identify.experiments import Trace
from hil.identify.fit import fit_model

TICK = 2 * math.pi / 4096
LSB = 0.229 * 2 * math.pi / 60
V = 12.0
M, L, G = 0.13, 0.2, 9.81
TRUTH = {
    "J": 1.0e-7 * 193.0**2 + M * L**2,  # reflected rotor + bob [kg m^2]
    "b": 0.005 + 0.09 * L**2,  # gear viscous + drag at the joint [N m s/rad]
    "k_e": 2.3,
    "coulomb": 0.04,
    "mgl": M * G * L,
    "mount": 0.0,
}
A = 1.79 / 8.6  # k_t / R [N m/V], the anchor


def _piece(
    x: tuple[float, float], duty: float | None, t_eval: np.ndarray, t0: float, t_end: float
) -> tuple[np.ndarray, np.ndarray, tuple[float, float]]:
    """theta, omega at t_eval over one piece of held duty (None: bridge open) from x at t0 to t_end, with
    the friction's sign switched, or the joint stuck, at each zero of the speed; and the state at t_end."""
    t = TRUTH
    u = 0.0 if duty is None else A * duty * V
    damp = t["b"] + (0.0 if duty is None else A * t["k_e"])
    th_out, om_out = np.full(t_eval.size, np.nan), np.full(t_eval.size, np.nan)
    th, om, now = x[0], x[1], t0

    def net(th: float, om: float) -> float:
        return u - damp * om - t["mgl"] * math.sin(th - t["mount"])

    while now < t_end:
        s = math.copysign(1.0, om) if om != 0.0 else 0.0
        if s == 0.0:
            n = net(th, 0.0)
            if abs(n) <= t["coulomb"]:  # stuck for the rest of the piece (the duty is held)
                inside = t_eval >= now
                th_out[inside], om_out[inside] = th, 0.0
                break
            s = math.copysign(1.0, n)

        def rhs(_t: float, y: np.ndarray, s: float = s) -> list[float]:
            return [y[1], (net(y[0], y[1]) - t["coulomb"] * s) / t["J"]]

        def stop(_t: float, y: np.ndarray) -> float:
            return y[1]

        stop.terminal, stop.direction = True, -s  # the speed falls to zero from the side it moves on
        sol = solve_ivp(rhs, (now, t_end), [th, om], method="DOP853", rtol=1e-11, atol=1e-13,
                        events=stop, dense_output=True)  # fmt: skip
        t_stop = float(sol.t_events[0][0]) if sol.t_events[0].size else t_end
        inside = (t_eval >= now) & (t_eval <= t_stop)
        y = sol.sol(t_eval[inside])
        th_out[inside], om_out[inside] = y[0], y[1]
        th, om, now = float(sol.sol(t_stop)[0]), 0.0 if t_stop < t_end else float(sol.y[1, -1]), t_stop
    return th_out, om_out, (th, om)


def _record(pieces: list[tuple[float | None, float]], x0: tuple[float, float], kind: str) -> Trace:
    """The pieces (duty, duration) sampled at 1 kHz, exactly (no quantization)."""
    x, t0, ts, duty, th, om = x0, 0.0, [], [], [], []
    for d, dur in pieces:
        t_eval = t0 + np.arange(round(dur / 1e-3)) * 1e-3
        th_k, om_k, x = _piece(x, d, t_eval, t0, t0 + dur)
        ts.append(t_eval)
        th.append(th_k)
        om.append(om_k)
        duty.append(np.full(t_eval.size, np.nan if d is None else d))
        t0 += dur
    t = np.concatenate(ts)
    return Trace(
        kind, kind, t, np.concatenate(duty), np.concatenate(th), np.concatenate(om), np.full(t.size, V)
    )


def _read(tr: Trace) -> Trace:
    """As the servo reads: Present Position to the nearest tick, Present Velocity truncated toward zero to
    the 0.229 rpm unit."""
    return dataclasses.replace(
        tr, theta=np.round(tr.theta / TICK) * TICK, dtheta=np.trunc(tr.dtheta / LSB) * LSB
    )


GUESS = {"J": 0.007, "b": 0.02, "k_e": 2.0, "coulomb": 0.02, "mgl": 0.2, "mount": 0.05, "a": A}


@pytest.fixture(scope="module")
def exact() -> list[Trace]:
    return [
        _record([(None, 3.0)], (1.1, 0.0), "swing"),
        _record([(None, 3.0)], (-0.9, 0.0), "swing"),
        _record([(None, 3.0)], (0.6, 0.0), "swing"),
        _record([(0.28, 2.0), (-0.28, 2.0), (0.12, 1.0)], (0.0, 0.0), "rotation"),
    ]


def test_the_record_sticks_and_reverses_as_coulomb_friction_does(exact: list[Trace]) -> None:
    """The generator itself: every free swing ends stuck, exactly, where gravity is within the friction;
    the rotation's speed changes sign."""
    for tr in exact[:3]:
        assert np.ptp(tr.theta[-200:]) == 0.0 and np.all(tr.dtheta[-200:] == 0.0)
        assert TRUTH["mgl"] * abs(math.sin(tr.theta[-1])) <= TRUTH["coulomb"]
    assert (exact[3].dtheta > 0).any() and (exact[3].dtheta < 0).any()


def test_noise_free_the_fit_is_the_plant(exact: list[Trace]) -> None:
    """Exact readings: the fit's model must be the plant's, to 0.02 % (it is within 0.002 %). The old fit's
    smoothed sign had Coulomb +0.96 %, the viscous term -1.97 %, k_e -0.03 % and J -0.04 % here."""
    fit = fit_model(exact, False, GUESS, ("a",), 1e-3)
    for name in ("J", "b", "k_e", "coulomb", "mgl"):
        assert fit.params[name] == pytest.approx(TRUTH[name], rel=2e-4), name
    assert abs(fit.params["mount"]) < 1e-5


def test_quantized_the_friction_lies_inside_its_interval(exact: list[Trace]) -> None:
    """Read through the servo's quantization: within a few tenths of a percent, inside the 95 % interval
    (Coulomb +0.2 %, the viscous term -0.35 % here; the old fit +0.43 % and -0.84 %)."""
    fit = fit_model([_read(tr) for tr in exact], True, GUESS, ("a",), 1e-3)
    for name, tol in (("coulomb", 0.006), ("b", 0.012), ("J", 0.003), ("k_e", 0.002), ("mgl", 0.003)):
        assert fit.params[name] == pytest.approx(TRUTH[name], rel=tol), name
    for name in ("coulomb", "b"):
        assert abs(fit.params[name] - TRUTH[name]) <= 1.96 * fit.sd(name), name
    assert 0.3 < fit.s2 < 3.0
