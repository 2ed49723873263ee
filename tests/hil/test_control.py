"""Control laws: predefined-time convergence (Theorem 3.2, 3.3), gain checks, batch = single."""

from pathlib import Path

import numpy as np
import pytest

from hil.config.simulate import build_law, load_simulation
from hil.laws.control import (
    Sampling,
    TBGLemma,
    TBGLinear,
    TBGSuperTwisting,
    check_hurwitz,
    closed_loop_poles,
    gains_from_poles,
)
from hil.laws.tbg import tbg_optimal, tbg_poly
from hil.models.disturbances import Constant, Expression
from hil.offline.chains import simulate_chain

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def _random_e_i(n: int, count: int, max_norm: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    e = rng.normal(size=(count, n))
    e *= (rng.uniform(0.0, max_norm, count) / np.linalg.norm(e, axis=1))[:, None]
    e[0] *= max_norm / np.linalg.norm(e[0])  # the largest norm is always in the batch
    return e


@pytest.mark.parametrize("n", range(1, 7))
@pytest.mark.parametrize(("method", "plant"), [("euler", "euler"), ("rk4", "zoh")])
def test_theorem_3_2_predefined_time(n: int, method: str, plant: str) -> None:
    """Theorem 3.2 at dt = 0.5 ms, sampled for its plant (`Sampling`): on the forward-Euler chain (the
    paper's method) and on the exact chain under a zero-order hold, ||e(t_f)|| <= 1e-2 and it stays
    there, for random e_i with norms up to 1e3 and n = 1..6."""
    e_i = _random_e_i(n, 40, 1e3, seed=n)
    law = TBGLinear(tbg_poly(n, 6.0), gains_from_poles(np.full(n, -5.0)), e_i, Sampling(5e-4, plant))
    res = simulate_chain(law, e_i, 9.0, dt=5e-4, method=method)
    assert res.error_at_tf.max() <= 1e-2
    assert np.nanmax(res.settling_time) <= 6.0 + 5e-4  # from t_f on, ||e|| < 1e-2 to the end


@pytest.mark.parametrize("n", range(1, 7))
def test_theorem_3_2_naively_sampled_on_euler(n: int) -> None:
    """The continuous law sampled naively (no `Sampling`) on the Euler chain, for ||e_i|| up to 1."""
    e_i = _random_e_i(n, 40, 1.0, seed=10 + n)
    law = TBGLinear(tbg_poly(n, 6.0), gains_from_poles(np.full(n, -20.0)), e_i)
    res = simulate_chain(law, e_i, 9.0, dt=5e-4, method="euler")
    assert res.error_at_tf.max() <= 1e-2
    assert np.nanmax(res.settling_time) <= 6.0 + 5e-4


def test_naive_sampling_loses_order_dt_times_e_i() -> None:
    """Why `Sampling` exists: sampled naively, the Euler chain misses t_f by O(dt ||e_i||)."""
    e_i = _random_e_i(3, 10, 1e3, seed=3)
    K_f = gains_from_poles(np.full(3, -5.0))
    naive = simulate_chain(TBGLinear(tbg_poly(3, 6.0), K_f, e_i), e_i, 6.0, method="euler")
    sampled = simulate_chain(
        TBGLinear(tbg_poly(3, 6.0), K_f, e_i, Sampling(5e-4, "euler")), e_i, 6.0, method="euler"
    )
    assert naive.error_at_tf.max() > 1e-2 > 100 * sampled.error_at_tf.max()


def test_sampling_shifts_and_bad_values() -> None:
    np.testing.assert_allclose(Sampling(1e-3, "euler").shifts(3), [0, 5e-4, 1e-3, 1.5e-3])
    np.testing.assert_allclose(Sampling(1e-3, "zoh").shifts(2), [0, 0, 5e-4])
    for bad in (dict(dt=0.0), dict(dt=1e-3, plant="tustin")):
        with pytest.raises(ValueError):
            Sampling(**bad)


def test_fig1_setup_settles_between_5_5_and_6_seconds() -> None:
    x1 = np.linspace(0.0, 100.0, 101)
    e0 = np.stack([x1, np.full_like(x1, 0.5)], axis=1)
    res = simulate_chain(TBGLinear(tbg_poly(2, 6.0), [2.0, 3.0], e0), e0, 20.0, dt=5e-4)
    assert np.all((res.settling_time >= 5.5) & (res.settling_time <= 6.0))


def test_third_order_config_settles_by_6_s_despite_disturbance_and_wrong_e_i() -> None:
    cfg = load_simulation(CONFIGS / "third_order.toml")
    law = build_law(cfg)
    assert isinstance(law, TBGSuperTwisting)
    res = simulate_chain(law, np.array(cfg.simulation.x0), 15.0, disturbance=Expression("2*(1 + sin(2*t))"))
    assert res.settling_time[0] <= 6.0
    assert res.final_error[0] < 1e-2


def test_super_twisting_rejects_a_disturbance_the_linear_law_does_not() -> None:
    tbg = tbg_optimal(2, 3.0, 8)
    e_i = np.array([1.0, 0.0])
    st = simulate_chain(TBGSuperTwisting(tbg, 5.0, 3.0, [2.0], e_i), e_i, 8.0, disturbance=Constant(1.5))
    lin = simulate_chain(TBGLinear(tbg, [2.0, 3.0], e_i), e_i, 8.0, disturbance=Constant(1.5))
    assert st.final_error[0] < 1e-3
    assert lin.final_error[0] > 0.5  # a constant disturbance leaves the linear law an offset of 1.5/2


def test_super_twisting_order_one() -> None:
    tbg = tbg_poly(1, 2.0)
    e0 = np.array([[3.0], [-7.0]])
    res = simulate_chain(TBGSuperTwisting(tbg, 4.0, 2.0, [], e0), e0, 4.0, disturbance=Constant(0.8))
    assert np.all(res.settling_time <= 2.0 + 1e-3)


def test_batch_equals_single_runs() -> None:
    tbg = tbg_optimal(2, 3.0, 8)
    e0 = np.array([[1.0, 0.0], [-2.0, 0.5], [0.3, -4.0]])
    batch = simulate_chain(TBGSuperTwisting(tbg, 5.0, 3.0, [2.0], e0), e0, 5.0, store_every=7)
    for b in range(3):
        one = simulate_chain(TBGSuperTwisting(tbg, 5.0, 3.0, [2.0], e0[b]), e0[b], 5.0, store_every=7)
        np.testing.assert_allclose(batch.e[:, b], one.e[:, 0], rtol=0, atol=1e-12)


def test_reference_is_the_nominal_closed_loop_solution() -> None:
    """Lemma 3.1 / (8): without disturbance and with e(t_i) = e_i, the state follows H(t) e_i."""
    tbg = tbg_optimal(3, 2.0, 10)
    e_i = np.array([1.0, -0.5, 0.2])
    law = TBGLinear(tbg, gains_from_poles([-2, -3, -4]), e_i)
    res = simulate_chain(law, e_i, 2.0, dt=1e-4, method="rk4", store_every=10)
    ref = np.array([law.reference(t)[0] for t in res.t])
    # the controller is sampled (zero-order hold at dt = 1e-4): e_n lags by about dt/2 max|du/dt| ~ 2e-4 here,
    # while the states themselves are of order 1
    np.testing.assert_allclose(res.e[:, 0, :], ref, atol=3e-4)
    assert np.abs(res.e[-1, 0, :]).max() < 1e-3


def test_lemma_3_1_converges_and_switches_to_regulation_near_t_f() -> None:
    tbg = tbg_poly(2, 3.0)
    law = TBGLemma(tbg, [2.0, 3.0])
    assert law.gain(0.5) is not None and law.gain(3.0) is None
    assert law.gain(3.0 - 1e-4) is None  # cond(H) explodes as H -> 0
    res = simulate_chain(law, [[2.0, -1.0]], 6.0, dt=5e-4)
    assert res.error_at_tf[0] < 1e-2


@pytest.mark.parametrize("K", [[-1.0, 3.0], [2.0, 0.0], [1.0, -1.0]])
def test_non_hurwitz_gains_are_refused_with_the_fix(K) -> None:
    with pytest.raises(ValueError, match=r"not stabilizing.*gains_from_poles"):
        TBGLinear(tbg_poly(2, 1.0), K, [1.0, 0.0])


def test_gains_from_poles() -> None:
    np.testing.assert_allclose(gains_from_poles([-1, -2]), [2, 3])
    K = gains_from_poles([-1 + 2j, -1 - 2j, -3])
    np.testing.assert_allclose(np.sort_complex(closed_loop_poles(K)), np.sort_complex([-1 + 2j, -1 - 2j, -3]))
    with pytest.raises(ValueError, match="conjugates"):
        gains_from_poles([-1 + 2j, -3])
    np.testing.assert_allclose(check_hurwitz([11.0, 1.1]), [11.0, 1.1])  # the paper's pendulum K_f


def test_one_step_accepts_single_and_batch_shapes() -> None:
    law = TBGLinear(tbg_poly(2, 3.0), [2.0, 3.0], [[1.0, 0.0], [2.0, 0.0]])
    u = law.step(1.0, np.zeros((2, 2)))
    assert u.shape == (2,)
    single = TBGLinear(tbg_poly(2, 3.0), [2.0, 3.0], [2.0, 0.0])
    assert float(single.step(1.0, np.zeros(2))) == pytest.approx(u[1])


def test_gains_from_poles_are_the_characteristic_polynomial() -> None:
    """(s + 1)(s + 2) = s^2 + 3 s + 2 gives K = [2, 3]; (s + 1)(s^2 + 2 s + 5) = s^3 + 3 s^2 + 7 s + 5."""
    np.testing.assert_allclose(gains_from_poles([-1.0, -2.0]), [2.0, 3.0], atol=1e-12)
    np.testing.assert_allclose(gains_from_poles([-1.0, -1 + 2j, -1 - 2j]), [5.0, 7.0, 3.0], atol=1e-12)
    empty = gains_from_poles([])
    assert empty.shape == (0,)
    with pytest.raises(ValueError, match="complex poles must come with their conjugates"):
        gains_from_poles([-1 + 1e-6j, -2.0])
    with pytest.raises(ValueError, match=r"^K from poles = \[-2.0, 1.0\] is not stabilizing"):
        gains_from_poles([1.0, -2.0])


@pytest.mark.parametrize(("k1", "k2"), [(0.0, 10.0), (5.0, 0.0), (-1.0, -1.0)])
def test_super_twisting_gains_must_both_be_positive(k1: float, k2: float) -> None:
    with pytest.raises(ValueError, match="the super-twisting gains must both be > 0"):
        TBGSuperTwisting(tbg_poly(2, 3.0), k1, k2, [6.0], np.array([-1.0, 0.0]))


def test_super_twisting_needs_n_minus_1_surface_gains() -> None:
    with pytest.raises(ValueError, match=r"K_fr has 2 gains; for order n = 2 it needs n - 1 = 1"):
        TBGSuperTwisting(tbg_poly(2, 3.0), 5.0, 10.0, [6.0, 1.0], np.array([-1.0, 0.0]))
    with pytest.raises(ValueError, match="K_fr"):
        TBGSuperTwisting(tbg_poly(2, 3.0), 5.0, 10.0, [-6.0], np.array([-1.0, 0.0]))  # not Hurwitz
