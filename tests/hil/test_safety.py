"""The feasibility search at its edges (a demand exactly at the margin, the 600 s give-up, a minimum a hair
above the 0.01 s grid) and the one-line refusal users read. The demand is checked against one written out
here apart from hil.controllers.feasibility, as in tests/hil/test_loop_safety.py: the TBG reference
(tests/hil/test_tbg.py
checks it), J v + b dq + m g l sin q (paper (27)) and the motor equation with the datasheet constants.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hil.config.app import load_config, with_overrides
from hil.controllers.feasibility import Feasibility, check_feasibility, infeasible_text, reference_demand
from hil.wiring.experiment import TBGCache
from tests.hil.test_loop_safety import HANGING, MODEL, MOTOR, TBGS

# Prop. 3.4's closed-form polynomial TBG: its demand is smooth in tau_s down to 1e-12 (the optimal TBG's
# QP solve is not, at that scale), which the hair-above-the-grid case needs.
POLY = TBGCache(with_overrides(load_config(None), tbg={"kind": "poly"}))


def _independent_peak_duty(tau_s: float, tbgs: TBGCache = TBGS, voltage: float = 12.0) -> float:
    """Peak |duty| of the move hanging -> upright in tau_s: d = (tau + k_t k_e / R dq) / (k_t / R V) with
    tau = J v + b dq + m g l sin q along the reference, k_t 1.79, k_e 2.08, R 8.6."""
    tbg = tbgs(tau_s)
    t = np.linspace(tbg.t_i, tbg.t_f, 801)
    e, v = tbg.reference(t, HANGING)
    q, dq = math.pi + e[:, 0], e[:, 1]
    m, l = MODEL, MODEL.length
    tau = (m.mass * l**2 + m.rotor_inertia) * v + m.damping * l**2 * dq + m.mass * m.gravity * l * np.sin(q)
    return float(np.max(np.abs((tau + 1.79 * 2.08 / 8.6 * dq) / (1.79 / 8.6 * voltage))))


def _check(tau_s: float, margin: float, tbgs: TBGCache = TBGS) -> Feasibility:
    return check_feasibility(tbgs, tau_s, HANGING, math.pi, MODEL, MOTOR, 12.0, margin)


def test_a_plan_needing_exactly_the_margin_is_feasible_and_is_its_own_minimum() -> None:
    """The bound is inclusive (feasible: peak_duty <= margin): at margin = the move's own peak duty the
    move is feasible, and nothing 0.01 s faster is."""
    margin = reference_demand(TBGS(3.0), HANGING, math.pi, MODEL, MOTOR, 12.0)[1]
    assert margin == pytest.approx(_independent_peak_duty(3.0), rel=1e-9)
    f = _check(3.0, margin)
    assert f.feasible and f.peak_duty == margin
    assert f.min_tau_s == 3.0
    assert _independent_peak_duty(2.99) > margin


def test_the_search_for_a_slower_move_gives_up_at_600_s() -> None:
    """From tau_s = 300 s the doubling reaches 600 s exactly and stops: a move that needs 750 s has no
    feasible tau_s; one that needs 550.005 s is found, on the 0.01 s grid."""
    slow = _independent_peak_duty(750.0)
    assert _independent_peak_duty(600.0) > slow  # 600 s is not enough, 750 s is
    f = _check(300.0, slow)
    assert not f.feasible and f.min_tau_s is None
    found = _check(300.0, _independent_peak_duty(550.005))
    assert not found.feasible and found.min_tau_s == 550.01
    assert _independent_peak_duty(550.01) <= _independent_peak_duty(550.005) < _independent_peak_duty(550.0)


def test_the_smallest_feasible_tau_s_stays_feasible_when_the_minimum_is_a_hair_above_the_grid() -> None:
    """The true minimum 2 s + 5 ps: the grid point below it, 2.00 s, is infeasible (by 1e-12 of duty), so
    the answer is 2.01 s, not the 2.00 s that rounding 2 s + 5 ps to the nearest grid point would give."""
    tau0 = 2.0 + 5e-12
    margin = reference_demand(POLY(tau0), HANGING, math.pi, MODEL, MOTOR, 12.0)[1]
    assert margin == pytest.approx(_independent_peak_duty(tau0, POLY), rel=1e-12)
    assert _independent_peak_duty(2.0, POLY) > margin >= _independent_peak_duty(2.01, POLY)
    f = _check(tau0, margin, POLY)
    assert f.feasible and f.min_tau_s == 2.01


@pytest.mark.parametrize(
    ("voltage", "margin", "tau_s"),
    [
        (9.0, 0.8, 3.0),
        (9.0, 0.8, 1.615),  # just short of its minimum, 1.62 s
        (9.7, 0.8, 0.3),
        (9.2, 0.7, 0.3),
        (11.1, 0.9, 3.0),
        (12.0, 0.8, 1.175),  # just short of its minimum, 1.18 s
        (12.0, 0.8, 0.3),
    ],
)
def test_the_smallest_feasible_tau_s_is_the_smallest_feasible_grid_point(
    voltage: float, margin: float, tau_s: float
) -> None:
    """min_tau_s fits the margin and 0.01 s less does not, from a much too short tau_s, from a feasible one,
    and from one just short of the minimum.
    (A bug found by mutation testing: the bisection in seconds, stopped at 5 ms and rounded up, reported
    e.g. 1.63 s at 9 V and margin 0.8, where 1.62 s needs 79.9 % duty: in 34 of 148 such cases.)"""
    f = check_feasibility(TBGS, tau_s, HANGING, math.pi, MODEL, MOTOR, voltage, margin)
    assert f.min_tau_s is not None
    fits = _independent_peak_duty(f.min_tau_s, voltage=voltage)
    assert fits <= margin < _independent_peak_duty(round(f.min_tau_s - 0.01, 2), voltage=voltage)


def _feasibility(min_tau_s: float | None) -> Feasibility:
    return Feasibility(
        tau_s=0.3,
        peak_torque=1.5,
        peak_duty=0.912,
        capability=2.4977,
        voltage=11.1,
        margin=0.8,
        feasible=False,
        min_tau_s=min_tau_s,
    )


def test_the_refusal_names_the_demand_the_limit_and_the_smallest_feasible_tau_s() -> None:
    text = infeasible_text(_feasibility(1.2), "joint 1: move to 3.1416 rad", 0.3, "none")
    assert text == (
        "joint 1: move to 3.1416 rad in tau_s = 0.3 s needs 91.2 % duty (peak 1.500 N m of 2.50 N m) but the "
        "limit is 80 % at 11.1 V; smallest feasible tau_s: 1.20 s"
    )


def test_the_refusal_gives_the_hint_when_no_tau_s_is_feasible() -> None:
    text = infeasible_text(_feasibility(None), "move", 3.0, "none (the load is beyond the servo)")
    assert text.endswith("at 11.1 V; smallest feasible tau_s: none (the load is beyond the servo)")
    assert text.startswith("move in tau_s = 3 s needs 91.2 % duty")


def test_the_refusal_of_a_real_plan_states_its_independent_demand() -> None:
    f = _check(0.3, 0.8)
    assert not f.feasible and f.min_tau_s is not None
    text = infeasible_text(f, "move", 0.3, "none")
    need = f"{_independent_peak_duty(0.3) * 100:.1f} % duty"
    assert f"needs {need} " in text and "limit is 80 % at 12.0 V" in text
    assert text.endswith(f"smallest feasible tau_s: {f.min_tau_s:.2f} s")
