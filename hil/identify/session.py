"""One identification: connect -> configure -> the experiment sequence (hil.identify.experiments) under
the run's supervisor -> the supervisor's safe stop -> the fits (hil.identify.fit) -> the estimates.

Every exit goes through `Supervisor.stop` (torque off, confirmed by reading back), as `run`'s does; the
fits run only on a completed sequence, with torque already off.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from drivers.dynamixel import PingResult
from drivers.errors import CommError, PortError, ServoNotFound
from drivers.state import StopReport
from hil.clock import Clock, RealClock, VirtualClock
from hil.config.app import AppConfig, JointConfig
from hil.errors import UserError
from hil.identify.experiments import Rig, SequenceRecord, SequenceSpec, run_sequence
from hil.identify.fit import ModelFit, Stiction, VelocityCheck, fit_model, stiction, velocity_check
from hil.models.pendulum import PendulumParams
from hil.runtime.outcome import ExitReason, StopRun, classify
from hil.runtime.supervisor import Supervisor

ANCHORS = ("motor", "mass")


@dataclass(frozen=True, slots=True)
class IdentifyOptions:
    """Where (port or in-process emulator, real or virtual time), which joint, the duty bound and the
    torque-scale anchor (hil.identify.fit: "motor" = k_t/R from [motor], "mass" = [model] mass)."""

    port: str | None = None
    emulator: bool = False
    virtual_time: bool = False
    joint: str | None = None
    anchor: str = "motor"
    spec: SequenceSpec = dataclasses.field(default_factory=SequenceSpec)


@dataclass(frozen=True, slots=True, eq=False)
class IdentifyResult:
    """How the identification ended, what the servo is, what was measured and fitted (None when the
    sequence did not complete)."""

    reason: ExitReason
    detail: str
    stop: StopReport | None
    servo: PingResult | None
    record: SequenceRecord | None
    velocity: VelocityCheck | None = None
    model_fit: ModelFit | None = None
    stiction: Stiction | None = None
    joint: JointConfig | None = None
    model: PendulumParams | None = None
    emulator: Any = None

    @property
    def exit_code(self) -> int:
        return self.reason.exit_code


def _joint(cfg: AppConfig, name: str | None) -> JointConfig:
    joints = cfg.joint_list()
    if name is None:
        if len(joints) > 1:
            names = ", ".join(j.name for j in joints)
            raise UserError(
                f"{cfg.source}: {len(joints)} joints; identify one at a time: --joint NAME ({names})"
            )
        return joints[0]
    for j in joints:
        if j.name == name:
            return j
    raise UserError(
        f"--joint {name!r}: no such [[joint]] in {cfg.source}; known: {', '.join(j.name for j in joints)}"
    )


def _group(port: Any, cfg: AppConfig, joint: JointConfig, clock: Clock, duty_max: float) -> Any:
    """The joint's TorqueServo with its PWM Limit at the duty bound: the servo itself refuses more."""
    from drivers.dynamixel import Bus
    from drivers.servo import DriverSettings, ServoSettings, TorqueServo
    from hil.wiring.experiment import _is_pty

    exp = cfg.experiment
    pty = isinstance(port, str) and _is_pty(port)  # an emulator process the OS may not schedule for ms
    bus = Bus.open(port, exp.baudrate, exp.protocol, **({"margin_ms": 10.0} if pty else {}))
    try:
        return TorqueServo(
            bus,
            [ServoSettings(id=joint.id, pwm_limit=duty_max)],
            clock=clock,
            settings=DriverSettings(watchdog_s=exp.watchdog_s, failure_tolerance=cfg.limits.max_missed_reads),
        )
    except BaseException:
        bus.close()
        raise


def _connector(cfg: AppConfig, options: IdentifyOptions, joint: JointConfig, clock: Clock):
    use_hw = options.port is not None or (cfg.experiment.backend == "hardware" and not options.emulator)
    if options.port is not None and options.emulator:
        raise UserError("--port and --emulator exclude each other: pick the serial device or the emulator")
    if use_hw and options.virtual_time:
        raise UserError("--virtual-time needs the in-process emulator: drop --port (or pass --emulator)")
    if use_hw:
        from drivers.latency import ensure_low_latency
        from hil.wiring.experiment import _is_pty

        port = options.port or cfg.experiment.port
        if not _is_pty(port):
            lat = ensure_low_latency(port)  # an FTDI adapter at its default 16 ms holds every reply
            if lat.changed or not lat.ok:
                print(f"tbg-hil identify: {lat.advice}", file=sys.stderr)
        return (lambda: _group(port, cfg, joint, clock, options.spec.duty_max)), None
    from hil.wiring.experiment import _emulator_connect, motor_model
    from sim_backend.transport import EmulatedPortHandler

    _unused, bus_emu = _emulator_connect(cfg, clock, motor_model(cfg))
    return (lambda: _group(EmulatedPortHandler(bus_emu), cfg, joint, clock, options.spec.duty_max)), bus_emu


def _setup(connect: Callable[[], Any], sup: Supervisor, attempts: int = 3) -> tuple[Any, PingResult | None]:
    """connect + configure (torque off), then the servo's model and firmware for the report; a transient
    communication failure is retried, and a group that failed is stopped and closed before going on."""
    for attempt in range(1, attempts + 1):
        sup.signals.check()
        group = None
        try:
            group = connect()
            group.configure()
            return group, group.bus.ping_info(group.ids[0])
        except BaseException as exc:
            if group is not None:
                group.safe_stop()
                group.close()
            retry = isinstance(exc, CommError | ServoNotFound) and not isinstance(exc, PortError)
            if not retry or attempt == attempts:
                raise
    raise AssertionError("unreachable")


def identify(
    cfg: AppConfig,
    options: IdentifyOptions | None = None,
    clock: Clock | None = None,
    on_cycle: Callable[[int], None] | None = None,
) -> IdentifyResult:
    """Run the sequence and the fits (module docstring). Never raises for a fault: see `reason`."""
    options = options or IdentifyOptions()
    if options.anchor not in ANCHORS:
        raise UserError(f"--anchor {options.anchor!r}: use one of {', '.join(ANCHORS)}")
    joint = _joint(cfg, options.joint)
    model = joint.model if joint.model is not None else cfg.model
    limits = dataclasses.replace(
        cfg.limits,
        angle_window=joint.angle_window or cfg.limits.angle_window,
        speed_max=joint.speed_max or cfg.limits.speed_max,
    )
    if clock is None:
        clock = VirtualClock() if options.virtual_time else RealClock()
    connect, emulator = _connector(cfg, options, joint, clock)
    period = 1.0 / cfg.experiment.rate_hz
    sup = Supervisor(limits, period, 1)
    group, info, record = None, None, None
    reason, detail = ExitReason.COMPLETED, "identification sequence completed"
    with sup.signals.installed():
        try:
            group, info = _setup(connect, sup)
            rig = Rig(group, sup, clock, cfg.experiment.rate_hz, model.mount_angle, on_cycle)
            record = run_sequence(rig, options.spec)
        except (StopRun, KeyboardInterrupt, Exception) as exc:  # every exit goes through the safe stop
            reason, detail = classify(exc, sup.armed or group is not None)
            record = None
        finally:
            outcome = sup.stop(group, reason, detail)
    result = IdentifyResult(
        reason, detail, outcome.stop, info, record, joint=joint, model=model, emulator=emulator
    )
    if record is None:
        return result
    return _fit(cfg, options, result, period)


def _fit(cfg: AppConfig, options: IdentifyOptions, result: IdentifyResult, period: float) -> IdentifyResult:
    record, model = result.record, result.model
    assert record is not None and model is not None
    from hil.wiring.experiment import motor_model

    motor = motor_model(cfg)
    vcheck = velocity_check(record.traces, period)
    guess = {
        "J": model.inertia,
        "b": model.viscous + motor.friction_viscous,
        "k_e": motor.k_e,
        "coulomb": max(motor.friction_coulomb, 0.01),
        "mgl": model.gravity_torque,
        "a": motor.torque_per_volt,
        "mount": record.rest_angle,
    }
    fixed = ("a",) if options.anchor == "motor" else ("mgl",)
    truncated = vcheck.truncated if math.isfinite(vcheck.offset_lsb) else cfg.controller.velocity_truncated
    try:
        mf = fit_model(record.traces, truncated, guess, fixed, period)
    except ValueError as exc:
        return dataclasses.replace(
            result, reason=ExitReason.CONTROL_ERROR, detail=f"fit failed: {exc}", velocity=vcheck
        )
    return dataclasses.replace(
        result, velocity=vcheck, model_fit=mf, stiction=stiction(record.breakaway, mf.params)
    )
