"""Matched disturbances rho(t) of the chain (1), as data or as a whitelisted expression.

A user's expression string is parsed with `ast` and only numbers, `t`, `pi`, `e`, the operators
+ - * / ** and a short list of math functions are accepted; it is never passed to `eval`.

Limits (documented in the README, "Limits"): an expression is at most `MAX_LENGTH` characters, nests at
most `MAX_DEPTH` operators and calls deep (a sum of k terms is k deep), and its numbers and the
parameters of the data forms are at most `MAX_CONSTANT` in size. rho(t) must be finite: an expression
without t is evaluated when it is parsed, `check_finite` samples one over a simulation's horizon before
the run, and every evaluation checks its result, so inf or NaN never reaches the chain.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hil.errors import UserError, show

FloatArray = NDArray[np.float64]

MAX_LENGTH = 1000
MAX_DEPTH = 100
MAX_CONSTANT = 1e12
# `check_finite` evaluates rho at this many instants spread over the horizon (one vectorized call)
CHECK_SAMPLES = 2001


class DisturbanceError(UserError, ValueError):
    """A disturbance that cannot be used: refused by the parser, or not finite. A `ValueError` too, so
    that config validation reports it against the config key like any other bad value."""


def _check_param(name: str, value: float) -> None:
    if not (math.isfinite(value) and abs(value) <= MAX_CONSTANT):
        raise DisturbanceError(f"{name} = {value!r}: use a finite number of size at most {MAX_CONSTANT:g}")


@dataclass(frozen=True)
class Constant:
    """rho(t) = value."""

    value: float

    def __post_init__(self) -> None:
        _check_param("value", self.value)

    def __call__(self, t: ArrayLike) -> FloatArray:
        return np.full_like(np.asarray(t, dtype=float), self.value)


@dataclass(frozen=True)
class Sine:
    """rho(t) = offset + amplitude sin(omega t + phase); omega in rad/s, phase in rad."""

    amplitude: float
    omega: float
    offset: float = 0.0
    phase: float = 0.0

    def __post_init__(self) -> None:
        for name in ("amplitude", "omega", "offset", "phase"):
            _check_param(name, getattr(self, name))

    def __call__(self, t: ArrayLike) -> FloatArray:
        return self.offset + self.amplitude * np.sin(self.omega * np.asarray(t, dtype=float) + self.phase)


@dataclass(frozen=True)
class Sum:
    """rho(t) = sum of terms."""

    terms: tuple[Callable[[ArrayLike], FloatArray], ...]

    def __call__(self, t: ArrayLike) -> FloatArray:
        total = np.zeros_like(np.asarray(t, dtype=float))
        for term in self.terms:
            total = total + term(t)
        return total


_FUNCS: dict[str, Callable[[FloatArray], FloatArray]] = {
    "sin": np.sin,
    "cos": np.cos,
    "tan": np.tan,
    "exp": np.exp,
    "sqrt": np.sqrt,
    "abs": np.abs,
    "tanh": np.tanh,
    "sign": np.sign,
    "log": np.log,
}
_CONSTS = {"pi": math.pi, "e": math.e}
_BINOPS = {
    ast.Add: np.add,
    ast.Sub: np.subtract,
    ast.Mult: np.multiply,
    ast.Div: np.divide,
    ast.Pow: np.power,
}


@dataclass(frozen=True)
class Expression:
    """rho(t) from an expression in t such as "2*(1 + sin(2*t))" (the paper's Sec. IV.A.3).

    Allowed: numbers, t, pi, e, + - * / **, unary minus, and sin cos tan exp sqrt abs tanh sign log,
    within the module's limits (MAX_LENGTH, MAX_DEPTH, MAX_CONSTANT). Calling it with a t where the
    value is inf or NaN raises `DisturbanceError`."""

    text: str

    def __post_init__(self) -> None:
        if not isinstance(self.text, str):
            raise DisturbanceError(f"disturbance expression {show(self.text)}: expected a string")
        if len(self.text) > MAX_LENGTH:
            raise DisturbanceError(
                f"disturbance expression of {len(self.text)} characters: at most {MAX_LENGTH} are allowed; "
                "write it shorter, or give a list of terms (their sum)"
            )
        try:
            tree = ast.parse(self.text, mode="eval")
        except SyntaxError as exc:
            raise DisturbanceError(
                f"disturbance expression {show(self.text)} is not valid: {exc.msg}"
            ) from None
        except (ValueError, MemoryError, RecursionError) as exc:  # null bytes; the parser's own stack
            raise DisturbanceError(
                f"disturbance expression {show(self.text)} is not valid ({type(exc).__name__}); "
                "write a plain expression in t"
            ) from None
        self._check(tree.body, 1)
        object.__setattr__(self, "_tree", tree.body)
        if "t" not in {n.id for n in ast.walk(tree.body) if isinstance(n, ast.Name)}:
            self(0.0)  # a constant: its one value is known now (e.g. 9**9**9 = inf)

    def _refuse(self, what: str) -> DisturbanceError:
        return DisturbanceError(f"disturbance expression {show(self.text)}: {what}")

    def _check(self, node: ast.AST, depth: int) -> None:
        if depth > MAX_DEPTH:
            raise self._refuse(
                f"nested more than {MAX_DEPTH} deep (a sum of k terms is k deep); "
                "simplify it, or give a list of terms (their sum)"
            )
        if (
            isinstance(node, ast.Constant)
            and isinstance(node.value, int | float)
            and not isinstance(node.value, bool)
        ):
            if not abs(node.value) <= MAX_CONSTANT:  # also catches 1e999 = inf and nan
                raise self._refuse(
                    f"the number {show(node.value)} is too large; use at most {MAX_CONSTANT:g}"
                )
            return
        if isinstance(node, ast.Name) and (node.id == "t" or node.id in _CONSTS):
            return
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            self._check(node.left, depth + 1)
            self._check(node.right, depth + 1)
            return
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
            self._check(node.operand, depth + 1)
            return
        if (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Name)
            and node.func.id in _FUNCS
            and len(node.args) == 1
            and not node.keywords
        ):
            self._check(node.args[0], depth + 1)
            return
        allowed = "numbers, t, pi, e, + - * / **, " + ", ".join(sorted(_FUNCS))
        # the source text, not ast.unparse: that recurses and fails on a deep tree ("~~~...~1")
        part = ast.get_source_segment(self.text, node) or type(node).__name__
        part = part if len(part) <= 60 else part[:57] + "..."
        raise self._refuse(f"{part!r} is not allowed; use only {allowed}")

    def _eval(self, node: ast.AST, t: FloatArray) -> FloatArray:
        if isinstance(node, ast.Constant):
            return np.full_like(t, float(node.value))
        if isinstance(node, ast.Name):
            return t if node.id == "t" else np.full_like(t, _CONSTS[node.id])
        if isinstance(node, ast.BinOp):
            return _BINOPS[type(node.op)](self._eval(node.left, t), self._eval(node.right, t))
        if isinstance(node, ast.UnaryOp):
            v = self._eval(node.operand, t)
            return -v if isinstance(node.op, ast.USub) else v
        assert isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
        return _FUNCS[node.func.id](self._eval(node.args[0], t))

    def __call__(self, t: ArrayLike) -> FloatArray:
        tt = np.asarray(t, dtype=float)
        with np.errstate(all="ignore"):  # overflow and 0/0 are reported below, once, as the user's error
            v = self._eval(self._tree, tt)  # type: ignore[attr-defined]
        if not np.all(np.isfinite(v)):
            value, at = _first_bad(v, tt)
            raise self._refuse(
                f"evaluates to {value} at t = {at:g} s; rho(t) must be finite over the whole run "
                "(check divisions, log, sqrt and powers)"
            )
        return v


Disturbance = Constant | Sine | Sum | Expression


def from_spec(spec: object, where: str = "disturbance") -> Disturbance | None:
    """Build a disturbance from config data: a number (constant), a string (expression), a table
    {kind = "sine", amplitude, omega, offset, phase} / {kind = "constant", value}, or a list of those
    (their sum). Anything else, or a value beyond the module's limits, raises `DisturbanceError`."""
    if spec is None:
        return None
    if isinstance(spec, bool):
        raise DisturbanceError(f"{where} = {spec!r}: expected a number, an expression string or a table")
    if isinstance(spec, int | float):
        return Constant(_number(spec, where))
    if isinstance(spec, str):
        return Expression(spec)
    if isinstance(spec, Sequence):
        return Sum(tuple(_term(s, f"{where}[{i}]") for i, s in enumerate(spec)))
    if isinstance(spec, dict):
        return _term(spec, where)
    raise DisturbanceError(
        f"{where} = {show(spec)}: expected a number, an expression string, a table or a list of tables"
    )


def check_finite(rho: Disturbance | None, t0: float, t_end: float) -> None:
    """Evaluate rho at `CHECK_SAMPLES` instants over [t0, t_end] (one vectorized call) before a run, so
    that a disturbance that is inf or NaN there (log(t) at 0, 1/(t - 2) at 2) fails before any work."""
    if rho is None:
        return
    t = np.linspace(t0, t_end, CHECK_SAMPLES)
    with np.errstate(all="ignore"):
        v = rho(t)
    if not np.all(np.isfinite(v)):
        value, at = _first_bad(v, t)
        raise DisturbanceError(
            f"disturbance is {value} at t = {at:g} s; rho(t) must be finite over the whole run"
        )


def _first_bad(v: ArrayLike, t: FloatArray) -> tuple[float, float]:
    """The first non-finite value of rho and its t (v and t broadcast: a constant rho is 0-d)."""
    vb, tb = np.broadcast_arrays(np.asarray(v, dtype=float), t)
    k = int(np.flatnonzero(~np.isfinite(vb))[0])
    return float(vb.flat[k]), float(tb.flat[k])


def _number(value: object, where: str) -> float:
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError, OverflowError):
        raise DisturbanceError(
            f"{where} = {show(value)}: expected a finite number of size at most {MAX_CONSTANT:g}"
        ) from None
    _check_param(where, x)
    return x


def _term(spec: object, where: str) -> Disturbance:
    if isinstance(spec, int | float | str) and not isinstance(spec, bool):
        result = from_spec(spec, where)
        assert result is not None
        return result
    if not isinstance(spec, dict):
        raise DisturbanceError(f"{where} = {show(spec)}: expected a table with kind = 'sine' or 'constant'")
    d = dict(spec)
    kind = d.pop("kind", None)
    try:
        if kind == "sine":
            return Sine(**{k: _number(v, f"{where}.{k}") for k, v in d.items()})
        if kind == "constant":
            return Constant(**{k: _number(v, f"{where}.{k}") for k, v in d.items()})
    except TypeError as exc:
        raise DisturbanceError(
            f"{where}: {exc}; a sine takes amplitude, omega [rad/s], offset, phase"
        ) from None
    raise DisturbanceError(f"{where}.kind = {show(kind)}: use 'sine' or 'constant'")
