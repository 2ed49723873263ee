"""The covariance of the fit's parameters: a sandwich over the multiple-shooting segments.

The textbook s^2 (J^T J)^-1 holds when the residuals are independent. Here they are not: the residual is
mostly the servo's quantization (Present Position rounded to a tick, Present Velocity truncated to an LSB),
and over a slow stretch of a trajectory the rounding error stays put, or drifts as a sawtooth, for tens to
hundreds of samples, together with the smoothed-friction error around each reversal. Summing N such
residuals as if independent counts every stretch many times over, and the intervals came out 2-5 x too
narrow (issue 24: in 4 of 6 truth sets the truth lay 2-5 half-widths off).

The sandwich (a Huber-White estimator with the segments as clusters, and Newey-West's Bartlett weight 1/2
between neighbouring segments of one record):

    cov = (J^T J)^-1 B (J^T J)^-1
    B   = sum_s g_s g_s^T + 1/2 sum_(s, s+1 neighbours) (g_s g_s+1^T + g_s+1 g_s^T)

with g_s = J_s^T r_s the score of segment s (its rows, both channels) at the solution, times S / (S - 1)
for the S segments. Inside a segment the residuals may be correlated in any way (they are left out of no
sum); the segments are the fit's own independent units (each has its own fitted initial state); the
neighbour term takes the correlation across a cut in a continuous record, with the weights that keep B
positive semi-definite. J holds the segments' initial states too: their uncertainty passes into the
globals through (J^T J)^-1, as in the classic formula. Nothing is tuned: no factor, no bandwidth in
samples. Chosen over a block bootstrap (a refit per replicate: minutes per identification) and over a
scalar effective-sample-size inflation (one factor for all parameters, while the correlation differs by
parameter: the gravity torque lives in the slow swings, k_e in the fast rotations).

Measured (tools/identify_coverage.py, docs/identify_coverage.md): over 24 emulated truths 76 % of the
intervals hold the truth, against 61 % before, and 2 of 144 lie 2 half-widths off, against 19. Not 95 %:
a constant-duty rotation repeats its speed-quantization error every turn, a deterministic error over the
whole leg that no covariance built from one run's residuals can see.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import sparse


def segment_scores(
    jac: sparse.spmatrix | np.ndarray, r: np.ndarray, cluster: np.ndarray, n_seg: int
) -> np.ndarray:
    """(n_seg, n_params): each segment's score J_s^T r_s; `cluster` gives every residual row's segment."""
    jac = sparse.csr_matrix(jac)
    weighted = sparse.csr_matrix(jac.multiply(np.asarray(r, dtype=float)[:, None]))
    rows = np.arange(cluster.size)
    member = sparse.csr_matrix((np.ones(cluster.size), (cluster, rows)), shape=(n_seg, cluster.size))
    return np.asarray((member @ weighted).todense())


def sandwich(
    jac: sparse.spmatrix | np.ndarray,
    r: np.ndarray,
    cluster: np.ndarray,
    neighbours: Sequence[tuple[int, int]],
    n_keep: int,
) -> np.ndarray:
    """The sandwich covariance (module docstring) of the first `n_keep` parameters (the globals)."""
    n_seg = int(cluster.max()) + 1
    jac = sparse.csr_matrix(jac)
    bread = np.linalg.pinv((jac.T @ jac).toarray())[:n_keep]
    g = segment_scores(jac, r, cluster, n_seg) @ bread.T  # (n_seg, n_keep): each segment's pull
    meat = g.T @ g
    for a, b in neighbours:
        cross = np.outer(g[a], g[b])
        meat += 0.5 * (cross + cross.T)
    return n_seg / max(n_seg - 1, 1) * meat
