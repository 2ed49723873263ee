"""The segment sandwich (hil.identify.covariance) on a problem whose answer is known: a linear least
squares with the fit's structure (global parameters shared by all segments, an offset of its own per
segment, as the multiple-shooting initial states) and residuals correlated inside each segment (AR(1),
as a quantization error that drifts over a slow stretch). Coverage is counted by Monte Carlo here."""

from __future__ import annotations

import numpy as np

from hil.identify.covariance import sandwich

N_SEG, LEN, RHO = 40, 60, 0.9
BETA = np.array([1.5, -0.7])
Z95 = 1.959964


def _design() -> np.ndarray:
    """X: columns [two globals, N_SEG segment offsets]; rows segment by segment."""
    t = np.linspace(0.0, 1.0, LEN)
    rows = []
    for s in range(N_SEG):
        local = np.zeros((LEN, N_SEG))
        local[:, s] = 1.0
        rows.append(np.hstack([np.column_stack([np.sin(3.0 * t + s), t * (1.0 + 0.1 * s)]), local]))
    return np.vstack(rows)


def _errors(rng: np.random.Generator) -> np.ndarray:
    """AR(1) inside each segment with unit marginal variance, segments independent."""
    w = rng.normal(size=(N_SEG, LEN))
    e = np.empty_like(w)
    e[:, 0] = w[:, 0]
    for k in range(1, LEN):
        e[:, k] = RHO * e[:, k - 1] + np.sqrt(1.0 - RHO**2) * w[:, k]
    return e.ravel()


def _coverage(method: str, replicates: int = 300) -> float:
    rng = np.random.default_rng(7)
    X = _design()
    truth = np.concatenate([BETA, 0.3 * np.arange(N_SEG)])
    solve = np.linalg.solve(X.T @ X, X.T)  # least squares: z = solve @ y
    cluster = np.repeat(np.arange(N_SEG), LEN)
    inside = 0
    for _ in range(replicates):
        y = X @ truth + _errors(rng)
        z = solve @ y
        r = X @ z - y
        if method == "sandwich":
            cov = sandwich(X, r, cluster, [], 2)
        else:  # the classic s^2 (X^T X)^-1, independently written
            s2 = float(r @ r) / (X.shape[0] - X.shape[1])
            cov = s2 * np.linalg.inv(X.T @ X)[:2, :2]
        half = Z95 * np.sqrt(np.diag(cov))
        inside += int(np.sum(np.abs(z[:2] - BETA) <= half))
    return inside / (2 * replicates)


def test_the_sandwich_covers_the_truth_95_percent_under_correlated_residuals() -> None:
    # 600 intervals: the binomial standard error at 95 % is 0.9 %; the sandwich's small-sample bias
    # with 40 clusters is about 1 % (it measures 93.8 %)
    assert 0.92 <= _coverage("sandwich") <= 0.975


def test_the_classic_formula_it_replaced_does_not() -> None:
    assert _coverage("classic") < 0.75  # it measures 39 %: it counts 60 correlated samples as 60 independent
