"""Typed TOML sections: a mapping -> a frozen dataclass, with errors that name file, key and fix.

Every configurable dataclass in the project (plant, motor model, controller, limits, emulator)
is built through `from_mapping`, so all configuration errors read the same way. Range limits live
in the dataclass field's metadata: `field(default=..., metadata=rng(lo=0, lo_open=True))`.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from hil.errors import ConfigError, UserError
from hil.files import read_bounded

T = TypeVar("T")


def rng(
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    choices: tuple[Any, ...] | None = None,
    unit: str = "",
) -> dict[str, Any]:
    """Field metadata: an allowed range (or set of choices) and the unit, for messages."""
    return {"lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open, "choices": choices, "unit": unit}


def _range_text(meta: Mapping[str, Any]) -> str:
    if meta.get("choices") is not None:
        return "one of " + ", ".join(repr(c) for c in meta["choices"])
    lo, hi = meta.get("lo"), meta.get("hi")
    left = "" if lo is None else f"{lo} {'<' if meta.get('lo_open') else '<='} "
    right = "" if hi is None else f" {'<' if meta.get('hi_open') else '<='} {hi}"
    unit = f" [{meta['unit']}]" if meta.get("unit") else ""
    return f"a value with {left}value{right}{unit}"


def _check_range(value: float, meta: Mapping[str, Any], where: str, key: str) -> None:
    choices = meta.get("choices")
    if choices is not None:
        if value not in choices:
            raise ConfigError(where, key, value, f"use {_range_text(meta)}")
        return
    lo, hi = meta.get("lo"), meta.get("hi")
    bad = (lo is not None and (value <= lo if meta.get("lo_open") else value < lo)) or (
        hi is not None and (value >= hi if meta.get("hi_open") else value > hi)
    )
    if bad:
        raise ConfigError(where, key, value, f"use {_range_text(meta)}")


def _coerce(value: Any, tp: Any, where: str, key: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, where, key)
            except ConfigError:
                continue
        raise ConfigError(where, key, value, f"expected {tp}")
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(where, key, value, "expected a number")
        # an int beyond float range (TOML allows 0xfff... of any length) is as unusable as inf
        if (isinstance(value, int) and abs(value) > sys.float_info.max) or not math.isfinite(value):
            raise ConfigError(where, key, value, "expected a finite number")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(where, key, value, "expected a whole number")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(where, key, value, "expected true or false")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(where, key, value, "expected a string in quotes")
        return value
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(where, key, value, "expected a list, e.g. [1.0, 2.0]")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], where, f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(where, key, value, f"expected a list of {len(args)} values")
        return tuple(
            _coerce(v, a, where, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args, strict=True))
        )
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, Mapping):
            raise ConfigError(where, key, value, f"expected a table [{key}]")
        return from_mapping(tp, value, where, prefix=f"{key}.")
    return value


def from_mapping(cls: type[T], mapping: Mapping[str, Any], where: str, prefix: str = "") -> T:
    """Build dataclass `cls` from a TOML table. Unknown keys, wrong types and out-of-range values raise
    `ConfigError` naming `where` (the file), the dotted key, the value and the fix."""
    if not isinstance(mapping, Mapping):
        raise ConfigError(where, prefix.rstrip(".") or "<root>", mapping, "expected a table")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    unknown = sorted(set(mapping) - set(fields))
    if unknown:
        raise ConfigError(
            where,
            prefix + unknown[0],
            mapping[unknown[0]],
            f"unknown key; known keys: {', '.join(sorted(fields))}",
        )
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        if name not in mapping:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(where, prefix + name, None, "required key is missing")
            continue
        value = _coerce(mapping[name], hints[name], where, prefix + name)
        if f.metadata and isinstance(value, int | float) and not isinstance(value, bool):
            _check_range(value, f.metadata, where, prefix + name)
        elif f.metadata and isinstance(value, tuple) and f.metadata.get("lo") is not None:
            for i, v in enumerate(value):
                _check_range(v, f.metadata, where, f"{prefix}{name}[{i}]")
        kwargs[name] = value
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (ValueError, TypeError) as exc:  # __post_init__ cross-field checks
        raise ConfigError(where, prefix.rstrip(".") or "<root>", dict(mapping), str(exc)) from None


# tomllib parses arrays and inline tables recursively; a file nested this deep is not a config anyway.
_TOML_DEPTH_HINT = "arrays or inline tables nested hundreds of levels deep"


def parse_toml(text: str, where: str) -> dict[str, Any]:
    """TOML text -> dict; a syntax error is a `UserError` naming `where` and the line. So are the two
    ways tomllib fails outside its own error type: nesting deeper than Python's recursion limit
    (RecursionError) and an integer of more than 4300 digits (ValueError of int())."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{where}: not valid TOML ({exc}); fix the syntax at that line") from None
    except RecursionError:
        raise UserError(
            f"{where}: not a usable config ({_TOML_DEPTH_HINT}); use flat tables and arrays of numbers"
        ) from None
    except ValueError as exc:  # int("1" * 5000): Python's limit on integer string conversion
        raise UserError(f"{where}: not a usable config ({exc}); use numbers of ordinary size") from None


def decode_utf8(data: bytes, where: str) -> str:
    """Config bytes -> text. TOML is UTF-8 by definition (TOML 1.0, "Spec"); anything else is a
    `UserError` naming the byte, its offset and its line."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise UserError(
            f"{where}: not UTF-8 text (byte 0x{data[exc.start]:02x} at byte offset {exc.start}, line {line});"
            " save the file as UTF-8"
        ) from None


def read_toml(path: str | Path, example: str) -> dict[str, Any]:
    """Read a TOML config file; a missing or unreadable file, a directory, text that is not UTF-8 or bad
    syntax is a `UserError` with the fix (`example` names a config that exists, e.g.
    configs/pendulum.toml)."""
    p = Path(path)
    data = read_bounded(p, "config file", f"pass a .toml file (e.g. {example})")
    return parse_toml(decode_utf8(data, str(p)), str(p))
