"""Matched disturbances rho(t) of the chain (1), as data or as a whitelisted expression.

A user's expression string is parsed with `ast` and only numbers, `t`, `pi`, `e`, the operators
+ - * / ** and a short list of math functions are accepted; it is never passed to `eval`.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Constant:
    """rho(t) = value."""

    value: float

    def __call__(self, t: ArrayLike) -> FloatArray:
        return np.full_like(np.asarray(t, dtype=float), self.value)


@dataclass(frozen=True)
class Sine:
    """rho(t) = offset + amplitude sin(omega t + phase); omega in rad/s, phase in rad."""

    amplitude: float
    omega: float
    offset: float = 0.0
    phase: float = 0.0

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

    Allowed: numbers, t, pi, e, + - * / **, unary minus, and sin cos tan exp sqrt abs tanh sign log."""

    text: str

    def __post_init__(self) -> None:
        try:
            tree = ast.parse(self.text, mode="eval")
        except SyntaxError as exc:
            raise ValueError(f"disturbance expression {self.text!r} is not valid: {exc.msg}") from None
        self._check(tree.body)
        object.__setattr__(self, "_tree", tree.body)

    def _check(self, node: ast.AST) -> None:
        if (
            isinstance(node, ast.Constant)
            and isinstance(node.value, int | float)
            and not isinstance(node.value, bool)
        ):
            return
        if isinstance(node, ast.Name) and (node.id == "t" or node.id in _CONSTS):
            return
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            self._check(node.left)
            self._check(node.right)
            return
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
            self._check(node.operand)
            return
        if (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Name)
            and node.func.id in _FUNCS
            and len(node.args) == 1
            and not node.keywords
        ):
            self._check(node.args[0])
            return
        allowed = "numbers, t, pi, e, + - * / **, " + ", ".join(sorted(_FUNCS))
        raise ValueError(
            f"disturbance expression {self.text!r}: {ast.unparse(node)!r} is not allowed; use only {allowed}"
        )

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
        return self._eval(self._tree, np.asarray(t, dtype=float))  # type: ignore[attr-defined]


Disturbance = Constant | Sine | Sum | Expression


def from_spec(spec: object, where: str = "disturbance") -> Disturbance | None:
    """Build a disturbance from config data: a number (constant), a string (expression), a table
    {kind = "sine", amplitude, omega, offset, phase} / {kind = "constant", value}, or a list of those
    (their sum)."""
    if spec is None:
        return None
    if isinstance(spec, bool):
        raise ValueError(f"{where} = {spec!r}: expected a number, an expression string or a table")
    if isinstance(spec, int | float):
        return Constant(float(spec))
    if isinstance(spec, str):
        return Expression(spec)
    if isinstance(spec, Sequence):
        return Sum(tuple(_term(s, f"{where}[{i}]") for i, s in enumerate(spec)))
    if isinstance(spec, dict):
        return _term(spec, where)
    raise ValueError(
        f"{where} = {spec!r}: expected a number, an expression string, a table or a list of tables"
    )


def _term(spec: object, where: str) -> Disturbance:
    if isinstance(spec, int | float | str) and not isinstance(spec, bool):
        result = from_spec(spec, where)
        assert result is not None
        return result
    if not isinstance(spec, dict):
        raise ValueError(f"{where} = {spec!r}: expected a table with kind = 'sine' or 'constant'")
    d = dict(spec)
    kind = d.pop("kind", None)
    try:
        if kind == "sine":
            return Sine(**{k: float(v) for k, v in d.items()})
        if kind == "constant":
            return Constant(**{k: float(v) for k, v in d.items()})
    except TypeError as exc:
        raise ValueError(f"{where}: {exc}; a sine takes amplitude, omega [rad/s], offset, phase") from None
    raise ValueError(f"{where}.kind = {kind!r}: use 'sine' or 'constant'")
