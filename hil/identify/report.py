"""From the fit to what `run` reads: the estimates with 95 % intervals, the warnings for poorly determined
ones, the TOML fragment ([motor], [model], [controller] velocity_truncated) and its loader for
`run --params FILE`.

Mapping (hil.identify.fit's groups to the config's keys; l, g and k_t are fixed, from the config):
m = m g l / (g l); rotor_inertia = J - m l^2; damping k = (b - friction_viscous) / l^2 (the gear's
viscous friction is kept from the config: at the joint it is indistinguishable from the drag; when the
fitted b is below it, the whole b goes to friction_viscous and k = 0, so no negative drag is written);
R = k_t / a; mount_angle wrapped to (-pi, pi].

Every one of these comes from the main fit (result.model_fit), with its interval, whichever friction model
hil.identify.friction_fit chose: the richer friction is fitted on that rigid body, not with it. Only the
friction rows follow the choice: friction_coulomb from the richer fit when it is chosen, and the friction_*
terms beyond Coulomb-viscous (hil.identify.friction_report).
"""

from __future__ import annotations

import datetime as _dt
import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hil.config.app import AppConfig
from hil.errors import UserError
from hil.files import read_bounded

Z95 = 1.959964
WARN_REL = 0.10  # relative 95 % half-width above which an estimate is flagged
PARAM_SECTIONS = ("motor", "model", "controller")


@dataclass(frozen=True, slots=True)
class Estimate:
    """One config key's value, its 95 % half-width (0 for fixed values) and where it comes from."""

    key: str
    value: float
    half_width: float
    unit: str
    source: str  # "fit", "breakaway", "velocity check", or "fixed: ..." for values taken as given

    @property
    def relative(self) -> float:
        return abs(self.half_width / self.value) if self.value else math.inf

    @property
    def fixed(self) -> bool:
        return self.source.startswith("fixed")

    @property
    def constrained(self) -> bool:
        """Set by a physical bound (a drag of 0), not estimated: no interval."""
        return self.source.startswith("constrained")


def _propagate(fit: Any, f: Callable[[dict[str, float]], float]) -> tuple[float, float]:
    """f(params) and its 95 % half-width by linear propagation of the fit's covariance."""
    p = dict(fit.params)
    value = f(p)
    grad = np.zeros(len(fit.free))
    for i, name in enumerate(fit.free):
        h = 1e-6 * max(abs(p[name]), 1e-6)
        q = dict(p)
        q[name] = p[name] + h
        grad[i] = (f(q) - value) / h
    return value, Z95 * math.sqrt(max(float(grad @ fit.cov @ grad), 0.0))


def estimates(cfg: AppConfig, result: Any, anchor: str) -> list[Estimate]:
    """The config keys identify writes, in order (see the module docstring for the mapping)."""
    from hil.wiring.experiment import motor_model

    fit, model, motor = result.model_fit, result.model, motor_model(cfg, result.joint)
    choice = getattr(result, "friction", None)  # hil.identify.friction_fit: the richer model if supported
    rich = choice is not None and choice.chosen == "stribeck-load"
    g, l, fv, kt = model.gravity, model.length, motor.friction_viscous, motor.k_t
    out = []

    def add(
        key: str, f: Callable[[dict[str, float]], float], unit: str, source: str = "fit", of: Any = fit
    ) -> None:
        value, hw = _propagate(of, f)
        out.append(Estimate(key, value, hw, unit, source))

    scale = "fixed: datasheet stall torque k_t/R" if anchor == "motor" else "fixed: [model] mass (weighed)"
    # Without the mass anchor the torque scale k_t/R is assumed, not observed: every torque-derived value
    # scales with its error (a 10 % k_t error moves mass, inertia, friction and drag by 10 %), which no
    # interval below contains. Say so on each of them instead of a bare "fit".
    torque = "fit; scales with the assumed k_t/R (unobservable without --anchor mass)"
    torque = torque if anchor == "motor" else "fit"
    out.append(Estimate("motor.k_t", kt, 0.0, "N m/A", "fixed: config (only k_t/R is observable)"))
    add("motor.k_e", lambda p: p["k_e"], "V s/rad")
    if anchor == "motor":
        out.append(Estimate("motor.R", motor.R, 0.0, "ohm", scale))
    else:
        add("motor.R", lambda p: kt / p["a"], "ohm")
    # the richer model's Coulomb level, when chosen, is fitted with its terms on the main fit's rigid body
    given = "; its interval given the main fit's rigid body (Stribeck + load model)" if rich else ""
    coulomb_fit = choice.rich if rich else fit
    add("motor.friction_coulomb", lambda p: p["coulomb"], "N m", torque + given, of=coulomb_fit)
    b, b_hw = _propagate(fit, lambda p: p["b"])
    drag_free = b < fv  # the joint's whole viscous term is below the config's gear share: no room for a drag
    if drag_free:
        # only b = k l^2 + b_f is observable: keep it whole in the gear's term, never a negative drag
        note = f"{torque}; the joint's whole viscous term b (below the config's friction_viscous: k = 0)"
        out.append(Estimate("motor.friction_viscous", max(b, 0.0), b_hw, "N m s/rad", note))
    else:
        kept = "fixed: config (not separable from damping)"
        out.append(Estimate("motor.friction_viscous", fv, 0.0, "N m s/rad", kept))
    if anchor == "mass":
        out.append(Estimate("model.mass", model.mass, 0.0, "kg", scale))
    else:
        add("model.mass", lambda p: p["mgl"] / (g * l), "kg", torque)
    out.append(Estimate("model.length", l, 0.0, "m", "fixed: config (measure it)"))
    if drag_free:
        out.append(Estimate("model.damping", 0.0, 0.0, "kg/s", "constrained: 0 (see motor.friction_viscous)"))
    else:
        add("model.damping", lambda p: (p["b"] - fv) / l**2, "kg/s", torque)
    add("model.rotor_inertia", lambda p: p["J"] - p["mgl"] * l / g, "kg m^2", torque)
    add("model.mount_angle", lambda p: math.remainder(p["mount"], 2 * math.pi), "rad")
    if choice is not None:
        from hil.identify.friction_report import friction_rows

        for k, v, sd, unit, src in friction_rows(choice):
            hw = Z95 * sd
            if v > 0 and hw / v > WARN_REL and src.startswith("fit"):
                # no warning: the richer terms trade against each other over a bench pendulum's readings
                # (K_c against K_cs, the Stribeck decay against the load terms), and what the data pin is
                # the budget they sum to, which the held-out check judged (hil.identify.friction_fit)
                src += f"; poorly determined alone (+-{100 * hw / v:.0f} %): only the budget it adds to is"
            out.append(Estimate(k, v, hw, unit, src))
    return out


RICH_FRICTION = ("motor.friction_stribeck", "motor.friction_load_")  # the richer model's terms (prefixes)


def warnings(ests: list[Estimate], result: Any) -> list[str]:
    """Poorly determined estimates (relative 95 % half-width above WARN_REL), unphysical values, and a
    residual far above the quantization's (the model does not explain the data)."""
    out = []
    for e in ests:
        if e.fixed or e.constrained or e.key == "model.mount_angle":
            continue
        if e.value <= 0:
            out.append(f"{e.key} = {e.value:.4g} {e.unit} is not physical: the model does not fit this rig")
        elif e.relative > WARN_REL and not e.key.startswith(RICH_FRICTION):  # their note says it
            out.append(
                f"{e.key} is poorly determined: +-{100 * e.relative:.0f} % (95 %); "
                "repeat with a larger --max-duty or longer swings"
            )
    fit = result.model_fit
    if fit is not None and fit.s2 > 25.0:
        out.append(
            f"residual variance {fit.s2:.1f} x the quantization's: "
            "unmodelled dynamics (backlash, a loose horn?)"
        )
    if result.velocity is not None and result.velocity.runs == 0:
        out.append("velocity check: no monotonic run long enough; velocity_truncated kept from the config")
    return out


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(float(f"{float(v):.6g}"))


def toml_fragment(
    cfg: AppConfig, result: Any, ests: list[Estimate], notes: list[str], now: _dt.datetime | None = None
) -> str:
    """The fragment `run --params FILE` reads, with a header: date, servo, supply, anchor, residuals."""
    now = now or _dt.datetime.now(_dt.UTC)
    info, rec, fit = result.servo, result.record, result.model_fit
    volts = float(np.nanmedian(np.concatenate([t.voltage for t in rec.traces])))
    servo = f"{info.model_name} ({info.model_number})" if info else "?"
    firmware = info.firmware if info is not None and info.firmware is not None else "?"
    lines = [
        f"# tbg-hil identify, {now.strftime('%Y-%m-%d %H:%M:%S')} UTC, config {cfg.source}",
        f"# servo ID {result.joint.id}, model {servo}, firmware {firmware}, supply {volts:.1f} V",
        f"# sequence {rec.duration:.1f} s of servo time; residual RMS {fit.rms_theta * 1e3:.3f} mrad, "
        f"{fit.rms_omega:.4f} rad/s (variance {fit.s2:.2f} x quantization)",
    ]
    if result.stiction is not None and math.isfinite(result.stiction.value):
        lines.append(f"# breakaway (static friction) {result.stiction.value:.4f} N m (not in the model)")
    if getattr(result, "friction", None) is not None:
        lines.append(f"# {result.friction.verdict()}")
    if result.velocity is not None:
        lines.append(
            f"# Present Velocity reads {result.velocity.offset_lsb:+.2f} LSB on average against the position"
        )
    lines += [f"# warning: {w}" for w in notes]
    sections: dict[str, list[str]] = {"motor": [], "model": []}
    for e in ests:
        section, key = e.key.split(".", 1)
        hw = "fixed" if e.fixed else ("at its bound" if e.constrained else f"+- {e.half_width:.3g} (95 %)")
        sections[section].append(f"{key} = {_toml_value(e.value)}  # [{e.unit}] {hw}; {e.source}")
    for name, rows in sections.items():
        lines += ["", f"[{name}]", *rows]
    if result.velocity is not None and result.velocity.runs:
        lines += [
            "",
            "[controller]",
            f"velocity_truncated = {_toml_value(result.velocity.truncated)}  # velocity check",
        ]
    return "\n".join(lines) + "\n"


def params_overrides(path: str | Path) -> list[str]:
    """`section.key=value` overrides from an identify fragment (applied before the command line's own)."""
    p = Path(path)
    raw = read_bounded(p, "file", f"write one with `tbg-hil identify --out {path}`", label=f"--params {path}")
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError, RecursionError, ValueError) as exc:
        raise UserError(f"--params {path}: not a readable TOML file ({exc})") from None
    out = []
    for section, table in data.items():
        if section not in PARAM_SECTIONS or not isinstance(table, dict):
            raise UserError(
                f"--params {path}: [{section}] is not an identify section; "
                f"allowed: {', '.join(PARAM_SECTIONS)}"
            )
        for key, value in table.items():
            if not isinstance(value, bool | int | float):
                raise UserError(
                    f"--params {path}: {section}.{key} = {value!r}: expected a number or true/false"
                )
            out.append(f"{section}.{key}={_toml_value(value)}")
    return out
