"""Theorem 3.2's law (10) with the integral k_i (hil.laws.control.TBGLinear, issue 22): u = (10) - z,
z' = k_i eps_1 by explicit Euler, frozen past t_f inside hold_band, stopped outward while saturated, and
[k_i, K_f] Hurwitz. Each property against a closed form written here, not the law's own arithmetic."""

from __future__ import annotations

import numpy as np
import pytest

from hil.laws.control import TBGLinear
from hil.laws.tbg import tbg_optimal

K_F = (150.0, 3.0)
K_I = 350.0
E_I = np.array([-np.pi, 0.0])
DT = 1e-3


def _pair(hold_band: float = 0.0) -> tuple[TBGLinear, TBGLinear]:
    """The law with the integral and the paper's (10) on the same TBG (tau_s 3 s from t_i 0)."""
    tbg = tbg_optimal(2, 3.0, 8, t_i=0.0)
    return TBGLinear(tbg, K_F, E_I, k_i=K_I, hold_band=hold_band), TBGLinear(tbg, K_F, E_I)


def test_the_integral_of_a_constant_tracking_error_is_k_i_c_t() -> None:
    """A constant tracking error eps = [c, 0] from t = 0: the integral law's u is (10)'s minus
    z = k_i c k dt after k steps (Euler of a constant is exact), and the paper's (10) has no such term."""
    law, paper = _pair()
    c = 0.01
    for k in range(2000):  # to 2 s, inside the move
        t = k * DT
        e = paper.reference(t)[0] + np.array([c, 0.0])
        u, u10 = float(law.step(t, e)), float(paper.step(t, e))
        assert u == pytest.approx(u10 - K_I * c * k * DT, rel=1e-12, abs=1e-12)
    assert law.z == pytest.approx(K_I * c * 1999 * DT, rel=1e-12)


def test_the_integral_is_frozen_past_t_f_inside_the_hold_band_only() -> None:
    """Past t_f (reference 0): |e_1| below hold_band keeps z; above it z integrates again at k_i e_1."""
    band = 0.0037
    law, _ = _pair(hold_band=band)
    law.step(0.0, E_I.copy())
    law.step(DT, E_I.copy())  # one step in the move: z = k_i eps_1 dt, eps_1 = 0 on the reference
    z0 = law.z
    t = 3.5
    for k in range(100):
        law.step(t + k * DT, np.array([0.9 * band, 0.0]))
    assert law.z == z0  # 100 steps at e_1 = 0.9 hold_band: not integrated
    # the first step after the last frozen one integrates (t - t_prev) = dt at e_1 = 2 band
    law.step(t + 100 * DT, np.array([2 * band, 0.0]))
    assert law.z == pytest.approx(z0 + K_I * 2 * band * DT, rel=1e-12)


def test_a_saturated_actuator_stops_the_integral_growing_into_the_saturation() -> None:
    """windup = +1 (u saturated upward): eps_1 < 0 would lower z and raise u further, so z stays; eps_1 > 0
    lowers u, so z integrates."""
    law, paper = _pair()
    law.step(0.0, paper.reference(0.0)[0])
    law.windup = 1.0
    law.step(DT, paper.reference(DT)[0] + np.array([-0.02, 0.0]))
    assert law.z == 0.0
    law.step(2 * DT, paper.reference(2 * DT)[0] + np.array([0.02, 0.0]))
    assert law.z == pytest.approx(K_I * 0.02 * DT, rel=1e-12)


@pytest.mark.parametrize(("k_i", "ok"), [(449.0, True), (451.0, False), (600.0, False)])
def test_k_i_must_keep_the_chain_with_the_integral_hurwitz(k_i: float, ok: bool) -> None:
    """s^3 + K_f[1] s^2 + K_f[0] s + k_i is Hurwitz iff K_f[1] K_f[0] > k_i (Routh, all > 0): 450 here."""
    assert (K_F[1] * K_F[0] > k_i) == ok
    tbg = tbg_optimal(2, 3.0, 8, t_i=0.0)
    if ok:
        TBGLinear(tbg, K_F, E_I, k_i=k_i)
    else:
        with pytest.raises(ValueError, match=r"k_i = .*lower k_i \(n = 2: k_i < K_f\[0\] K_f\[1\] = 450\)"):
            TBGLinear(tbg, K_F, E_I, k_i=k_i)


def test_reset_clears_the_integral_and_k_i_0_is_the_paper_s_law() -> None:
    law, paper = _pair()
    e = paper.reference(0.5)[0] + np.array([0.01, 0.0])
    law.step(0.0, e)
    law.step(0.5, e)
    assert law.z != 0.0
    law.reset()
    assert law.z == 0.0 and float(law.step(0.5, e)) == float(paper.step(0.5, e))
