"""One identification: connect -> configure -> the experiment sequence (hil.identify.experiments) under
the run's supervisor -> the supervisor's safe stop -> the fits (hil.identify.fit) -> the estimates.

Every exit goes through `Supervisor.stop` (torque off, confirmed by reading back), as `run`'s does; the
fits run only on a completed sequence, with torque already off.

The experiments command duty, so the joint's servo is driven in PWM mode (Operating Mode 16) whatever its
`actuation`: a current-mode servo (XM430, MX-64/106(2.0), XL330, XC330) is switched for the sequence, and
the driver writes the mode it found back once torque off reads back (drivers/operating_mode.py).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from drivers.dynamixel import PingResult
from drivers.state import StopReport
from hil.clock import Clock, RealClock, VirtualClock
from hil.config.app import AppConfig, JointConfig
from hil.errors import UserError
from hil.identify.experiments import Rig, SequenceRecord, SequenceSpec, run_sequence
from hil.identify.fit import ModelFit, Stiction, VelocityCheck, fit_model, stiction, velocity_check
from hil.identify.friction_fit import FrictionChoice, choose_friction
from hil.models.pendulum import PendulumParams
from hil.runtime.connect import open_group
from hil.runtime.limits import joint_limits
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
    friction: FrictionChoice | None = None  # Coulomb-viscous against the richer model, held out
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


def _connector(cfg: AppConfig, options: IdentifyOptions, joint: JointConfig, clock: Clock):
    """`connect()` for the one joint's group (hil.wiring), with its PWM Limit at the duty bound: the
    servo itself refuses more; and the in-process emulator's bus, if that is the backend."""
    from drivers.servo import ServoSettings
    from hil import wiring
    from hil.wiring.servo_models import joint_servo

    use_hw = wiring.use_hardware(cfg, options.port, options.emulator, options.virtual_time)
    motor = wiring.motor_model(cfg, joint)  # the identified joint's own servo model
    servos = [
        ServoSettings(
            id=joint.id,
            pwm_limit=options.spec.duty_max,
            motor=motor,
            model=joint_servo(joint).name,
            actuation="pwm",
            restore_mode=True,
        )
    ]
    if use_hw:
        port = options.port or cfg.experiment.port
        advice = wiring.low_latency_advice(port)
        if advice is not None:
            print(f"tbg-hil identify: {advice}", file=sys.stderr)
        return (lambda: wiring.joint_group(port, cfg, [motor], clock, servos)), None
    bus_emu = wiring.emulator_bus(cfg, clock)
    return (lambda: wiring.joint_group(wiring.emulator_port(bus_emu), cfg, [motor], clock, servos)), bus_emu


def _setup(connect: Callable[[], Any], sup: Supervisor) -> tuple[Any, PingResult | None]:
    """The run's set-up (hil.runtime.connect.open_group: connect + configure, torque off, transient
    failures retried), then the servo's model and firmware for the report. A group that failed is
    stopped and closed here, before going on: the stop that follows has no group (torque never on)."""
    opened: list[Any] = []
    try:
        group = open_group(connect, sup.signals.check, opened.append)
        return group, group.bus.ping_info(group.ids[0])
    except BaseException:
        if opened and opened[-1] is not None:
            opened[-1].safe_stop()
            opened[-1].close()
        raise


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
    limits = joint_limits(cfg)[cfg.joint_list().index(joint)]  # [limits] with the joint's own, checked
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
    for note in getattr(group, "stop_log", ()):  # the Operating Mode not written back (torque not off)
        if "Operating Mode" in note:
            print(f"tbg-hil identify: warning: {note}", file=sys.stderr)
    result = IdentifyResult(
        reason, detail, outcome.stop, info, record, joint=joint, model=model, emulator=emulator
    )
    if record is None:
        return result
    return _fit(cfg, options, result, period)


def _fit(cfg: AppConfig, options: IdentifyOptions, result: IdentifyResult, period: float) -> IdentifyResult:
    record, model = result.record, result.model
    assert record is not None and model is not None
    from hil.wiring import motor_model

    motor = motor_model(cfg, result.joint)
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
    try:  # the richer friction on the main fit's rigid body, against its Coulomb-viscous model
        choice = choose_friction(record.traces, truncated, mf.params, period)
    except ValueError:
        choice = None  # too little data to hold any out: the Coulomb-viscous fit alone, as before
    return dataclasses.replace(
        result, velocity=vcheck, model_fit=mf, stiction=stiction(record.breakaway, mf.params), friction=choice
    )
