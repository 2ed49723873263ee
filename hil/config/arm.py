"""A `tbg-hil simulate` arm config: a URDF arm under computed torque (27) with one TBG law (10)
(Theorem 3.2) per joint, as in the paper's Sec. IV.A.2 (Fig. 2).

Tables: `[arm]` the arm itself (urdf, gravity, q_i, q_d, t_i, t_f, the horizon t_end, the integrator's
tolerances and the settling threshold eps); `[controller]` and `[tbg]` in the vocabulary that run,
simulate and compare share (hil.config.vocabulary): law = "linear" (or any registered law that
follows a TBG) with its gains, and kind = "poly" | "optimal", degree, Q, R. The [arm] keys of the first
version (K_f, tbg, degree) name their new place.

Angles are radians, given as numbers or as exact multiples of pi written as strings ("pi/3", "-pi/4",
"2*pi/5", "0"), so that a config can copy the paper's q_i and q_d character for character.
`urdf = "pa10"` is the packaged PA-10 (hil/data/pa10.urdf); any other value is a path, relative to
the config file's directory unless absolute.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from hil import laws
from hil.config import vocabulary
from hil.config.overrides import apply_overrides
from hil.config.schema import from_mapping, read_toml, rng
from hil.config.vocabulary import TBGConfig
from hil.errors import ConfigError, UserError
from hil.files import read_bounded
from hil.models.rigid_body import RigidBodyModel
from hil.models.robots import urdf_path

_ANGLE = re.compile(r"^\s*([+-])?\s*(\d+(?:\.\d*)?|\.\d+)?\s*(\*?\s*pi)?\s*(?:/\s*(\d+(?:\.\d*)?))?\s*$")


@dataclass(frozen=True)
class ArmSpec:
    """The validated `[arm]` table. tau_s = t_f - t_i is the TBG's settling time."""

    q_i: tuple[float, ...]
    q_d: tuple[float, ...]
    urdf: str = "pa10"
    gravity: float = field(default=9.81, metadata=rng(lo=0, unit="m/s^2"))
    t_i: float = field(default=0.0, metadata=rng(lo=0, unit="s"))
    t_f: float = field(default=3.0, metadata=rng(lo=0, lo_open=True, unit="s"))
    t_end: float = field(default=4.0, metadata=rng(lo=0, lo_open=True, unit="s"))
    rtol: float = field(default=1e-9, metadata=rng(lo=0, lo_open=True, hi=1e-2))
    atol: float = field(default=1e-11, metadata=rng(lo=0, lo_open=True, hi=1e-2))
    dt_out: float = field(default=1e-3, metadata=rng(lo=0, lo_open=True, hi=0.1, unit="s"))
    eps: float = field(default=1e-2, metadata=rng(lo=0, lo_open=True, unit="rad"))

    @property
    def tau_s(self) -> float:
        return self.t_f - self.t_i


@dataclass(frozen=True, slots=True)
class ArmLawKeys:
    """The command's own [controller] keys: the law, any registered law that follows a TBG (default
    Theorem 3.2's "linear", the paper's Fig. 2); its gains are keys of the same table."""

    law: str = "linear"


# the first version's [arm] keys -> where they are now
MOVED_ARM_KEYS = {"K_f": "[controller] K_f", "tbg": "[tbg] kind", "degree": "[tbg] degree"}
SECTIONS = ("arm", "controller", "tbg")


@dataclass(frozen=True)
class ArmConfig:
    """The arm (`spec`), its URDF, the [tbg] table, the law of [controller] and every registered law's
    validated parameters (hil.config.vocabulary.controller_section)."""

    spec: ArmSpec
    urdf_path: Path
    where: str  # the file (and overrides) for messages
    tbg: TBGConfig = field(default_factory=lambda: TBGConfig(kind="poly"))
    law: str = "linear"
    law_params: Mapping[str, Any] = field(default_factory=dict)

    @property
    def K_f(self) -> tuple[float, ...]:
        """Theorem 3.2's tracking gains of [controller] (default poles -1, -2: the paper's [2, 3])."""
        p = self.law_params.get("linear")
        return tuple(float(k) for k in laws.default_K_f(2, p.K_f if p is not None else None))


def has_arm_table(path: Path | None) -> bool:
    """True if `path` is a readable TOML file with an [arm] table (anything else: let the caller's own
    loader report the problem)."""
    try:
        if path is None or not Path(path).is_file():
            return False
    except OSError:  # e.g. an override too long to be a file name
        return False
    try:
        return "arm" in tomllib.loads(read_bounded(path, "config file", "").decode("utf-8"))
    except (UserError, UnicodeDecodeError, tomllib.TOMLDecodeError, RecursionError, ValueError):
        return False


def parse_angle(value: Any, where: str, key: str) -> float:
    """A number, or a string k*pi/m (k, m optional, e.g. "-pi/4"), in radians."""
    if isinstance(value, int | float) and not isinstance(value, bool):
        if not math.isfinite(value):
            raise ConfigError(where, key, value, "expected a finite angle [rad]")
        return float(value)
    m = _ANGLE.match(value) if isinstance(value, str) else None
    if m is None or (m.group(2) is None and m.group(3) is None) or (m.group(3) is None and m.group(4)):
        raise ConfigError(where, key, value, 'expected an angle in rad: a number or "pi/3", "-2*pi/5"')
    k = float(m.group(2)) if m.group(2) else 1.0
    x = k * (math.pi if m.group(3) else 1.0) / (float(m.group(4)) if m.group(4) else 1.0)
    return -x if m.group(1) == "-" else x


def load_arm(path: Path, overrides: list[str] = ()) -> ArmConfig:  # type: ignore[assignment]
    """Read, override (`section.key=value`), validate. Errors are one-line `ConfigError`s naming file,
    key, value and fix."""
    data = read_toml(path, "configs/pa10_fig2.toml")
    if overrides:
        data = apply_overrides(data, list(overrides))
    where = str(path) + (f" (with overrides {' '.join(overrides)})" if overrides else "")
    unknown = sorted(set(data) - set(SECTIONS))
    if unknown:
        raise ConfigError(
            where, unknown[0], "...", "an arm config for simulate has only [arm], [controller] and [tbg] "
            "(a [[joint]] config is for tbg-hil run)",
        )  # fmt: skip
    table = dict(data["arm"]) if isinstance(data["arm"], dict) else data["arm"]
    if isinstance(table, dict):
        for key, now in MOVED_ARM_KEYS.items():
            if key in table:
                raise ConfigError(where, f"arm.{key}", table[key], f"this key moved to {now}")
        for key in ("q_i", "q_d"):
            if isinstance(table.get(key), list):
                table[key] = [parse_angle(v, where, f"arm.{key}[{i}]") for i, v in enumerate(table[key])]
    spec = from_mapping(ArmSpec, table, where, prefix="arm.")
    controller, params = vocabulary.controller_section(data, where, ArmLawKeys, use="arm")
    vocabulary.check_law(controller.law, params[controller.law], 2, where)
    tbg = vocabulary.tbg_section(data, where, TBGConfig)
    urdf = urdf_path(spec.urdf, Path(path).resolve().parent)
    if not urdf.is_file():
        raise ConfigError(where, "arm.urdf", spec.urdf, f'no such file {urdf}; use "pa10" or a URDF path')
    _check_times(spec, where)
    try:
        tbg.build(2, spec.tau_s, spec.t_i, where)  # a bad degree / Q fails here, before the model loads
    except ValueError as exc:
        raise ConfigError(where, "tbg", dict(data.get("tbg", {})), str(exc)) from None
    return ArmConfig(spec, urdf, where, tbg, controller.law, params)


def _check_times(spec: ArmSpec, where: str) -> None:
    if spec.t_f <= spec.t_i:
        raise ConfigError(where, "arm.t_f", spec.t_f, f"the TBG must end after t_i = {spec.t_i} s")
    if spec.t_end < spec.t_f:
        raise ConfigError(where, "arm.t_end", spec.t_end, f"simulate at least to t_f = {spec.t_f} s")


def check_against_model(cfg: ArmConfig, model: RigidBodyModel) -> None:
    """q_i, q_d: one angle per joint of the URDF, inside its position limits."""
    spec, where = cfg.spec, cfg.where
    for key in ("q_i", "q_d"):
        q = getattr(spec, key)
        if len(q) != model.n:
            raise ConfigError(
                where,
                f"arm.{key}",
                list(q),
                f"give {model.n} angles, one per joint {list(model.joints.names)}",
            )
        for j, (x, lo, hi) in enumerate(zip(q, model.joints.lower, model.joints.upper, strict=True)):
            if not lo <= x <= hi:
                raise ConfigError(
                    where,
                    f"arm.{key}[{j}]",
                    x,
                    f"joint {model.joints.names[j]} of {cfg.urdf_path.name} allows [{lo:.4f}, {hi:.4f}] rad",
                )


def with_spec(cfg: ArmConfig, **changes: Any) -> ArmConfig:
    """A copy with [arm] keys changed; `tbg=TBGConfig(...)`, `law=...` or `law_params={...}` replace
    those instead."""
    own = {k: changes.pop(k) for k in ("tbg", "law", "law_params") if k in changes}
    return replace(cfg, spec=replace(cfg.spec, **changes), **own)
