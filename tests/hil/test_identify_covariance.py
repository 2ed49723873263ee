"""The segment jackknife (hil.identify.covariance) on problems whose answer is known: a linear least squares
with the fit's structure (global parameters shared by all segments, an offset of its own per segment, as
the multiple-shooting initial states) and residuals correlated inside each segment (AR(1), as a
quantization error that drifts over a slow stretch). Coverage is counted by Monte Carlo here, and the
closed form is checked against the jackknife done by hand (a refit per left-out segment)."""

from __future__ import annotations

import numpy as np

from hil.identify.covariance import cluster_jackknife, student_scale

N_SEG, LEN, RHO = 40, 60, 0.9
BETA = np.array([1.5, -0.7])
Z95 = 1.959964
CLUSTER = np.repeat(np.arange(N_SEG), LEN)


def _design(informed: int = N_SEG) -> np.ndarray:
    """X: columns [two globals, N_SEG segment offsets]; rows segment by segment. The second global is
    seen by the first `informed` segments only (as k_e by the rotation legs, the mount by the swings)."""
    t = np.linspace(0.0, 1.0, LEN)
    rows = []
    for s in range(N_SEG):
        local = np.zeros((LEN, N_SEG))
        local[:, s] = 1.0
        second = t * (1.0 + 0.1 * s) if s < informed else np.zeros(LEN)
        rows.append(np.hstack([np.column_stack([np.sin(3.0 * t + s), second]), local]))
    return np.vstack(rows)


def _errors(rng: np.random.Generator) -> np.ndarray:
    """AR(1) inside each segment with unit marginal variance, segments independent."""
    w = rng.normal(size=(N_SEG, LEN))
    e = np.empty_like(w)
    e[:, 0] = w[:, 0]
    for k in range(1, LEN):
        e[:, k] = RHO * e[:, k - 1] + np.sqrt(1.0 - RHO**2) * w[:, k]
    return e.ravel()


def _cv1(X: np.ndarray, r: np.ndarray, cluster: np.ndarray, n_keep: int) -> np.ndarray:
    """The cluster sandwich CV1, G / (G - 1) B^-1 (sum_s X_s^T r_s r_s^T X_s) B^-1, of the first
    `n_keep` parameters (the main fit's covariance before the jackknife)."""
    n_seg = int(cluster.max()) + 1
    bread = np.linalg.pinv(X.T @ X)[:n_keep]
    scores = np.stack([X[cluster == s].T @ r[cluster == s] for s in range(n_seg)])
    g = scores @ bread.T
    return n_seg / (n_seg - 1) * (g.T @ g)


def _coverage(method: str, informed: int = N_SEG, replicates: int = 300) -> np.ndarray:
    """Per global, the fraction of 95 % intervals (+-1.96 sd of `method`'s covariance) holding the truth."""
    rng = np.random.default_rng(7)
    X = _design(informed)
    truth = np.concatenate([BETA, 0.3 * np.arange(N_SEG)])
    solve = np.linalg.solve(X.T @ X, X.T)  # least squares: z = solve @ y
    inside = np.zeros(2)
    for _ in range(replicates):
        y = X @ truth + _errors(rng)
        z = solve @ y
        r = X @ z - y
        if method == "jackknife":
            cov = cluster_jackknife(X, r, CLUSTER, 2) * student_scale(N_SEG)
        elif method == "sandwich":  # CV1, the main fit's covariance before, written here
            cov = _cv1(X, r, CLUSTER, 2)
        else:  # the classic s^2 (X^T X)^-1, independently written
            s2 = float(r @ r) / (X.shape[0] - X.shape[1])
            cov = s2 * np.linalg.inv(X.T @ X)[:2, :2]
        inside += np.abs(z[:2] - BETA) <= Z95 * np.sqrt(np.diag(cov))
    return inside / replicates


def test_the_closed_form_is_the_delete_one_segment_jackknife() -> None:
    """(G - 1) / G sum_s (beta - beta_(s))(beta - beta_(s))^T, beta_(s) refitted without segment s's rows
    and its offset, written here with lstsq."""
    rng = np.random.default_rng(3)
    X = _design(informed=7)[: 12 * LEN, : 2 + 12]
    cluster = CLUSTER[: 12 * LEN]
    y = X @ rng.normal(size=X.shape[1]) + _errors(rng)[: 12 * LEN]
    z = np.linalg.lstsq(X, y, rcond=None)[0]
    d = []
    for s in range(12):
        keep = cluster != s
        cols = [0, 1] + [2 + j for j in range(12) if j != s]
        d.append(z[:2] - np.linalg.lstsq(X[keep][:, cols], y[keep], rcond=None)[0][:2])
    d = np.array(d)
    by_hand = 11 / 12 * d.T @ d
    np.testing.assert_allclose(cluster_jackknife(X, X @ z - y, cluster, 2), by_hand, rtol=1e-9)


def test_student_scale_is_t_with_g_minus_1_degrees_of_freedom() -> None:
    assert abs(np.sqrt(student_scale(10)) * Z95 - 2.262157) < 1e-5  # t_0.975 with 9 dof, from a table
    assert abs(np.sqrt(student_scale(121)) * Z95 - 1.979930) < 1e-5  # 120 dof


def test_the_jackknife_covers_the_truth_95_percent_under_correlated_residuals() -> None:
    # 600 intervals: the binomial standard error at 95 % is 0.9 %; it measures 94.8 % (CV1: 93.8 %)
    assert 0.93 <= _coverage("jackknife").mean() <= 0.975


def test_the_classic_formula_it_replaced_does_not() -> None:
    # it measures 39 %: it counts 60 correlated samples as 60 independent
    assert _coverage("classic").mean() < 0.75


def test_a_parameter_seen_by_few_segments_is_covered_where_the_sandwich_was_not() -> None:
    """The second global seen by 6 of the 40 segments: each of them pulls the fit toward itself and
    shows only (I - H_s) of its error in its residual, so the sandwich (CV1) from the residuals is too
    narrow; the jackknife undoes the pull. 400 intervals each (standard error about 1.2 %)."""
    old = _coverage("sandwich", informed=6, replicates=400)[1]
    new = _coverage("jackknife", informed=6, replicates=400)[1]
    assert old < 0.90, old  # it measures 87.5 %
    assert 0.92 <= new <= 0.975, new  # it measures 93.75 %


def test_a_global_one_segment_alone_determines_has_an_infinite_variance_not_nan() -> None:
    """The second global seen by one segment only: left out, nothing determines it, so its variance is
    inf (reported as undetermined); NaN would compare False with every bound and pass as determined. The
    closed form's change of the first global, seen by all, mixes with that direction here, so it is inf
    too: conservative (a refit without the segment would still determine it), never NaN."""
    rng = np.random.default_rng(5)
    X = _design(informed=1)
    r = rng.normal(size=X.shape[0])
    cov = cluster_jackknife(X, r, CLUSTER, 2)
    assert cov[1, 1] == np.inf and cov[0, 0] == np.inf
    assert not np.isnan(cov).any()
    informed = cluster_jackknife(_design(informed=2), r, CLUSTER, 2)  # two segments see it: finite
    assert np.all(np.isfinite(informed)) and informed[1, 1] > 0.0
