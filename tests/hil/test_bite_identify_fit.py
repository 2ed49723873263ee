"""hil.identify.fit's pieces, each against a computation written here (issue 28, round 6).

- `simulate`: the joint model of the fit (J ddq = a (d V - k_e dq) - b dq - c sign(dq) - m g l sin(q -
  mount), the drive and its back-EMF gone with the bridge open) integrated here by scipy's DOP853, one
  sample interval at a time with the duty held, the Coulomb friction's stops found by an event and the
  stick / slide rule applied there: driven, open, a step of twice the period, a start from rest that
  slides, one that sticks, and a reversal against the drive;
- `make_segments`: where the windows start and end (length, missed reads, gaps, rest, the kinds and the
  minimum length), their padding and weights, the speed correction and the supply's forward fill;
- `fit_model`'s parameter mapping: noise-free records (from the same DOP853 integration) give back the
  plant, with each anchor held at its guess, zero variance and the free names in `GLOBALS` order;
- `stiction`: the friction at each breakaway step's end and the bisection's resolution, by hand.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hil.identify.experiments import BreakawayStep, Trace
from hil.identify.fit import (
    GLOBALS,
    Segments,
    corrected_speed,
    fit_model,
    make_segments,
    simulate,
    stiction,
)

TICK = 2 * math.pi / 4096  # Present Position, e-manual MX-28(2.0)
LSB = 0.229 * 2 * math.pi / 60  # Present Velocity, 0.229 rpm
P = {"J": 0.0089, "b": 0.0086, "k_e": 2.3, "coulomb": 0.04, "mgl": 0.255, "a": 0.208, "mount": 0.05}
V = 12.0


def _interval(y: np.ndarray, h: float, duty: float, volts: float, p: dict[str, float]) -> np.ndarray:
    """One sample interval of the model with the duty held (NaN: bridge open), by DOP853; the speed's
    zero is an event, and there the joint sticks while |drive - gravity| <= c, else slides toward it."""
    j, c = p["J"], p["coulomb"]
    open_ = math.isnan(duty)
    drive = 0.0 if open_ else p["a"] * duty * volts
    damp = p["b"] + (0.0 if open_ else p["a"] * p["k_e"])
    t, y = 0.0, np.array(y, dtype=float)
    while t < h:
        net = drive - p["mgl"] * math.sin(y[0] - p["mount"])
        s = math.copysign(1.0, y[1]) if y[1] != 0.0 else (0.0 if abs(net) <= c else math.copysign(1.0, net))
        if s == 0.0:
            return y  # stuck: nothing changes while the torque stays inside the friction
        if y[1] == 0.0:
            y[1] = 1e-15 * s  # leave rest in the direction of the net torque

        def rhs(_t: float, x: np.ndarray, s: float = s) -> list[float]:
            grav = p["mgl"] * math.sin(x[0] - p["mount"])
            return [x[1], (drive - damp * x[1] - c * s - grav) / j]

        def stop(_t: float, x: np.ndarray) -> float:
            return x[1]

        stop.terminal = True  # type: ignore[attr-defined]
        sol = solve_ivp(rhs, (t, h), y, method="DOP853", rtol=1e-12, atol=1e-14, events=stop)
        y, t = sol.y[:, -1].copy(), float(sol.t[-1])
        if sol.status == 1:
            y[1] = 0.0
    return y


def _reference(seg: Segments, s: int, th0: float, om0: float, p: dict[str, float]) -> np.ndarray:
    n_l = seg.duty.shape[1]
    out = np.empty((2, n_l))
    y = np.array([th0, om0])
    for k in range(n_l):
        out[:, k] = y
        y = _interval(y, float(seg.dt[s, k]), float(seg.duty[s, k]), float(seg.volts[s, k]), p)
    return out


def _segments(duty: list[np.ndarray], dt: list[np.ndarray]) -> Segments:
    d, h = np.stack(duty), np.stack(dt)
    z = np.zeros_like(h)
    return Segments(d, np.full(d.shape, V), z, z, z + 1, z + 1, h, tuple((i, 0) for i in range(len(d))))


N_L = 80


@pytest.mark.parametrize(
    ("name", "duty", "dt", "th0", "om0"),
    [
        ("driven", np.full(N_L, 0.25), np.full(N_L, 1e-3), 0.4, 1.5),
        ("open", np.full(N_L, np.nan), np.full(N_L, 1e-3), 1.2, -2.0),
        (
            "late cycles",
            np.r_[np.full(40, -0.2), np.full(40, -0.3)],
            np.r_[np.full(40, 1e-3), np.full(40, 2e-3)],
            -0.3,
            -1.0,
        ),
        ("slides from rest", np.full(N_L, np.nan), np.full(N_L, 1e-3), 1.0, 0.0),
        ("sticks at rest", np.full(N_L, 0.02), np.full(N_L, 1e-3), 0.1, 0.0),
        ("reverses against the drive", np.full(N_L, -0.3), np.full(N_L, 1e-3), 0.2, 0.6),
        ("reverses open", np.full(N_L, np.nan), np.full(N_L, 1e-3), 0.05 + 0.3, 0.6),
    ],
)
def test_simulate_is_the_joint_model_integrated_interval_by_interval(
    name: str, duty: np.ndarray, dt: np.ndarray, th0: float, om0: float
) -> None:
    seg = _segments([duty, -duty], [dt, dt])
    th, om = simulate(P, seg, np.array([th0, -th0 + 2 * P["mount"]]), np.array([om0, -om0]))
    # RK4 at 1-2 ms: ~1e-9 rad. A reversal's step is split at its Euler-predicted stop (fit.simulate's
    # docstring), not the true one: measured 1.1e-5 rad here; the friction's sign wrong on either side
    # of the stop for one step is 1e-2 rad/s, 5e-4 rad by the end of the segment
    atol = (3e-5, 3e-3) if name.startswith("reverses") else (2e-6, 3e-4)
    for s in (0, 1):  # the mirror image about the mount as the second segment
        ref = _reference(seg, s, [th0, -th0 + 2 * P["mount"]][s], [om0, -om0][s], P)
        np.testing.assert_allclose(th[s], ref[0], atol=atol[0], rtol=0, err_msg=f"{name} theta")
        np.testing.assert_allclose(om[s], ref[1], atol=atol[1], rtol=0, err_msg=f"{name} omega")
    if name == "sticks at rest":
        assert np.all(th[0] == th0) and np.all(om[0] == 0.0)
    if name.startswith("reverses"):
        assert np.sign(om[0, -1]) == -np.sign(om0)  # the case does reverse


def _moving(n: int, kind: str = "swing", period: float = 1e-3, speed: float = 1.0) -> Trace:
    t = np.arange(n) * period
    theta = np.round(speed * t / TICK) * TICK
    return Trace(kind, kind, t, np.full(n, 0.1), theta, np.full(n, speed), np.full(n, V))


def test_windows_are_cut_at_the_length_and_follow_each_other() -> None:
    seg = make_segments([_moving(600)], True, 1e-3, length=250, min_len=40)
    assert seg.origin == ((0, 0), (0, 250), (0, 500))
    assert seg.duty.shape == (3, 250)
    assert np.count_nonzero(seg.w_theta, axis=1).tolist() == [250, 250, 100]
    # the last window is padded with its last sample and weight 0, its steps with the period
    assert np.all(seg.theta[2, 100:] == seg.theta[2, 99])
    assert np.all(seg.w_omega[2, 100:] == 0.0) and np.all(seg.dt[2] == pytest.approx(1e-3))
    np.testing.assert_array_equal(seg.theta[1, :10], _moving(600).theta[250:260])


def test_a_missed_read_a_gap_and_a_stop_end_a_window() -> None:
    tr = _moving(700)
    theta, t, v = tr.theta.copy(), tr.t.copy(), tr.dtheta.copy()
    theta[100] = np.nan  # a missed read
    t[301:] += 0.05  # 50 periods of nothing after sample 300
    v[480:560], theta[480:560] = 0.0, theta[480]  # at rest, stuck: stiction acts there
    gapped = Trace("swing", "swing", t, tr.duty, theta, v, tr.voltage)
    seg = make_segments([gapped], False, 1e-3, length=250, min_len=40)
    starts = [k for _i, k in seg.origin]
    n_fit = np.count_nonzero(seg.w_theta, axis=1).tolist()
    # [0, 100) | 101..300 (the gap follows 300) | 301 up to where the rest begins: a sample is at rest
    # when the 31 around it read zero speed within a tick, i.e. 480 + 15 .. 559 - 15 | from 545 on
    assert starts == [0, 101, 301, 545]
    assert n_fit == [100, 200, 495 - 301, 700 - 545]


def _with(tr: Trace, v: np.ndarray, theta: np.ndarray) -> Trace:
    return Trace(tr.name, tr.kind, tr.t, tr.duty, theta, v, tr.voltage)


def test_rest_is_31_zero_readings_within_a_tick_and_nothing_else() -> None:
    tr = _moving(200)
    # from the first sample: one moving reading, then 30 zero ones (one short of a rest window)
    v, theta = tr.dtheta.copy(), tr.theta.copy()
    v[1:31], theta[1:31] = 0.0, theta[1]
    seg = make_segments([_with(tr, v, theta)], True, 1e-3, 250, 40)
    assert seg.origin == ((0, 0),) and np.count_nonzero(seg.w_theta) == 200
    # zero readings while the angle creeps a tick every 10 samples (truncation below 1 LSB): moving
    v, theta = tr.dtheta.copy(), tr.theta.copy()
    v[50:130] = 0.0
    theta[50:130] = theta[50] + np.floor(np.arange(80) / 10) * TICK
    seg = make_segments([_with(tr, v, theta)], True, 1e-3, 250, 40)
    assert seg.origin == ((0, 0),) and np.count_nonzero(seg.w_theta) == 200
    # a missed speed reading inside 40 zero ones: the windows around it are not all zero
    v, theta = tr.dtheta.copy(), tr.theta.copy()
    v[50:90], theta[50:90] = 0.0, theta[50]
    v[70] = np.nan
    seg = make_segments([_with(tr, v, theta)], True, 1e-3, 250, 40)
    assert np.count_nonzero(seg.w_theta) == 200


def test_the_default_window_is_250_samples_and_at_least_40() -> None:
    seg = make_segments([_moving(600), _moving(40, "prbs"), _moving(39, "rotation")], True, 1e-3)
    assert seg.origin == ((0, 0), (0, 250), (0, 500), (1, 0)) and seg.duty.shape == (4, 250)


def test_a_gap_of_20_periods_ends_a_window_and_a_late_cycle_is_a_step_of_its_own_length() -> None:
    # period 0.5 s (exact in binary): the steps compared with 20 periods are exact
    base = _moving(200, period=0.5)
    for gap, cut in ((10.0, True), (9.5, False), (10.25, True)):
        t = base.t.copy()
        t[100:] += gap - 0.5  # the step from sample 99 to 100 is `gap`
        t[150:] += 1.0  # a late cycle: the step from 149 to 150 is 1.5 s, three periods
        seg = make_segments([Trace("swing", "swing", t, base.duty, base.theta, base.dtheta, base.voltage)],
                            True, 0.5, 250, 40)  # fmt: skip
        assert seg.origin == (((0, 0), (0, 100)) if cut else ((0, 0),)), gap
        steps = np.append(np.diff(t), 0.5)
        flat = seg.dt[np.nonzero(seg.w_theta)]
        np.testing.assert_array_equal(flat, steps)  # each sample's own step, the last one a period
        assert seg.dt.shape == seg.duty.shape


def test_only_the_fitted_kinds_of_enough_samples_are_windows() -> None:
    traces = [
        _moving(300, "breakaway"),
        _moving(300, "rest"),
        _moving(39, "prbs"),
        _moving(40, "prbs"),
        _moving(60, "rotation"),
    ]
    seg = make_segments(traces, True, 1e-3, length=250, min_len=40)
    assert seg.origin == ((3, 0), (4, 0))
    with pytest.raises(
        ValueError, match=r"^no moving data to fit: the joint never moved \(check power and the duty bound\)$"
    ):
        make_segments(traces[:3], True, 1e-3, length=250, min_len=40)


def test_weights_speed_correction_and_the_supply_forward_filled() -> None:
    tr = _moving(100, speed=2 * LSB)
    v = tr.dtheta.copy()
    v[50:] = -3 * LSB  # sign change (still moving: the theta ramp keeps it off rest)
    volts = np.full(100, np.nan)
    volts[10], volts[60] = 11.5, 10.8
    seg = make_segments([Trace("swing", "swing", tr.t, tr.duty, tr.theta, v, volts)], True, 1e-3, 250, 40)
    np.testing.assert_allclose(seg.w_theta[0, :100], math.sqrt(12) / TICK)
    np.testing.assert_allclose(seg.w_omega[0, :100], math.sqrt(12) / LSB)
    np.testing.assert_allclose(seg.omega[0, :50], 2.5 * LSB)
    np.testing.assert_allclose(seg.omega[0, 50:100], -3.5 * LSB)
    np.testing.assert_array_equal(seg.volts[0, :100], np.r_[np.full(60, 11.5), np.full(40, 10.8)])
    plain = make_segments([Trace("swing", "swing", tr.t, tr.duty, tr.theta, v, volts)], False, 1e-3, 250, 40)
    np.testing.assert_array_equal(plain.omega[0, :100], v)
    unread = Trace("swing", "swing", tr.t, tr.duty, tr.theta, v, np.full(100, np.nan))
    no_supply = make_segments([unread], True, 1e-3, 250, 40)
    assert np.all(no_supply.volts == 12.0)  # nothing read: the nominal supply


def test_a_truncated_zero_reading_stands_for_the_open_interval_of_one_lsb() -> None:
    v = np.array([0.0, LSB, -2 * LSB])
    om, sd = corrected_speed(v, True)
    np.testing.assert_allclose(om, [0.0, 1.5 * LSB, -2.5 * LSB])
    np.testing.assert_allclose(sd, [LSB / math.sqrt(3), LSB / math.sqrt(12), LSB / math.sqrt(12)])
    om, sd = corrected_speed(v, False)
    np.testing.assert_array_equal(om, v)
    np.testing.assert_allclose(sd, LSB / math.sqrt(12))
    assert om is not v


TRUTH = {"J": 0.0089, "b": 0.0086, "k_e": 2.3, "coulomb": 0.04, "mgl": 0.255, "a": 0.208, "mount": 0.05}


def _exact(duty: float, n: int, th0: float, om0: float, kind: str) -> Trace:
    """A record of the plant TRUTH by the DOP853 reference, read exactly (no quantization)."""
    seg = _segments([np.full(n, duty)], [np.full(n, 1e-3)])
    ref = _reference(seg, 0, th0, om0, TRUTH)
    t = np.arange(n) * 1e-3
    return Trace(kind, kind, t, np.full(n, duty), ref[0], ref[1], np.full(n, V))


@pytest.fixture(scope="module")
def exact() -> list[Trace]:
    return [_exact(np.nan, 300, 1.3, 0.0, "swing"), _exact(0.3, 250, 0.0, 0.5, "rotation"),
            _exact(-0.2, 150, 0.5, 3.0, "prbs")]  # fmt: skip


@pytest.mark.parametrize("free", [("b",), ("J", "mount"), ("k_e", "coulomb"), ("mgl", "a")])
def test_the_free_parameters_are_fitted_and_the_fixed_ones_kept(free: tuple[str, ...]) -> None:
    """A few free at a time (0.2-0.5 s each: the selection's fit test; the two anchors' 6-parameter
    fits below take 4-5 s each)."""
    traces = [_exact(np.nan, 300, 1.3, 0.0, "swing"), _exact(0.3, 250, 0.0, 0.5, "rotation")]
    guess = {k: v * (1.2 if k in free else 1.0) + (0.01 if k == "mount" and k in free else 0.0)
             for k, v in TRUTH.items()}  # fmt: skip
    fixed = tuple(n for n in GLOBALS if n not in free)
    fit = fit_model(traces, False, guess, fixed, 1e-3)
    assert fit.free == free
    for name in fixed:
        assert fit.params[name] == guess[name] and fit.sd(name) == 0.0
    for name in free:
        assert fit.params[name] == pytest.approx(TRUTH[name], rel=1e-6, abs=1e-8), name
    assert fit.cov.shape == fit.cov_iid.shape == (len(free), len(free))
    for i, name in enumerate(free):
        assert fit.sd(name) == pytest.approx(math.sqrt(max(fit.cov[i, i], 0.0)), rel=1e-12)
    # the residuals at the fitted point, by hand from the windows and the fitted initial states
    seg = fit.segments
    th, om = simulate(fit.params, seg, fit.th0, fit.om0)
    r = np.concatenate([((th - seg.theta) * seg.w_theta).ravel(), ((om - seg.omega) * seg.w_omega).ravel()])
    n_res = 2 * 550  # 250 + 50 (padded to 250 with weight 0) + 250 samples, both channels
    assert fit.n_residuals == n_res and len(seg.origin) == 3
    # abs=0: the residuals of noise-free records are tiny, below approx's default absolute tolerance
    assert fit.s2 == pytest.approx(float(r @ r) / (n_res - len(free) - 2 * 3), rel=1e-6, abs=0)
    fitted = seg.w_theta > 0
    assert np.count_nonzero(fitted) == 550
    rms_th = float(np.sqrt(np.mean((th - seg.theta)[fitted] ** 2)))
    rms_om = float(np.sqrt(np.mean((om - seg.omega)[fitted] ** 2)))
    assert fit.rms_theta == pytest.approx(rms_th, rel=1e-9, abs=0)
    assert fit.rms_omega == pytest.approx(rms_om, rel=1e-9, abs=0)
    assert fit.rms_theta < 1e-8
    for s, (i, k) in enumerate(seg.origin):
        assert fit.th0[s] == pytest.approx(traces[i].theta[k], abs=1e-8)
        assert fit.om0[s] == pytest.approx(traces[i].dtheta[k], abs=1e-6)


def test_the_classic_covariance_is_the_dense_jacobians_at_the_optimum() -> None:
    """cov_iid / s2 = (J^T J)^-1 over the globals, J by central differences of the residuals written
    here (every entry, no sparsity pattern): a pattern that leaves out a segment's rows or its initial
    state's columns gives another J, and another interval."""
    traces = [_exact(np.nan, 250, 1.3, 0.0, "swing"), _exact(0.3, 250, 0.0, 0.5, "rotation")]
    free = ("b", "mgl")
    guess = {k: v * (1.1 if k in free else 1.0) for k, v in TRUTH.items()}
    fit = fit_model(traces, False, guess, tuple(n for n in GLOBALS if n not in free), 1e-3)
    seg = fit.segments

    def residuals(z: np.ndarray) -> np.ndarray:
        p = {**fit.params, **dict(zip(free, z[:2], strict=True))}
        th, om = simulate(p, seg, z[2:4], z[4:6])
        return np.concatenate(
            [((th - seg.theta) * seg.w_theta).ravel(), ((om - seg.omega) * seg.w_omega).ravel()]
        )

    z = np.r_[[fit.params[n] for n in free], fit.th0, fit.om0]
    jac = np.empty((residuals(z).size, z.size))
    for i in range(z.size):
        h = 1e-6 * max(abs(z[i]), 1e-2)
        up, dn = z.copy(), z.copy()
        up[i] += h
        dn[i] -= h
        jac[:, i] = (residuals(up) - residuals(dn)) / (2 * h)
    want = np.linalg.inv(jac.T @ jac)[:2, :2]
    # least_squares' own one-sided differences, through the friction's stops: 0.5 % off these
    np.testing.assert_allclose(fit.cov_iid / fit.s2, want, rtol=2e-2)


def test_the_fit_uses_the_speed_correction_it_is_told() -> None:
    traces = [_exact(np.nan, 250, 1.3, 0.0, "swing"), _exact(0.3, 250, 0.0, 0.5, "rotation")]
    fixed = tuple(n for n in GLOBALS if n != "b")
    fit = fit_model(traces, True, dict(TRUTH), fixed, 1e-3)
    np.testing.assert_array_equal(fit.segments.omega, make_segments(traces, True, 1e-3).omega)
    np.testing.assert_array_equal(fit.segments.w_omega, make_segments(traces, True, 1e-3).w_omega)


@pytest.mark.parametrize("anchor", ["a", "mgl"])
def test_noise_free_records_give_back_the_plant_with_the_anchor_held(exact: list[Trace], anchor: str) -> None:
    guess = {k: v * (1.0 if k in (anchor, "mount") else 1.3) for k, v in TRUTH.items()}
    guess["mount"] = 0.0
    fit = fit_model(exact, False, guess, (anchor,), 1e-3)
    assert fit.free == tuple(n for n in GLOBALS if n != anchor)
    assert fit.params[anchor] == TRUTH[anchor] and fit.sd(anchor) == 0.0
    for name, value in TRUTH.items():
        assert fit.params[name] == pytest.approx(value, rel=1e-3, abs=1e-5), name
    assert len(fit.segments.origin) == 4  # 300 = 250 + 50, 250, 150
    assert fit.rms_theta < 1e-5 and fit.rms_omega < 1e-3


def _step(duty: float, theta_end: float, speed_end: float, moved: bool, volts: float = 11.0) -> BreakawayStep:
    return BreakawayStep(duty, 0.0, theta_end, speed_end, volts, moved)


def test_stiction_is_the_largest_friction_at_a_steps_end() -> None:
    p = dict(TRUTH)
    steps = [
        _step(0.08, 0.10, 0.2, True),
        _step(0.04, 0.02, 0.0, False, volts=11.2),
        _step(0.06, 0.05, 0.01, True),
        _step(-0.05, -0.01, -0.3, False, volts=11.4),  # speed away from the duty: no back-EMF credit
        _step(-0.07, -0.08, 0.05, True, volts=11.4),
    ]
    damping = p["a"] * p["k_e"] + p["b"]
    by_hand = []
    for s in steps:
        sign = 1.0 if s.duty > 0 else -1.0
        push = sign * (p["a"] * s.duty * s.voltage - p["mgl"] * math.sin(s.theta_end - p["mount"]))
        by_hand.append(push - damping * max(s.speed_end, 0.0))
    out = stiction(steps, p)
    assert out.value == pytest.approx(max(by_hand), rel=1e-12)
    # the finest bracket: |duty| 0.04 .. 0.08 sorted, smallest gap 0.01; at the first step's supply
    assert out.half_width == pytest.approx(0.5 * p["a"] * 11.0 * 0.01, rel=1e-9)


def test_stiction_with_one_duty_and_with_nothing_moved() -> None:
    p = dict(TRUTH)
    one = stiction([_step(0.05, 0.0, 0.0, True), _step(-0.05, 0.0, 0.0, True)], p)
    assert one.half_width == pytest.approx(0.5 * p["a"] * 11.0 * 0.05)
    assert one.value == pytest.approx(p["a"] * 0.05 * 11.0 + p["mgl"] * math.sin(p["mount"]))
    single = stiction([_step(-0.03, 0.0, 0.0, True, volts=10.0)], p)
    assert single.half_width == pytest.approx(0.5 * p["a"] * 10.0 * 0.03)
    none = stiction([_step(0.05, 0.0, 0.0, False)], p)
    assert math.isnan(none.value) and math.isnan(none.half_width)


def _pieces(pieces: list[tuple[int, float, float]], late_at: int = -1) -> Trace:
    """Runs of `n` samples read at `reading` [LSB] while the joint turns at `true` [LSB]/s (a NaN angle
    for true = NaN); 1 ms apart but one step of 3 ms at sample `late_at`."""
    dt = np.full(sum(n for n, *_ in pieces), 1e-3)
    if late_at >= 0:
        dt[late_at] = 3e-3
    t = np.concatenate([[0.0], np.cumsum(dt)[:-1]])
    theta, v, k = np.empty(t.size), np.empty(t.size), 0
    for n, reading, true in pieces:
        theta[k : k + n] = 0.7 + k * 1e-4 + true * LSB * (t[k : k + n] - t[k])  # each run from its own angle
        v[k : k + n] = reading * LSB
        k += n
    return Trace("rotation", "rotation", t, np.full(t.size, 0.3), theta, v, np.full(t.size, V))


def test_the_velocity_offset_is_the_reading_against_the_angle_over_each_long_run() -> None:
    from hil.identify.fit import velocity_check

    one = _pieces([(600, 3, 3.5), (1, 3, math.nan), (800, -4, -4.25), (100, 1, 1.0), (300, 5, 9.0)], 100)
    two = _pieces([(600, 2, 2.0), (600, -2, -2.5), (499, 3, 8.0)])
    check = velocity_check([one, two], 1e-3)
    # by hand: (reading - true) x duration toward the motion, over the runs of >= 500 samples, >= 2 LSB
    runs = [(-0.5, 0.601), (-0.25, 0.799), (0.0, 0.599), (-0.5, 0.599)]
    want = sum(o * d for o, d in runs) / sum(d for _o, d in runs)
    assert check.runs == 4
    assert check.seconds == pytest.approx(sum(d for _o, d in runs), abs=1e-9)
    assert check.offset_lsb == pytest.approx(want, rel=1e-9)
    assert check.truncated  # -0.39 LSB: nearer -0.5 than 0
    near_zero = velocity_check([_pieces([(600, 3, 3.2), (600, -3, -3.1)])], 1e-3)
    assert near_zero.offset_lsb == pytest.approx(-0.15, rel=1e-9) and not near_zero.truncated
    short = velocity_check([_pieces([(600, 3, 3.5)])], 1e-3, min_run_s=0.601)
    assert short.runs == 0 and math.isnan(short.offset_lsb) and short.seconds == 0.0
    assert short.truncated is True  # no verdict: assume the MX-28's truncation
    n_min = int(0.25 / 1e-3)  # a run of exactly n_min samples counts, one fewer does not
    edge = velocity_check([_pieces([(n_min, 3, 3.5), (1, 0, math.nan), (n_min - 1, 3, 3.0)])], 1e-3, 0.25)
    assert edge.runs == 1 and edge.offset_lsb == pytest.approx(-0.5, rel=1e-9)


def _ode(x: float, w: float, h: float, uf: float, dk: float, mgl: float) -> tuple[float, float]:
    """ddx = uf - dk dx - mgl sin(x) over h, by DOP853 (uf held)."""
    sol = solve_ivp(lambda _t, y: [y[1], uf - dk * y[1] - mgl * math.sin(y[0])], (0.0, h), [x, w],
                    method="DOP853", rtol=1e-13, atol=1e-15)  # fmt: skip
    return float(sol.y[0, -1]), float(sol.y[1, -1])


def test_the_scalar_rk4_step_is_the_ode_to_rk4_accuracy() -> None:
    from hil.identify.fit import _rk4

    for args in [(0.3, 2.0, 1e-3, 5.0, 4.0, 28.0), (-1.0, -0.5, 2e-3, -3.0, 1.0, 50.0)]:
        got, want = _rk4(*args), _ode(*args)
        assert got == pytest.approx(want, abs=1e-10)  # RK4 at 1-2 ms: < 1e-11; a wrong stage: 1e-5


def test_a_step_with_a_stop_is_split_at_the_euler_predicted_stop_then_sticks_or_slides() -> None:
    """fit._turn per unit inertia: moving at w, the step is cut where w + t a1 = 0 (a1 the acceleration
    at its start, friction against w), the rest of it from rest: stuck while |u - mgl sin x| <= c, else
    sliding with the friction against the net torque. The reference: the exact ODE (DOP853) over each
    part, the cut where the rule puts it."""
    from hil.identify.fit import _turn

    h, dk, mgl = 1e-3, 4.0, 28.0
    for x, w, u, c in [(0.2, 1.0, -2000.0, 50.0), (0.2, -0.3, 900.0, 5.0), (0.1, 1.0, -1500.0, 300.0)]:
        f = -c if w > 0 else c
        a1 = u + f - dk * w - mgl * math.sin(x)
        frac = -w / (h * a1)
        assert 0.0 < frac < 1.0
        x1, _ = _ode(x, w, frac * h, u + f, dk, mgl)
        net = u - mgl * math.sin(x1)
        if abs(net) <= c:
            want = (x1, 0.0)
        else:
            want = _ode(x1, 0.0, (1 - frac) * h, u - math.copysign(c, net), dk, mgl)
        got = _turn(x, w, h, u, dk, c, mgl)
        assert got == pytest.approx(want, abs=1e-10), (x, w, u, c)
    # from rest: stuck at exactly the friction level, sliding (toward the net torque) just above it
    assert _turn(0.0, 0.0, h, 3.0, dk, 3.0, mgl) == (0.0, 0.0)
    assert _turn(0.0, 0.0, h, 0.5, dk, 0.2, mgl) == pytest.approx(_ode(0.0, 0.0, h, 0.3, dk, mgl), abs=1e-12)
    assert _turn(0.0, 0.0, h, -0.5, dk, 0.2, mgl) == pytest.approx(
        _ode(0.0, 0.0, h, -0.3, dk, mgl), abs=1e-12
    )
    # no acceleration at the start (a1 = 0: u = c against w > 0, no damping or gravity): no stop inside
    assert _turn(0.0, 1.0, h, 2.0, 0.0, 2.0, 0.0) == pytest.approx((h, 0.0), abs=1e-15)
