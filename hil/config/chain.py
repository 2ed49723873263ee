"""`[emulator.chain]` -> `sim_backend.chain.ChainParams`: the TRUE arm of a URDF chain on the emulator.

urdf: a packaged name ("arm2", "omx": hil/data/*.urdf) or a path, relative to the config file's directory
unless absolute (sim_backend takes an absolute path: resolving names is the application's job). gravity
[m/s^2]; mass_scale: one factor per joint's child link (its mass and inertia: the true arm heavier or
lighter than the controller's URDF); theta0: one power-up angle per joint [rad].
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from hil.config.schema import from_mapping
from hil.errors import ConfigError
from hil.models.robots import ROBOTS
from sim_backend.chain import ChainParams, load_chain_model


def config_dir(where: str) -> Path:
    """The directory of the config file that `where` (a ConfigError location) names."""
    return Path(where.split(" (with overrides")[0].split(" [")[0]).resolve().parent


def resolve_urdf(name: str, where: str, key: str) -> Path:
    """A packaged name or a path (relative to the config file); a ConfigError if there is no such file."""
    path = ROBOTS.get(name) or Path(name)
    if not path.is_absolute():
        path = config_dir(where) / path
    if not path.is_file():
        names = ", ".join(repr(k) for k in ROBOTS)
        raise ConfigError(where, key, name, f"no such file {path}; use {names} or a URDF path")
    return path


def chain_params(table: Any, where: str, prefix: str = "emulator.chain.") -> ChainParams:
    """The validated `[emulator.chain]` table, its URDF loaded once to check it (and mass_scale's length)."""
    if not isinstance(table, Mapping):
        raise ConfigError(where, prefix.rstrip("."), table, "expected a table [emulator.chain] with urdf")
    if "urdf" not in table:
        raise ConfigError(where, prefix + "urdf", None, 'give the true arm\'s URDF, e.g. urdf = "omx"')
    raw = dict(table)
    raw["urdf"] = str(resolve_urdf(str(raw["urdf"]), where, prefix + "urdf"))
    try:
        params = from_mapping(ChainParams, raw, where, prefix)
        load_chain_model(params)
    except ValueError as exc:
        key, _, fix = str(exc).partition(": ")
        raise ConfigError(where, prefix + key, table.get(key), fix or str(exc)) from None
    return params
