"""The super-twisting law's demand schedule and hold hand-over (hil.laws.control.TBGSuperTwisting), against
the formulas of its docstring written out here."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hil.laws.control import TBGSuperTwisting
from hil.laws.tbg import tbg_poly

K1, K2, KFR, BAND, KH, FLOOR = 20.0, 70.0, 6.0, 4.4e-3, np.array([40.0, 12.0]), 0.3


def _law(**kw: object) -> TBGSuperTwisting:
    tbg = tbg_poly(2, 1.0)
    args = {"hold_band": BAND, "K_hold": KH, "floor": FLOOR, **kw}
    return TBGSuperTwisting(tbg, K1, K2, [KFR], [-1.0, 0.0], None, **args)  # type: ignore[arg-type]


def _sta(e: np.ndarray, v: float, sigma: float) -> float:
    s = KFR * e[0] + e[1]
    return -KFR * e[1] - K1 * math.sqrt(sigma) * math.sqrt(abs(s)) * math.copysign(1.0, s) + v


def test_inside_the_band_after_t_f_the_law_is_the_linear_regulation_with_no_integral() -> None:
    law = _law()
    e = np.array([0.002, -0.004])  # |e1| < band, |s| = 0.008 < K_fr band = 0.0264
    for k in range(5):
        u = float(law.step(1.0 + k * 1e-3, e))
        assert u == pytest.approx(-(KH @ e), abs=1e-15)
    assert float(law.v) == 0.0


def test_hysteresis_keeps_the_hold_to_twice_the_band_then_the_super_twisting_law_resumes() -> None:
    law = _law()
    law.step(1.0, np.array([0.001, 0.0]))  # enters the hold
    e_mid = np.array([1.8 * BAND, 0.0])
    assert float(law.step(1.001, e_mid)) == pytest.approx(-(KH @ e_mid))  # still held
    e_out = np.array([2.2 * BAND, 0.0])
    u = float(law.step(1.002, e_out))
    assert u == pytest.approx(_sta(e_out, 0.0, FLOOR))  # out: (12) with the floor gains, v from 0
    u2 = float(law.step(1.003, e_out))  # v' = -k2 floor sign(s)
    assert u2 == pytest.approx(_sta(e_out, -K2 * FLOOR * 1e-3, FLOOR))


def test_a_state_outside_the_band_is_never_held() -> None:
    law = _law()
    e = np.array([0.002, 0.05])  # |e1| inside but moving: |s| = 0.062 > 0.0264
    assert float(law.step(1.0, e)) == pytest.approx(_sta(e, 0.0, FLOOR))


def test_the_schedule_is_one_at_the_peak_demand_and_the_floor_at_rest() -> None:
    law = _law()
    tbg = tbg_poly(2, 1.0)
    t = np.linspace(0.0, 1.0, 20001)
    ref, u_ff = tbg.reference(t, np.array([-1.0, 0.0]))
    dmax, umax = np.abs(ref[:, 1]).max(), np.abs(u_ff).max()
    sig = [float(law.schedule(np.array([*ref[i], u_ff[i]]))) for i in range(0, t.size, 500)]
    expect = [max(FLOOR, 0.5 * (abs(ref[i, 1]) / dmax + abs(u_ff[i]) / umax)) for i in range(0, t.size, 500)]
    assert sig == pytest.approx(expect, rel=1e-3)
    assert max(sig) <= 1.0 + 1e-3 and min(sig) == FLOOR


def test_defaults_are_the_papers_law() -> None:
    tbg = tbg_poly(2, 1.0)
    a = TBGSuperTwisting(tbg, K1, K2, [KFR], [-1.0, 0.0])
    rng = np.random.default_rng(3)
    v = 0.0
    s_prev = 0.0
    for k in range(1500):  # through t_f = 1 s and beyond
        t = k * 1e-3
        e = rng.normal(0.0, 0.01, 2)
        if k:
            v -= K2 * math.copysign(1.0, s_prev) * 1e-3 if s_prev else 0.0
        ref, u_ff = tbg.reference(t, np.array([-1.0, 0.0]))
        eps = e - ref
        s = KFR * eps[0] + eps[1]
        s_prev = s
        want = u_ff - KFR * eps[1] - K1 * math.sqrt(abs(s)) * np.sign(s) + v
        assert float(a.step(t, e)) == pytest.approx(float(want), abs=1e-9)


@pytest.mark.parametrize(("kw", "msg"), [({"hold_band": -1.0}, "hold_band"), ({"floor": 0.0}, "floor"),
                                         ({"K_hold": None}, "K_hold")])  # fmt: skip
def test_bad_hold_parameters_are_refused(kw: dict[str, object], msg: str) -> None:
    with pytest.raises(ValueError, match=msg):
        _law(**kw)
