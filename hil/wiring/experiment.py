"""Wiring: config -> (in-process emulator | serial port) -> joint group -> controller -> run -> recording.

`build_experiment(cfg, options)` builds everything a `hil.runtime.run.Run` needs:
- the joint group: `drivers.servo.TorqueServo` (one servo per [[joint]], or [experiment] servo_id) on a
  `drivers.dynamixel.Bus`, opened on the in-process emulator's port (`sim_backend`) or on a device path
  (hardware, or a pty served by `tbg-hil emulate`);
- the clock: real time, or virtual time shared with the emulator (lock step, as fast as possible);
- the controller: hil.controllers.pendulum with the registered law of [controller] law on the TBG of
  [tbg], shifted to each segment's start and started from the measured e_i; a law without a TBG
  (polyakov) drives the MOVE segments and Theorem 3.2 the REACH segments;
- the friction compensation ([controller] friction_compensation, hil.models.pendulum): the driver's motor
model
  keeps its friction terms only in mode "measured"; in mode "reference" the controller adds tau_f itself;
- the feasibility check (hil.controllers.feasibility) and the torque clamp from the motor model at the
measured voltage;
- the sinks: the Parquet recorder (crash-safe) and optionally Rerun.

A single run is one segment (MOVE, HOLD). The Fig. 4 sequence (`[sequence] starts`) is, per start, a
REACH segment to the start angle and then the experiment's MOVE/HOLD segment to theta_d.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from drivers.latency import is_pty
from drivers.motor_model import MotorModel
from drivers.settings import WATCHDOG_STEP_S, watchdog_register
from drivers.state import JointGroup, JointStates
from hil import laws
from hil.clock import Clock, RealClock, VirtualClock
from hil.config.app import AppConfig, JointConfig, tuning_point
from hil.controllers.feasibility import Feasibility, TorqueModel, check_feasibility, stall_torque
from hil.controllers.pendulum import LawChoice, PendulumController
from hil.controllers.schedule import Segment
from hil.errors import UserError
from hil.laws.control import Sampling
from hil.laws.tbg import TBG
from hil.models.pendulum import FrictionCompensation, PendulumParams
from hil.runtime.run import Run, RunResult, RunSpec
from hil.telemetry import MultiSink, NullSink, Phase, RunRecorder
from hil.wiring.group import emulator_connect, emulator_lag_note, joint_group
from hil.wiring.servo_models import capability, gear_friction, is_current_mode, joint_motor, one_joint


@dataclass(frozen=True, slots=True)
class RunOptions:
    """Command-line choices that override the config for one invocation."""

    port: str | None = None  # a device path: hardware or a pty emulator
    emulator: bool = False  # force the in-process emulator
    virtual_time: bool = False
    duration: float | None = None
    record: str | None = None
    overwrite: bool = False  # --overwrite: --record may replace an existing recording
    rerun: str | None = None
    rerun_target: str | None = None
    force: bool = False


class TBGCache:
    """TBGs by tau_s, built once (Prop. 3.5's QP before the loop, never inside a 1 ms cycle)."""

    def __init__(self, cfg: AppConfig, n: int = 2) -> None:
        self.cfg = cfg
        self.n = n
        self._cache: dict[float, TBG] = {}

    def __call__(self, tau_s: float) -> TBG:
        tbg = self._cache.get(tau_s)
        if tbg is None:
            tbg = self.cfg.tbg.build(self.n, tau_s, 0.0, self.cfg.source)
            self._cache[tau_s] = tbg
        return tbg


def prepare_law(cfg: AppConfig, name: str) -> Any:
    """What the registered law `name` computes once before the loop (its entry's `prepare`: Polyakov's
    time scale, hil.laws.polyakov_law), or None for a law that needs nothing."""
    entry = laws.get(name, cfg.source, use="run")
    if entry.prepare is None:
        return None
    from hil.offline.tuning import tune

    return entry.prepare(cfg.law_params[entry.name], tuning_point(cfg, tune))


def segments_for(cfg: AppConfig) -> tuple[Segment, ...]:
    """One MOVE/HOLD segment, or per Fig. 4 start a REACH segment then the MOVE/HOLD segment. Targets are
    per joint: each [[joint]]'s theta_d, else experiment.theta_d; a start is the same for every joint."""
    exp = cfg.experiment
    targets = tuple(j.theta_d if j.theta_d is not None else exp.theta_d for j in cfg.joint_list())
    main = Segment(targets, exp.tau_s, exp.hold_s)
    seq = cfg.sequence
    if seq is None or not seq.starts:
        return (main,)
    out: list[Segment] = []
    for q0 in seq.starts:
        out.append(Segment((q0,), seq.reach_tau_s, seq.reach_hold_s, Phase.REACH, Phase.REACH))
        out.append(main)
    return tuple(out)


def motor_model(cfg: AppConfig, joint: JointConfig | None = None) -> MotorModel:
    """The identified motor model of [motor] over the joint's own servo model's constants
    (hil.wiring.servo_models), friction terms included; `joint` may be omitted when every joint has the
    same servo model (`one_joint`)."""
    return joint_motor(cfg, one_joint(cfg, joint))


def driver_motor_model(cfg: AppConfig, joint: JointConfig | None = None) -> MotorModel:
    """The driver's motor model of the joint: its measured-velocity friction compensation only in mode
    "measured"; otherwise zero friction, so that the loop's feed-forward is not counted twice."""
    motor = motor_model(cfg, joint)
    if cfg.controller.friction_compensation == "measured":
        return motor
    return replace(motor, friction_coulomb=0.0, friction_viscous=0.0)


def driver_motor_models(cfg: AppConfig) -> tuple[MotorModel, ...]:
    """`driver_motor_model` of every joint, in [[joint]] order: each with its own servo model's constants."""
    return tuple(driver_motor_model(cfg, j) for j in cfg.joint_list())


def friction_compensation(cfg: AppConfig, joint: JointConfig | None = None) -> FrictionCompensation | None:
    """The joint's loop feed-forward (mode "reference") from [motor]'s identified friction (Coulomb-viscous,
    or with the richer terms of hil.models.gear_friction when [motor] has any), else None; its back-EMF
    correction is the joint's own motor's (none in current mode)."""
    ctrl = cfg.controller
    if ctrl.friction_compensation != "reference":
        return None
    from drivers.control_table import RAD_S_PER_P2_VEL

    joint = one_joint(cfg, joint)
    motor = motor_model(cfg, joint)
    gear = gear_friction(cfg, motor)  # [motor]'s richer terms (identify's fragment), if any
    return FrictionCompensation(
        motor.friction_coulomb,
        motor.friction_viscous,
        ctrl.friction_deadband,
        back_emf=0.0 if is_current_mode(cfg, joint) else motor.damping,  # current mode: no back-EMF term
        velocity_lsb=RAD_S_PER_P2_VEL if ctrl.velocity_truncated else 0.0,
        gear=gear if gear.rich else None,
    )


def capabilities(cfg: AppConfig, motors: Sequence[MotorModel]) -> tuple[TorqueModel, ...]:
    """Each joint's torque capability (hil.wiring.servo_models.capability) from its motor in `motors`:
    the duty in PWM mode, Current Limit and the supply bound in current mode."""
    return tuple(capability(j, m) for j, m in zip(cfg.joint_list(), motors, strict=True))


def make_sink(cfg: AppConfig, options: RunOptions, columns: Sequence[str]) -> tuple[Any, RunRecorder | None]:
    record = options.record if options.record is not None else cfg.recording.path
    recorder = RunRecorder(Path(record), columns=columns, overwrite=options.overwrite) if record else None
    sinks: list[Any] = [recorder] if recorder is not None else []
    mode = options.rerun or cfg.recording.rerun
    if mode != "off":
        from hil.telemetry.rerun_sink import make_rerun_sink

        target = options.rerun_target or cfg.recording.rerun_target or None
        sinks.append(
            make_rerun_sink(
                mode,
                target,
                theta_d=cfg.experiment.theta_d,
                pendulum_length=cfg.model.length,
                columns=columns,
                arm=_arm_view(cfg, columns),
            )
        )
    if not sinks:
        return NullSink(), None
    return (sinks[0] if len(sinks) == 1 else MultiSink(sinks)), recorder


def _arm_view(cfg: AppConfig, columns: Sequence[str]) -> Any:
    """A URDF arm's 3D view for the Rerun sink (hil.telemetry.arm_view), or None for a pendulum."""
    if not cfg.arm:
        return None
    from hil.config.chain import resolve_urdf
    from hil.telemetry.arm_view import ArmView

    urdf = resolve_urdf(str(cfg.arm.get("urdf", "arm2")), cfg.source, "arm.urdf")
    names = [j.name for j in cfg.joint_list()]
    mount = cfg.arm.get("mount") or [0.0] * len(names)
    try:
        return ArmView(urdf, names, mount, columns)
    except ValueError as exc:  # the [[joint]] names are the URDF's joint names
        raise UserError(f"{cfg.source}: the 3D view needs [[joint]] names as in the URDF: {exc}") from None


@dataclass
class Experiment:
    """A configured run, ready to `execute()`; exposes the emulator (if any) for tests and reports."""

    cfg: AppConfig
    options: RunOptions
    clock: Clock
    run: Run
    emulator: Any = None
    recorder: RunRecorder | None = None
    prepared: Any = None  # what the law's `prepare` computed (Polyakov's tuning), or None

    def execute(self) -> RunResult:
        return self.run.execute()


def _joint_model(cfg: AppConfig, joint: JointConfig) -> PendulumParams:
    return joint.model if joint.model is not None else cfg.model


def build_controller(
    cfg: AppConfig, motors: Sequence[TorqueModel], prepared: Any = None
) -> tuple[PendulumController, TBGCache]:
    """The pendulum controller of `cfg`: the registered law per joint, the TBGs built before the loop.
    `motors`: each joint's torque capability (`capabilities`), which its feasibility check uses."""
    joints = cfg.joint_list()
    if len(motors) != len(joints):
        raise ValueError(f"{len(joints)} joints but {len(motors)} torque models")
    frs = [friction_compensation(cfg, j) for j in joints]  # each joint's own back-EMF term
    if cfg.arm:  # a URDF arm: computed torque on its rigid-body model (hil.controllers.arm)
        from hil.controllers.arm import build_arm_controller

        arm_tbgs = TBGCache(cfg)
        arm = build_arm_controller(cfg, motors, arm_tbgs, segments_for(cfg), frs)
        return arm, arm_tbgs  # type: ignore[return-value]
    ctrl, exp = cfg.controller, cfg.experiment
    models = [_joint_model(cfg, j) for j in joints]
    tbgs = TBGCache(cfg)
    segments = segments_for(cfg)
    for seg in segments:
        tbgs(seg.tau_s)  # build before the loop starts
    entry = laws.get(ctrl.law, cfg.source)
    move = LawChoice(entry, cfg.law_params[entry.name], prepared)
    reach = move if entry.uses_tbg else LawChoice(laws.get("linear"), cfg.law_params["linear"])
    dt = 1.0 / exp.rate_hz
    sampling = Sampling(dt, "zoh") if ctrl.sampling == "zoh" else None
    margin = cfg.limits.feasibility_margin

    def feasibility(j: int, seg: Segment, target: float, e_i: np.ndarray, voltage: float) -> Feasibility:
        # the loop's own model: joint j's driver motor (its duty with back-EMF, or its Current Limit and
        # supply bound) and the controller's friction push
        return check_feasibility(
            tbgs, seg.tau_s, e_i, target, models[j], motors[j], voltage, margin, friction=frs[j]
        )

    controller = PendulumController(
        [j.name for j in joints],
        models,
        segments,
        move,
        reach,
        tbgs,
        dt,
        sampling,
        frs,
        feasibility,
    )
    return controller, tbgs


def low_latency_advice(port: str) -> str | None:
    """Set the serial adapter's latency timer to 1 ms (not for a pty); the advice to print if it changed
    or could not be set, else None. An FTDI adapter at its default 16 ms holds every reply that long."""
    if is_pty(port):
        return None
    from drivers.latency import ensure_low_latency

    lat = ensure_low_latency(port)
    return lat.advice if lat.changed or not lat.ok else None


def use_hardware(cfg: AppConfig, port: str | None, emulator: bool, virtual_time: bool) -> bool:
    """Whether a command's run goes to a device (`--port`, or backend = "hardware" without `--emulator`)
    rather than the in-process emulator; conflicting flags are a UserError."""
    use_hw = port is not None or (cfg.experiment.backend == "hardware" and not emulator)
    if port is not None and emulator:
        raise UserError("--port and --emulator exclude each other: pick the serial device or the emulator")
    if use_hw and virtual_time:
        raise UserError("--virtual-time needs the in-process emulator: drop --port (or pass --emulator)")
    return use_hw


def _hardware_connect(
    cfg: AppConfig, options: RunOptions, clock: Clock, motors: Sequence[MotorModel], notes: list[str]
):
    port = options.port or cfg.experiment.port
    advice = low_latency_advice(port)  # 1 kHz needs the 1 ms latency timer
    if advice is not None:
        notes.append(advice)

    def connect() -> JointGroup:
        return joint_group(port, cfg, motors, clock)

    return connect


def _watchdog_messages(watchdog_s: float, notes: list[str]) -> list[str]:
    """The arm-time warning for a Bus Watchdog switched off (returned), or a note (appended to `notes`)
    when watchdog_s is not a whole number of the watchdog's 20 ms steps and was rounded up."""
    if watchdog_s == 0:
        return [
            "WARNING: Bus Watchdog OFF (experiment.watchdog_s = 0): if this host hangs, the servo keeps "
            "driving"
        ]
    armed_s = watchdog_register(watchdog_s) * WATCHDOG_STEP_S
    if not math.isclose(armed_s, watchdog_s):
        notes.append(
            f"experiment.watchdog_s = {watchdog_s:g} s rounded up to {armed_s:g} s (the Bus Watchdog's "
            f"unit is {WATCHDOG_STEP_S * 1e3:g} ms)"
        )
    return []


def _refuse_a_bus_too_slow(cfg: AppConfig) -> None:
    """Before any port is opened: one cycle's packets must fit in the loop period (drivers/wire_budget.py)."""
    from drivers.wire_budget import wire_budget

    exp = cfg.experiment
    b = wire_budget(len(cfg.joint_list()), exp.baudrate, exp.rate_hz)
    if exp.protocol == 2 and not b.fits:
        fix = (
            f"`tbg-hil setup --new-baud {b.min_baud}` and experiment.baudrate = {b.min_baud}, or "
            if b.min_baud
            else ""
        )
        raise UserError(
            f"experiment.baudrate = {exp.baudrate}: one cycle's packets ({b.n_bytes} B) take "
            f"{b.cycle_s * 1e3:.1f} ms on the wire, longer than the {1e3 / exp.rate_hz:g} ms period of "
            f"experiment.rate_hz = {exp.rate_hz:g}; this bus carries at most {int(b.max_rate_hz)} Hz: {fix}"
            f"experiment.rate_hz <= {int(b.max_rate_hz)}"
        )


def build_experiment(
    cfg: AppConfig,
    options: RunOptions | None = None,
    clock: Clock | None = None,
    log: Callable[[str], None] | None = None,
    extra_sinks: Sequence[Any] = (),
) -> Experiment:
    """Everything wired but nothing started: no port is opened until `execute()`."""
    options = options or RunOptions()
    exp = cfg.experiment
    use_hw = use_hardware(cfg, options.port, options.emulator, options.virtual_time)
    _refuse_a_bus_too_slow(cfg)
    if clock is None:
        clock = VirtualClock() if options.virtual_time else RealClock()
    motors = driver_motor_models(cfg)  # each joint's own servo model's (a bus may mix models)
    emulator = None
    notes: list[str] = []
    if use_hw:
        connect = _hardware_connect(cfg, options, clock, motors, notes)
    else:
        connect, emulator = emulator_connect(cfg, clock, motors)
    prepared = prepare_law(cfg, cfg.controller.law)
    # feasibility and the clamp on each joint's own actuation: the duty in PWM mode, Current Limit and
    # the supply bound in current mode (hil.wiring.servo_models)
    controller, _tbgs = build_controller(cfg, capabilities(cfg, motors), prepared)
    full = capabilities(cfg, [motor_model(cfg, j) for j in cfg.joint_list()])

    from hil.runtime.limits import effort_limits, joint_limits

    effort = effort_limits(cfg)  # a URDF arm's effort limits cap the torque too (hil.runtime.limits)

    def torque_limit(states: JointStates) -> np.ndarray:
        if cfg.limits.torque_max:
            base = np.full(states.m, cfg.limits.torque_max)
        else:
            volts = states.voltage
            base = np.array([stall_torque(cap, float(v)) for cap, v in zip(full, volts, strict=True)])
        return base if effort is None else np.minimum(base, effort)

    realtime = exp.realtime and not options.virtual_time
    if realtime and use_hw and is_pty(options.port or exp.port):
        # The SDK busy-polls for replies: at SCHED_FIFO it would starve an emulator process serving the
        # pty on the same CPU until every read timed out.
        realtime = False
        notes.append("real-time hardening off: the port is a pty (an emulator on this machine)")
    arm_warnings = _watchdog_messages(exp.watchdog_s, notes)
    if "controller" not in cfg.raw and not cfg.arm:
        # the law's code defaults are the paper's Fig. 3 values, not gains designed for this plant (issue 24)
        notes.append(
            "no [controller] section: the law's defaults are the paper's (12) with Fig. 3's k1 = 5, k2 = 3 "
            "and no hold band, not designed for this servo (with backlash they may miss the target): size "
            "k1, k2 with `tbg-hil gains CONFIG` and copy configs/pendulum.toml's [controller]"
        )

    spec = RunSpec(
        limits=cfg.limits,
        joint_limits=joint_limits(cfg),
        rate_hz=exp.rate_hz,
        duration=options.duration,
        settle_angle_tol=exp.settle_angle_tol,
        settle_speed_tol=exp.settle_speed_tol,
        realtime=realtime,
        cpu=exp.cpu,
        force=options.force,
        arm_warnings=tuple(arm_warnings),
    )
    from hil.telemetry.schema import cycle_columns

    sink, recorder = make_sink(cfg, options, cycle_columns(controller.joint_names))
    if extra_sinks:
        sink = MultiSink([sink, *extra_sinks])
    run = Run(
        spec,
        connect,
        controller,
        clock,
        sink,
        torque_limit,
        write_summary=recorder.write_summary if recorder is not None else None,
        log=log,
    )
    if prepared is not None:
        notes.append(prepared.describe())
    run.notes.extend(notes)
    run.stop_notes.append(lambda: rate_note(run))
    if emulator is not None:
        run.stop_notes.append(lambda: emulator_lag_note(emulator))
    return Experiment(cfg, options, clock, run, emulator, recorder, prepared)


MISSED_DEADLINES_NOTE = 0.01  # a run that skipped more than this fraction of its deadlines says so


def rate_note(run: Run) -> str | None:
    """A warning when the loop skipped more than MISSED_DEADLINES_NOTE of its deadlines (hil.runtime.pacing's
    overruns): the rate it held (its cycles over their span), beside the one it was configured for, else
    None. The move's own verdict is not changed (it is about the target), but a user must not read the run
    as one at the configured rate."""
    missed, cycles = run.pacer.overruns, run.timing.n
    if cycles < 2 or missed <= MISSED_DEADLINES_NOTE * (cycles + missed):
        return None
    start = run.timing.start
    held = (cycles - 1) / float(start[-1] - start[0])
    return (
        f"the loop did not hold {run.spec.rate_hz:g} Hz: {missed} of {cycles + missed} deadlines missed "
        f"({missed / (cycles + missed):.0%}), about {held:.0f} Hz held; the controller's sampling assumed "
        f"{run.period * 1e3:g} ms (lower experiment.rate_hz to what this machine holds)"
    )


def run_experiment(
    cfg: AppConfig, options: RunOptions | None = None, log: Callable[[str], None] | None = None
) -> RunResult:
    return build_experiment(cfg, options, log=log).execute()
