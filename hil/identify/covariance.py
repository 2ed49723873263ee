"""The covariance of the fit's parameters: the segment-cluster jackknife (CV3), with Student's t.

The textbook s^2 (J^T J)^-1 holds when the residuals are independent. Here they are not: the residual is
mostly the servo's quantization (Present Position rounded to a tick, Present Velocity truncated to an LSB),
and over a slow stretch of a trajectory the rounding error stays put, or drifts as a sawtooth, for tens to
hundreds of samples. Summing N such residuals as if independent counts every stretch many times over, and
the intervals came out 2-5 x too narrow (issue 24: in 4 of 6 truth sets the truth lay 2-5 half-widths off).

`cluster_jackknife` treats the multiple-shooting segments as clusters (inside a segment the residuals may
be correlated in any way) and is the delete-one-segment jackknife of the globals, in closed form (exact for
a linear least squares; MacKinnon and White 1985, Bell and McCaffrey 2002, the "CV3" that MacKinnon,
Nielsen and Webb, "Cluster-robust inference: a guide to empirical practice", J. Econometrics 2023,
recommend over CV1):

    cov = (G - 1) / G  sum_s d_s d_s^T,   d_s = B^-1 X~_s^T (I - H_s)^-1 r_s,   H_s = X~_s B^-1 X~_s^T

with X~_s the segment's rows of the globals' Jacobian with its own initial-state columns projected out
(dropping a segment drops its initial state too: Pustejovsky and Tipton 2018 on fixed effects),
B = sum_s X~_s^T X~_s, and d_s the change of the globals when segment s is left out. The classic cluster
sandwich (CV1: r_s in place of (I - H_s)^-1 r_s) uses the fitted residuals as if they were the
errors; but a segment that carries much of a parameter's information pulls the fit toward itself, and its
residual shows only (I - H_s) of its error. Measured on 12 of the study's truths with the emulator's true
state at every read (docs/identify_coverage.md): the fitted residuals' cluster variance was 0.53-1.0 x the
true errors' (b, Coulomb friction and the mount the most); the jackknife's 0.81-1.15 x.

Intervals then use Student's t with G - 1 degrees of freedom (a variance estimated from G clusters, the
guide's recommendation too): `student_scale` is the factor (t_0.975,G-1 / z_0.975)^2 that the callers
apply to the covariance, so that the report's +-1.96 sd is that t interval (1.01-1.04 x in sd for the
44-121 segments of an identification). Nothing is tuned: no factor, no bandwidth.

Measured (tools/identify_coverage.py, docs/identify_coverage.md): over 24 emulated truths 135 of 144
intervals hold the truth, 94 % (the CV1 sandwich: 123/144 = 85 % on the same fits; the classic formula
78 %), none lies 2 half-widths off (the worst 1.38), and the errors spread 0.56 half-widths, against 0.51
for a true 95 % interval. Still unmodelled: segments of different legs that pass the same angles or
speeds share their quantization error (a fixed function of the state), which no clustering holds.

Not used any more in the main fit: Newey-West's Bartlett weight 1/2 on neighbouring segments of a record.
Measured with the true errors, the neighbours' cross terms are 0 within their standard error (-0.01 to
+0.05 of the variance); from fitted residuals they came out negative (to -0.07 on the mount: the fitted
residuals' scores sum to zero by the normal equations), so the term only narrowed the intervals.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse, stats

Z95 = 1.959963984540054


def student_scale(n_clusters: int) -> float:
    """(t_0.975 with n_clusters - 1 degrees of freedom / z_0.975)^2: the covariance's factor for which
    +-Z95 sd is the Student's t 95 % interval (module docstring)."""
    return float(stats.t.ppf(0.975, max(n_clusters - 1, 1)) / Z95) ** 2


def cluster_jackknife(
    jac: sparse.spmatrix | np.ndarray, r: np.ndarray, cluster: np.ndarray, n_keep: int
) -> np.ndarray:
    """CV3 (module docstring) of the first `n_keep` parameters (the globals); every other column of `jac`
    belongs to one cluster's rows only (a segment's initial state). `cluster` gives every residual row's
    cluster. A segment that alone determines some combination of the globals gets an infinite variance."""
    jac = sparse.csr_matrix(jac)
    r = np.asarray(r, dtype=float)
    used = np.diff(jac.indptr) > 0  # rows of zero weight (padding) carry nothing
    rows_all = np.flatnonzero(used)
    order = rows_all[np.argsort(cluster[rows_all], kind="stable")]
    ids, starts = np.unique(cluster[order], return_index=True)
    n_cl = ids.size
    if n_cl < 2:
        raise ValueError(f"a jackknife over clusters needs at least 2, got {n_cl}")
    parts = []
    for rows in np.split(order, starts[1:]):
        block = jac[rows]
        x = block[:, :n_keep].toarray()
        local = block[:, n_keep:]
        z = local[:, np.flatnonzero(local.getnnz(axis=0))].toarray()
        if z.size:  # project the segment's own initial-state columns out
            q, _ = np.linalg.qr(z)
            x = x - q @ (q.T @ x)
        parts.append((x, r[rows]))
    b_inv = np.linalg.pinv(sum(x.T @ x for x, _ in parts))
    d = np.empty((n_cl, n_keep))
    for s, (x, rs) in enumerate(parts):
        u, sv, vt = np.linalg.svd(x, full_matrices=False)
        m = (sv[:, None] * (vt @ b_inv @ vt.T)) * sv[None, :]  # H_s = u m u^T
        lam, w = np.linalg.eigh(0.5 * (m + m.T))
        uw = u @ w
        with np.errstate(divide="ignore"):
            gain = np.where(lam < 1.0 - 1e-12, 1.0 / (1.0 - lam) - 1.0, np.inf)
        proj = uw.T @ rs
        with np.errstate(invalid="ignore"):  # inf - inf where a segment alone determines a direction
            rs_out = rs + uw @ np.where(proj != 0.0, gain * proj, 0.0)
            d[s] = b_inv @ (x.T @ rs_out)
    # a global whose leave-one-out change is not finite (the direction a segment alone determines, and any
    # global whose change mixes with it) has an infinite variance, not NaN: NaN compares False with every
    # bound and would pass as determined; its column is left out of the others' covariances
    lost = ~np.all(np.isfinite(d), axis=0)
    d[:, lost] = 0.0
    cov = (n_cl - 1) / n_cl * (d.T @ d)
    cov[lost, lost] = np.inf
    return cov
