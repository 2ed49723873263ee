"""The `tbg-hil run` configuration: a TOML file -> validated, frozen dataclasses.

Sections (all optional; defaults are the paper's Sec. IV.B experiment on the embedded emulator):
[experiment] backend, port, timing, target; [controller] the TBG law (Theorem 3.2 or 3.3, Prop. 3.4 or
3.5); [model] the controller's pendulum model (hil.pendulum.PendulumParams); [limits] safety limits;
[recording]; [emulator] the true plant and emulated servo (validated by sim_backend.EmulatorConfig);
[motor] overrides for the driver's DC-motor model; [sequence] the multi-start run of Fig. 4;
[polyakov] the parameters of law = "polyakov" (Polyakov's fixed-time ILF law, the paper's Fig. 4(c));
[comparison] other laws `tbg-hil run` repeats the same experiment with (Fig. 4(b) against 4(c)).

Every error names the file, the dotted key, the value and the fix (hil.schema.from_mapping).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from hil.errors import ConfigError
from hil.pendulum import FRICTION_MODES, PendulumParams
from hil.schema import from_mapping, parse_toml, read_toml, rng

DEFAULT_CONFIG_NAME = "pendulum.toml"


@dataclass(frozen=True, slots=True)
class ExperimentConfig:
    """What to run and where: backend, port, loop rate, TBG settling time and target."""

    backend: str = field(default="emulator", metadata=rng(choices=("emulator", "hardware")))
    port: str = ""
    baudrate: int = field(default=3_000_000, metadata=rng(lo=9600, hi=4_500_000, unit="bit/s"))
    protocol: int = field(default=2, metadata=rng(choices=(2,)))
    servo_id: int = field(default=1, metadata=rng(lo=0, hi=252))
    rate_hz: float = field(default=1000.0, metadata=rng(lo=10.0, hi=4000.0, unit="Hz"))
    tau_s: float = field(default=3.0, metadata=rng(lo=0.05, hi=600.0, unit="s"))
    hold_s: float = field(default=2.0, metadata=rng(lo=0.0, hi=3600.0, unit="s"))
    theta_d: float = field(default=math.pi, metadata=rng(lo=-4 * math.pi, hi=4 * math.pi, unit="rad"))
    settle_angle_tol: float = field(default=0.01, metadata=rng(lo=0.0, lo_open=True, unit="rad"))
    settle_speed_tol: float = field(default=0.05, metadata=rng(lo=0.0, lo_open=True, unit="rad/s"))
    watchdog_s: float = field(default=0.3, metadata=rng(lo=0.0, hi=2.54, unit="s"))
    realtime: bool = True
    cpu: int = field(default=-1, metadata=rng(lo=-1, hi=1023))


@dataclass(frozen=True, slots=True)
class ControllerConfig:
    """The TBG law on e = [q - theta_d, dq].

    law "linear": Theorem 3.2, u = K_t e_i - K_f (e - H e_i), K_f must make A - B K_f Hurwitz.
    law "super_twisting": Theorem 3.3 with gains k1, k2 and K_fr (n - 1 = 1 entries).
    law "polyakov": Polyakov's fixed-time ILF law (hil.baselines.PolyakovILF, parameters in [polyakov])
    on the same e, feeding v of the computed torque; a comparison law with no reference trajectory (the
    Fig. 4 sequence still reaches each start with the TBG law).
    tbg "optimal": Prop. 3.5 with polynomial degree `degree` (the paper uses s = 8); "poly": Prop. 3.4.
    Q (diagonal) and R weigh Prop. 3.5's cost (21).
    friction_compensation: "reference" (feed-forward tau_f(dq_ref) in the computed torque, the driver's
    own compensation off), "measured" (the driver's, from the measured velocity) or "off"; see
    hil.pendulum. friction_deadband [rad]: in regulation (t >= t_f, or law "polyakov") no compensation
    once |e1| is below it, so the static friction holds the target without a limit cycle.
    sampling: "zoh" takes the TBG feed-forward at mid-cycle (the servo holds each command one period,
    hil.control.Sampling); "none" samples the continuous law naively.
    velocity_truncated: the servo's Present Velocity truncates toward zero (the emulator's model of the
    firmware; an assumption to check on a real MX-28), so mode "reference" corrects the back-EMF term for
    up to one reading step (hil.pendulum.FrictionCompensation); false: no such correction.
    """

    law: str = field(default="super_twisting", metadata=rng(choices=("linear", "super_twisting", "polyakov")))
    tbg: str = field(default="optimal", metadata=rng(choices=("optimal", "poly")))
    degree: int = field(default=8, metadata=rng(lo=6, hi=20))
    K_f: tuple[float, float] = (11.0, 1.1)
    k1: float = field(default=5.0, metadata=rng(lo=0.0, lo_open=True))
    k2: float = field(default=10.0, metadata=rng(lo=0.0, lo_open=True))
    K_fr: tuple[float] = (6.0,)
    Q: tuple[float, float] = (1.0, 1.0)
    R: float = field(default=1.0, metadata=rng(lo=0.0, lo_open=True))
    friction_compensation: str = field(default="reference", metadata=rng(choices=FRICTION_MODES))
    friction_deadband: float = field(default=0.003, metadata=rng(lo=0.0, hi=0.5, unit="rad"))
    sampling: str = field(default="zoh", metadata=rng(choices=("zoh", "none")))
    velocity_truncated: bool = True


@dataclass(frozen=True, slots=True)
class PolyakovConfig:
    """Polyakov's ILF law (hil.baselines.PolyakovILF) for law = "polyakov": base gains K, exponents mu0,
    mu_inf, decay rate alpha, and the time scale w that makes it a nominal `nominal_s` [s] law.

    tuning "first_start": w such that, on the double integrator (Euler, 1 ms, ||e|| < 1e-2), it settles
    in nominal_s from the first move's start, e = [q0 - theta_d, 0] with q0 the first [sequence] start
    (or `tune_from` = [e1, e2] if given); "bound": w such that Polyakov's settling-time bound equals
    nominal_s (far faster in practice and, for the pendulum, beyond the MX-28's torque and speed)."""

    K: tuple[float, float] = (2.0, 3.0)
    mu0: float = field(default=0.5, metadata=rng(lo=0.0, lo_open=True, hi=1.0))
    mu_inf: float = field(default=-0.5, metadata=rng(lo=-1.0, lo_open=True, hi=0.0, hi_open=True))
    alpha: float = field(default=1.0, metadata=rng(lo=0.0, lo_open=True))
    tuning: str = field(default="first_start", metadata=rng(choices=("first_start", "bound")))
    nominal_s: float = field(default=3.0, metadata=rng(lo=0.05, hi=600.0, unit="s"))
    tune_from: tuple[float, ...] = ()


@dataclass(frozen=True, slots=True)
class ComparisonConfig:
    """Laws to repeat the same experiment with, each a separate run (connect .. safe stop) on the same
    backend; `--plot` overlays them (Fig. 4(b) and (c)). Only "polyakov" is available."""

    laws: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for law in self.laws:
            if law != "polyakov":
                raise ValueError(f'comparison law {law!r} is not available: use laws = ["polyakov"]')


@dataclass(frozen=True, slots=True)
class LimitsConfig:
    """Safety limits. Any violation ends the run through safe stop, with the limit named.

    angle_window: allowed pendulum angle q [rad] (0 hanging); speed_max [rad/s]; torque_max [N m]
    (0 = the servo's capability at the measured voltage); a torque demand clamped for longer than
    torque_clamp_trip_s [s] is a violation; max_run_s [s] bounds the whole run; max_missed_reads
    consecutive failed reads mean the link is lost; feasibility_margin: the fraction of the servo's
    capability the planned reference may use.
    """

    angle_window: tuple[float, float] = (-1.6, 7.9)
    speed_max: float = field(default=8.0, metadata=rng(lo=0.0, lo_open=True, unit="rad/s"))
    torque_max: float = field(default=0.0, metadata=rng(lo=0.0, hi=10.0, unit="N m"))
    torque_clamp_trip_s: float = field(default=0.25, metadata=rng(lo=0.0, unit="s"))
    max_run_s: float = field(default=60.0, metadata=rng(lo=0.1, unit="s"))
    max_missed_reads: int = field(default=5, metadata=rng(lo=1, hi=1000))
    feasibility_margin: float = field(default=0.8, metadata=rng(lo=0.05, hi=1.0))

    def __post_init__(self) -> None:
        lo, hi = self.angle_window
        if not lo < hi:
            raise ValueError(f"angle_window must be [low, high] with low < high, got {self.angle_window}")


@dataclass(frozen=True, slots=True)
class RecordingConfig:
    """Where the run goes: a Parquet file (empty = none unless --record) and the Rerun mode."""

    path: str = ""
    rerun: str = field(default="off", metadata=rng(choices=("off", "save", "serve", "connect", "spawn")))
    rerun_target: str = ""


@dataclass(frozen=True, slots=True)
class SequenceConfig:
    """Fig. 4: start angles q0 [rad] run in sequence. Each start is reached first (a TBG move of
    reach_tau_s [s], then reach_hold_s [s] at rest), then the experiment's tau_s move to theta_d and its
    hold. Starts are at rest: a TBG move ends with zero velocity."""

    starts: tuple[float, ...] = ()
    reach_tau_s: float = field(default=2.0, metadata=rng(lo=0.05, unit="s"))
    reach_hold_s: float = field(default=0.5, metadata=rng(lo=0.0, unit="s"))


@dataclass(frozen=True, slots=True)
class AppConfig:
    """The whole configuration. `emulator` and `motor` stay mappings here: their schemas belong to
    sim_backend.EmulatorConfig and drivers.motor_model, which validate them when they are built."""

    source: str
    experiment: ExperimentConfig = field(default_factory=ExperimentConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    model: PendulumParams = field(default_factory=PendulumParams)
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    recording: RecordingConfig = field(default_factory=RecordingConfig)
    sequence: SequenceConfig | None = None
    polyakov: PolyakovConfig = field(default_factory=PolyakovConfig)
    comparison: ComparisonConfig = field(default_factory=ComparisonConfig)
    emulator: Mapping[str, Any] = field(default_factory=dict)
    motor: Mapping[str, Any] = field(default_factory=dict)


_SECTIONS: dict[str, type] = {
    "experiment": ExperimentConfig,
    "controller": ControllerConfig,
    "model": PendulumParams,
    "limits": LimitsConfig,
    "recording": RecordingConfig,
    "sequence": SequenceConfig,
    "polyakov": PolyakovConfig,
    "comparison": ComparisonConfig,
}
_RAW_SECTIONS = ("emulator", "motor")


def _check_hurwitz(where: str, K_f: tuple[float, ...]) -> None:
    """Theorem 3.2 needs A - B K_f Hurwitz (A, B of paper (2))."""
    n = len(K_f)
    A = np.diag(np.ones(n - 1), k=1)
    B = np.zeros((n, 1))
    B[-1, 0] = 1.0
    eig = np.linalg.eigvals(A - B @ np.asarray(K_f, dtype=float).reshape(1, n))
    if not np.all(eig.real < 0):
        raise ConfigError(
            where,
            "controller.K_f",
            list(K_f),
            "A - B K_f must be Hurwitz (for n = 2: both gains > 0), e.g. K_f = [11.0, 1.1]",
        )


def _check_polyakov(where: str, cfg: AppConfig) -> None:
    """The [polyakov] law must be constructible (K Hurwitz, alpha in range) and its tuning point known."""
    from hil.baselines import PolyakovILF

    p = cfg.polyakov
    try:
        PolyakovILF(p.K, p.mu0, p.mu_inf, p.alpha)
    except ValueError as exc:
        raise ConfigError(where, "polyakov", {"K": list(p.K), "alpha": p.alpha}, str(exc)) from None
    if p.tune_from and len(p.tune_from) != 2:
        raise ConfigError(
            where,
            "polyakov.tune_from",
            list(p.tune_from),
            "give [e1, e2] = [q0 - theta_d, dq0], or leave it out",
        )
    if p.tuning == "first_start" and not p.tune_from and (cfg.sequence is None or not cfg.sequence.starts):
        raise ConfigError(
            where,
            "polyakov.tuning",
            p.tuning,
            "'first_start' needs [sequence] starts or polyakov.tune_from = [e1, e2]; or use tuning = 'bound'",
        )


def _check_string_choices(section: object, where: str, prefix: str) -> None:
    """hil.schema checks `choices` for numbers only; strings with a choice list are checked here."""
    for f in dataclasses.fields(section):  # type: ignore[arg-type]
        choices = f.metadata.get("choices") if f.metadata else None
        value = getattr(section, f.name)
        if choices is not None and isinstance(value, str) and value not in choices:
            raise ConfigError(where, prefix + f.name, value, "use one of " + ", ".join(map(repr, choices)))


def config_from_mapping(data: Mapping[str, Any], where: str) -> AppConfig:
    """Validate a parsed TOML document."""
    unknown = sorted(set(data) - set(_SECTIONS) - set(_RAW_SECTIONS))
    if unknown:
        known = ", ".join(f"[{s}]" for s in (*_SECTIONS, *_RAW_SECTIONS))
        raise ConfigError(where, unknown[0], data[unknown[0]], f"unknown section; known sections: {known}")
    kwargs: dict[str, Any] = {}
    for name, cls in _SECTIONS.items():
        if name in data:
            kwargs[name] = from_mapping(cls, data[name], where, prefix=f"{name}.")
            _check_string_choices(kwargs[name], where, f"{name}.")
    for name in _RAW_SECTIONS:
        if name in data:
            if not isinstance(data[name], Mapping):
                raise ConfigError(where, name, data[name], f"expected a table [{name}]")
            kwargs[name] = dict(data[name])
    cfg = AppConfig(source=where, **kwargs)
    _check_hurwitz(where, cfg.controller.K_f)
    if cfg.controller.law == "polyakov" or cfg.comparison.laws:
        _check_polyakov(where, cfg)
    if cfg.experiment.backend == "hardware" and not cfg.experiment.port:
        raise ConfigError(
            where, "experiment.port", "", "backend = 'hardware' needs a port, e.g. port = '/dev/ttyUSB0'"
        )
    return cfg


def load_config(path: str | Path | None = None) -> AppConfig:
    """Read and validate a config file; None = the packaged default (hil/data/pendulum.toml)."""
    if path is None:
        text = resources.files("hil").joinpath("data", DEFAULT_CONFIG_NAME).read_text(encoding="utf-8")
        return loads_config(text, f"<default {DEFAULT_CONFIG_NAME}>")
    return config_from_mapping(read_toml(path, "configs/pendulum.toml"), str(path))


def loads_config(text: str, where: str = "<string>") -> AppConfig:
    return config_from_mapping(parse_toml(text, where), where)
