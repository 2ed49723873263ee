"""`section.key=value` overrides on the command line, applied to a parsed TOML document before it is
validated (so an override is checked exactly like the file's own value)."""

from __future__ import annotations

import copy
import tomllib
from collections.abc import Mapping, Sequence
from typing import Any

from hil.errors import UserError

MAX_OVERRIDE_CHARS = 4096


def looks_like_override(text: str) -> bool:
    """`a.b=...` (a dotted key, then '='), as opposed to a file name."""
    key, sep, _ = text.partition("=")
    return bool(sep) and bool(key.strip()) and "/" not in key and all(part.strip() for part in key.split("."))


def parse_override(text: str) -> tuple[list[str], Any]:
    """`section.key=value` with a TOML value, e.g. `tbg.tau_s=4` or `simulation.x0=[1, 0]`; a bare word is
    taken as a string (`controller.law=linear`)."""
    if len(text) > MAX_OVERRIDE_CHARS:
        key = text.partition("=")[0][:80]
        raise UserError(
            f"override {key}=... has {len(text)} characters, at most {MAX_OVERRIDE_CHARS}: put the value in "
            "the config file instead"
        )
    if "=" not in text:
        raise UserError(f"override {text!r}: write it as section.key=value, e.g. experiment.tau_s=4")
    key, value = text.split("=", 1)
    keys = [k.strip() for k in key.strip().split(".")]
    if not all(keys):
        raise UserError(f"override {text!r}: the key must be section.key, e.g. experiment.tau_s=4")
    try:
        parsed = tomllib.loads(f"v = {value.strip()}")["v"]
    except (tomllib.TOMLDecodeError, RecursionError, ValueError):  # ValueError: an int over 4300 digits
        parsed = value.strip()
    return keys, parsed


def apply_overrides(data: Mapping[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """A copy of `data` with each override set (tables created as needed)."""
    out = copy.deepcopy(dict(data))
    for ov in overrides:
        keys, value = parse_override(ov)
        node: Any = out
        for k in keys[:-1]:
            node = node.setdefault(k, {})
            if not isinstance(node, dict):
                raise UserError(f"override {ov!r}: {k} is not a table")
        node[keys[-1]] = value
    return out
