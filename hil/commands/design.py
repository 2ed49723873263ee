"""`tbg-hil design`: synthesize a TBG (Prop. 3.4, or Prop. 3.5 with --degree) and print it."""

from __future__ import annotations

import argparse

import numpy as np

from hil import jsonout
from hil.errors import UserError
from hil.laws.tbg import tbg_optimal, tbg_poly

# Bounds of what double precision designs correctly (measured in-process, each well under 0.1 s; the
# time is not the limit: n = 50 takes 57 s only in Prop. 3.4's exact rational solve). Beyond them the
# monomial cost matrix T of (24) loses all accuracy: J of (21) for Prop. 3.4 is off by 2e-3 at n = 9
# and negative at n = 11; Prop. 3.5 at n = 9 returns a TBG costing 6.7 times Prop. 3.4's, and for
# n = 2 and 4 an S = 30 "optimum" costs more than the S = 20 one. S <= 20 is also [controller] degree's
# bound in the run config.
MAX_ORDER = 8
MAX_DEGREE = 20


def _floats(text: str, what: str) -> list[float]:
    try:
        return [float(v) for v in text.replace(",", " ").split()]
    except ValueError:
        raise UserError(f"{what} = {text!r}: give numbers separated by commas, e.g. --{what} 1,0") from None


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("design", help="synthesize a TBG: coefficients, boundary residual, cost J, peak |u|")
    p.add_argument("--order", "-n", type=int, required=True, help="chain order n >= 1")
    p.add_argument("--tau", type=float, required=True, help="settling time tau_s [s] > 0")
    p.add_argument("--t0", type=float, default=0.0, help="start time t_i [s] (default 0)")
    p.add_argument("--degree", type=int, help="polynomial degree S >= 2n+1: the optimal TBG of Prop. 3.5")
    p.add_argument("--q", help="diagonal of Q in (21), n numbers (default all 1)")
    p.add_argument("--r", type=float, default=1.0, help="input weight R > 0 in (21) (default 1)")
    p.add_argument("--e0", help="initial condition e_i, n numbers (default 1,0,...,0)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    n = args.order
    if not 1 <= n <= MAX_ORDER:
        raise UserError(
            f"--order = {n}: use 1 <= n <= {MAX_ORDER}; beyond that the cost J of (21) and the Prop. 3.5 "
            "optimum are not accurate in double precision"
        )
    if args.degree is not None and not 2 * n + 1 <= args.degree <= MAX_DEGREE:
        raise UserError(
            f"--degree = {args.degree}: Prop. 3.5 needs 2n+1 = {2 * n + 1} <= S <= {MAX_DEGREE} (beyond "
            f"{MAX_DEGREE} the optimum is not accurate in double precision)"
        )
    if not args.tau > 0:
        raise UserError(f"--tau = {args.tau}: the settling time must be > 0 seconds")
    e_i = np.eye(1, n)[0] if args.e0 is None else np.array(_floats(args.e0, "e0"))
    if e_i.size != n:
        raise UserError(f"--e0 has {e_i.size} values: give {n}, one per state")
    q = None if args.q is None else _floats(args.q, "q")
    if q is not None and (len(q) != n or min(q) < 0):
        raise UserError(f"--q = {args.q}: give {n} numbers >= 0 (the diagonal of a positive semi-definite Q)")
    if not args.r > 0:
        raise UserError(f"--r = {args.r}: the input weight R must be > 0")
    Q = None if q is None else np.diag(q)
    try:
        if args.degree is None:
            tbg = tbg_poly(n, args.tau, args.t0)
        else:
            tbg = tbg_optimal(n, args.tau, args.degree, Q=Q, R=args.r, t_i=args.t0)
    except ValueError as exc:
        raise UserError(str(exc).replace("degree S", "--degree")) from None
    out = {
        "order": n,
        "tau_s": args.tau,
        "t_i": args.t0,
        "degree": tbg.degree,
        "method": "Prop. 3.4" if args.degree is None else "Prop. 3.5",
        "normalized_time": "s = (t - t_i) / tau_s, ascending powers of s",
        "coefficients": tbg.coeffs.tolist(),
        "boundary_residual": tbg.boundary_residual(),
        "cost": tbg.cost(e_i, Q=Q, R=args.r),
        "peak_u": tbg.peak_u(e_i),
        "e_i": e_i.tolist(),
    }
    if args.json:
        print(jsonout.dumps(out))
        return 0
    print(
        f"TBG of order n = {n}, tau_s = {args.tau} s, t_i = {args.t0} s: {out['method']}, degree {tbg.degree}"
    )
    print("h_k(t) = sum_m c[k, m] s^m with s = (t - t_i)/tau_s")
    for k, row in enumerate(tbg.coeffs, start=1):
        print(f"  h_{k}: " + "  ".join(f"{c:+.10g}" for c in row))
    print(f"boundary residual of (5): {out['boundary_residual']:.3e}")
    print(f"cost J of (21) for e_i = {e_i.tolist()}: {out['cost']:.10g}")
    print(f"peak |u| = max |K_t(t) e_i|: {out['peak_u']:.10g}")
    return 0
