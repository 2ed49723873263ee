"""The `tbg-hil run` configuration: a TOML file -> validated, frozen dataclasses.

Sections (all optional; defaults are the paper's Sec. IV.B experiment on the embedded emulator):
[experiment] backend, port, timing, target; [controller] the TBG law (Theorem 3.2 or 3.3, Prop. 3.4 or
3.5); [model] the controller's pendulum model (hil.models.pendulum.PendulumParams); [limits] safety limits;
[recording]; [emulator] the true plant and emulated servo (validated by sim_backend.EmulatorConfig);
[motor] overrides for the driver's DC-motor model; [sequence] the multi-start run of Fig. 4;
[polyakov] the parameters of law = "polyakov" (Polyakov's fixed-time ILF law, the paper's Fig. 4(c));
[comparison] other laws `tbg-hil run` repeats the same experiment with (Fig. 4(b) against 4(c)).

Every error names the file, the dotted key, the value and the fix (hil.config.schema.from_mapping).
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from hil import laws
from hil.config.overrides import apply_overrides
from hil.config.schema import from_mapping, parse_toml, read_toml, rng
from hil.config.vocabulary import TBGConfig
from hil.errors import ConfigError
from hil.models.pendulum import FRICTION_MODES, PendulumParams

DEFAULT_CONFIG_NAME = "pendulum.toml"
ACTUATIONS = ("auto", "pwm", "current")


def _check_servo(servo: str | None, actuation: str | None) -> None:
    """A servo model the driver ships (drivers/models) and an actuation it has ("key: fix" ValueErrors)."""
    from drivers.models import model_by_name, model_names

    if servo is not None and model_by_name(servo) is None:
        raise ValueError(f"servo: {servo!r} is not a shipped model; use one of {', '.join(model_names())}")
    if actuation is not None and actuation not in ACTUATIONS:
        raise ValueError(f"actuation: {actuation!r}; use one of {', '.join(ACTUATIONS)}")


@dataclass(frozen=True, slots=True)
class ExperimentConfig:
    """What to run and where: backend, port, loop rate, TBG settling time and target."""

    backend: str = field(default="emulator", metadata=rng(choices=("emulator", "hardware")))
    port: str = ""
    baudrate: int = field(default=3_000_000, metadata=rng(lo=9600, hi=4_500_000, unit="bit/s"))
    protocol: int = field(default=2, metadata=rng(choices=(2,)))
    servo_id: int = field(default=1, metadata=rng(lo=0, hi=252))
    # the servo model (drivers/models), checked against Model Number at connect, and how torque reaches
    # it: "auto" = current mode where the model senses current, else PWM + the motor model
    servo: str = "MX-28"
    actuation: str = "auto"
    rate_hz: float = field(default=1000.0, metadata=rng(lo=10.0, hi=4000.0, unit="Hz"))
    tau_s: float = field(default=3.0, metadata=rng(lo=0.05, hi=600.0, unit="s"))
    hold_s: float = field(default=2.0, metadata=rng(lo=0.0, hi=3600.0, unit="s"))
    theta_d: float = field(default=math.pi, metadata=rng(lo=-4 * math.pi, hi=4 * math.pi, unit="rad"))
    settle_angle_tol: float = field(default=0.01, metadata=rng(lo=0.0, lo_open=True, unit="rad"))
    settle_speed_tol: float = field(default=0.05, metadata=rng(lo=0.0, lo_open=True, unit="rad/s"))
    watchdog_s: float = field(default=0.3, metadata=rng(lo=0.0, hi=2.54, unit="s"))  # 0: off (warned)
    realtime: bool = True
    cpu: int = field(default=-1, metadata=rng(lo=-1, hi=1023))

    def __post_init__(self) -> None:
        _check_servo(self.servo, self.actuation)


@dataclass(frozen=True, slots=True)
class ControllerConfig:
    """The run's controller: computed torque (27) with a registered law (hil.laws.registry) on e = [q -
    theta_d, dq].

    law: "linear" (Theorem 3.2: K_f), "super_twisting" (Theorem 3.3: k1, k2, K_fr), "lemma" (Lemma 3.1),
    "polyakov" (Polyakov's fixed-time ILF law, parameters in [polyakov]; a comparison law with no reference
    trajectory: the Fig. 4 sequence still reaches each start with Theorem 3.2), or any registered law. The
    gains of laws whose parameters live in [controller] are keys of this table too (`law_params`).
    friction_compensation: "reference" (feed-forward tau_f(dq_ref) in the computed torque, the driver's
    own compensation off), "measured" (the driver's, from the measured velocity) or "off"; see
    hil.models.pendulum. friction_deadband [rad]: in regulation (t >= t_f, or law "polyakov") no compensation
    once |e1| is below it, so the static friction holds the target without a limit cycle.
    sampling: "zoh" takes the TBG feed-forward at mid-cycle (the servo holds each command one period,
    hil.laws.control.Sampling); "none" samples the continuous law naively.
    velocity_truncated: the servo's Present Velocity truncates toward zero (the emulator's model of the
    firmware; an assumption to check on a real MX-28), so mode "reference" corrects the back-EMF term for
    up to one reading step (hil.models.pendulum.FrictionCompensation); false: no such correction.
    """

    law: str = "super_twisting"
    friction_compensation: str = field(default="reference", metadata=rng(choices=FRICTION_MODES))
    friction_deadband: float = field(default=0.003, metadata=rng(lo=0.0, hi=0.5, unit="rad"))
    sampling: str = field(default="zoh", metadata=rng(choices=("zoh", "none")))
    velocity_truncated: bool = True


@dataclass(frozen=True, slots=True)
class ComparisonConfig:
    """Laws to repeat the same experiment with, each a separate run (connect .. safe stop) on the same
    backend; `--plot` overlays them (Fig. 4(b) and (c)). Available: the registered run laws that follow
    no TBG (Polyakov's)."""

    laws: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        available = [n for n in laws.names("run") if not laws.LAWS[n].uses_tbg]
        for law in self.laws:
            if law not in available:
                use = json.dumps(available)
                raise ValueError(f"comparison law {law!r} is not available: use laws = {use}")


@dataclass(frozen=True, slots=True)
class LimitsConfig:
    """Safety limits. Any violation ends the run through safe stop, with the limit named.

    angle_window: allowed pendulum angle q [rad] (0 hanging); speed_max [rad/s]; torque_max [N m]
    (0 = the servo's capability at the measured voltage); a torque demand clamped for longer than
    torque_clamp_trip_s [s] is a violation; max_run_s [s] bounds the whole run; max_missed_reads
    consecutive failed reads mean the link is lost; feasibility_margin: the fraction of the PWM limit the
    planned reference may use (duty with back-EMF at the reference speed and the friction feed-forward);
    tracking_error_max [rad]: |q - q_ref| beyond it, while a TBG reference is followed, stops a run that
    diverges (a plant far from the model, a weak supply) instead of letting it end off target.
    """

    angle_window: tuple[float, float] = (-1.6, 7.9)
    speed_max: float = field(default=8.0, metadata=rng(lo=0.0, lo_open=True, unit="rad/s"))
    torque_max: float = field(default=0.0, metadata=rng(lo=0.0, hi=10.0, unit="N m"))
    torque_clamp_trip_s: float = field(default=0.25, metadata=rng(lo=0.0, unit="s"))
    max_run_s: float = field(default=60.0, metadata=rng(lo=0.1, hi=86400.0, unit="s"))
    max_missed_reads: int = field(default=5, metadata=rng(lo=1, hi=1000))
    tracking_error_max: float = field(default=0.5, metadata=rng(lo=0.0, lo_open=True, unit="rad"))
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
class JointConfig:
    """One `[[joint]]`: its name (the per-joint telemetry columns' suffix), servo ID, servo model (one of
    drivers/models, default experiment.servo; checked against Model Number at connect) and actuation
    ("auto", "pwm", "current"; default experiment.actuation), target theta_d [rad] (default
    experiment.theta_d), its limits (default [limits]) and its pendulum (default [model])."""

    name: str = "joint1"
    id: int = field(default=1, metadata=rng(lo=0, hi=252))
    servo: str | None = None
    actuation: str | None = None
    theta_d: float | None = None
    angle_window: tuple[float, float] | None = None
    speed_max: float | None = None
    model: PendulumParams | None = None

    def __post_init__(self) -> None:
        _check_servo(self.servo, self.actuation)


@dataclass(frozen=True, slots=True)
class AppConfig:
    """The whole configuration. `emulator` and `motor` stay mappings here: hil.config.emulator and
    hil.wiring.experiment validate them when they build the emulator and the motor model. `law_params`
    holds the
    validated parameters of every registered law (name -> its dataclass); `raw` the document as read,
    which `with_overrides` and `section.key=value` overrides re-validate."""

    source: str
    experiment: ExperimentConfig = field(default_factory=ExperimentConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    tbg: TBGConfig = field(default_factory=TBGConfig)
    model: PendulumParams = field(default_factory=PendulumParams)
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    recording: RecordingConfig = field(default_factory=RecordingConfig)
    sequence: SequenceConfig | None = None
    comparison: ComparisonConfig = field(default_factory=ComparisonConfig)
    joints: tuple[JointConfig, ...] = ()
    law_params: Mapping[str, Any] = field(default_factory=dict)
    emulator: Mapping[str, Any] = field(default_factory=dict)
    motor: Mapping[str, Any] = field(default_factory=dict)
    arm: Mapping[str, Any] = field(default_factory=dict)  # a URDF arm (hil.controllers.arm validates it)
    raw: Mapping[str, Any] = field(default_factory=dict)

    def joint_list(self) -> tuple[JointConfig, ...]:
        """The joints: the [[joint]] tables, or the one servo of [experiment] (named "pendulum")."""
        exp = self.experiment
        if self.joints:
            return tuple(
                dataclasses.replace(j, servo=j.servo or exp.servo, actuation=j.actuation or exp.actuation)
                for j in self.joints
            )
        return (JointConfig(name="pendulum", id=exp.servo_id, servo=exp.servo, actuation=exp.actuation),)


_SECTIONS: dict[str, type] = {
    "experiment": ExperimentConfig,
    "model": PendulumParams,
    "limits": LimitsConfig,
    "recording": RecordingConfig,
    "sequence": SequenceConfig,
    "comparison": ComparisonConfig,
}
_RAW_SECTIONS = ("emulator", "motor", "arm")


def tuning_point(cfg: AppConfig, tune: Any = None) -> laws.TuningPoint:
    """What a law's `check` and `prepare` (hil.laws.registry) get from the run: the error at the first
    [sequence] start (None without one), the loop period and the config's name; `tune` is the wiring's."""
    seq = cfg.sequence
    e0 = (seq.starts[0] - cfg.experiment.theta_d, 0.0) if seq is not None and seq.starts else None
    return laws.TuningPoint(e0, 1.0 / cfg.experiment.rate_hz, cfg.source, tune)


def _check_string_choices(section: object, where: str, prefix: str) -> None:
    """hil.config.schema checks `choices` for numbers only; strings with a choice list are checked here."""
    for f in dataclasses.fields(section):  # type: ignore[arg-type]
        choices = f.metadata.get("choices") if f.metadata else None
        value = getattr(section, f.name)
        if choices is not None and isinstance(value, str) and value not in choices:
            raise ConfigError(where, prefix + f.name, value, "use one of " + ", ".join(map(repr, choices)))


def _joints(data: Any, where: str) -> tuple[JointConfig, ...]:
    if not isinstance(data, list) or not all(isinstance(d, Mapping) for d in data):
        raise ConfigError(where, "joint", data, "write each joint as a [[joint]] table (id, name, ...)")
    joints = tuple(from_mapping(JointConfig, d, where, prefix=f"joint[{i}].") for i, d in enumerate(data))
    for i, j in enumerate(joints):
        _check_string_choices(j, where, f"joint[{i}].")
    for key in ("id", "name"):
        values = [getattr(j, key) for j in joints]
        if len(set(values)) != len(values):
            raise ConfigError(where, f"joint[].{key}", values, f"each [[joint]] needs its own {key}")
    return joints


def config_from_mapping(data: Mapping[str, Any], where: str) -> AppConfig:
    """Validate a parsed TOML document (one vocabulary with simulate and compare: hil.config.vocabulary)."""
    from hil.config import vocabulary

    law_tables = set(laws.law_sections()) - {"controller"}
    known = (*_SECTIONS, *_RAW_SECTIONS, "controller", "tbg", "joint", *sorted(law_tables))
    unknown = sorted(set(data) - set(known))
    if unknown:
        listed = ", ".join(f"[{s}]" for s in known)
        raise ConfigError(where, unknown[0], data[unknown[0]], f"unknown section; known sections: {listed}")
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
    controller, law_params = vocabulary.controller_section(data, where, ControllerConfig, use="run")
    kwargs["controller"] = controller
    kwargs["law_params"] = law_params
    kwargs["tbg"] = vocabulary.tbg_section(data, where, TBGConfig)
    if "joint" in data:
        kwargs["joints"] = _joints(data["joint"], where)
    cfg = AppConfig(source=where, raw=copy.deepcopy(dict(data)), **kwargs)
    for name in {cfg.controller.law, "linear"}:  # linear: the REACH segments of a law without a TBG
        vocabulary.check_law(name, cfg.law_params[name], 2, where)
    for name in dict.fromkeys((cfg.controller.law, *cfg.comparison.laws)):
        entry = laws.get(name, where, use="run")
        if entry.check is not None:  # e.g. Polyakov's: its tuning point must be known
            entry.check(cfg.law_params[name], tuning_point(cfg))
    if cfg.experiment.backend == "hardware" and not cfg.experiment.port:
        raise ConfigError(
            where, "experiment.port", "", "backend = 'hardware' needs a port, e.g. port = '/dev/ttyUSB0'"
        )
    return cfg


def load_config(path: str | Path | None = None, overrides: Sequence[str] = ()) -> AppConfig:
    """Read and validate a config file (None = the packaged default, hil/data/pendulum.toml), with
    `section.key=value` overrides applied before validation."""
    if path is None:
        text = resources.files("hil").joinpath("data", DEFAULT_CONFIG_NAME).read_text(encoding="utf-8")
        data, where = parse_toml(text, f"<default {DEFAULT_CONFIG_NAME}>"), f"<default {DEFAULT_CONFIG_NAME}>"
    else:
        data, where = read_toml(path, "configs/pendulum.toml"), str(path)
    if overrides:
        data = apply_overrides(data, overrides)
        where = f"{where} (with overrides {' '.join(overrides)})"
    return config_from_mapping(data, where)


def loads_config(text: str, where: str = "<string>") -> AppConfig:
    return config_from_mapping(parse_toml(text, where), where)


def with_overrides(cfg: AppConfig, **sections: Any) -> AppConfig:
    """A copy of cfg with some sections' keys replaced (a mapping merged into the table, or a section
    dataclass as a whole), validated again like the file."""
    data = copy.deepcopy(dict(cfg.raw))
    for name, value in sections.items():
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            value = {f.name: getattr(value, f.name) for f in dataclasses.fields(value)}
        if isinstance(value, Mapping):
            table = data.setdefault(name, {})
            _merge(table, value)
        else:
            data[name] = value
    return config_from_mapping(_plain(data), cfg.source)


def _merge(table: dict[str, Any], changes: Mapping[str, Any]) -> None:
    for key, value in changes.items():
        if isinstance(value, Mapping) and isinstance(table.get(key), dict):
            _merge(table[key], value)
        else:
            table[key] = value


def _plain(value: Any) -> Any:
    """Dataclasses and tuples to TOML-like dicts and lists (what the validators read)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    return value
