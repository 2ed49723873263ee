"""Wiring: config -> (in-process emulator | serial port) -> joint group -> controller -> run -> recording.

`build_experiment(cfg, options)` builds everything a `hil.runtime.run.Run` needs:
- the joint group: `drivers.servo.TorqueServo` (one servo per [[joint]], or [experiment] servo_id) on a
  `drivers.dynamixel.Bus`, opened on the in-process emulator's port (`sim_backend`) or on a device path
  (hardware, or a pty served by `tbg-hil emulate`);
- the clock: real time, or virtual time shared with the emulator (lock step, as fast as possible);
- the controller: hil.controllers.pendulum with the registered law of [controller] law on the TBG of
  [tbg], shifted to each segment's start and started from the measured e_i; a law without a TBG
  (polyakov) drives the MOVE segments and Theorem 3.2 the REACH segments;
- the friction compensation ([controller] friction_compensation, hil.pendulum): the driver's motor model
  keeps its friction terms only in mode "measured"; in mode "reference" the controller adds tau_f itself;
- the feasibility check (hil.safety) and the torque clamp from the motor model at the measured voltage;
- the sinks: the Parquet recorder (crash-safe) and optionally Rerun.

A single run is one segment (MOVE, HOLD). The Fig. 4 sequence (`[sequence] starts`) is, per start, a
REACH segment to the start angle and then the experiment's MOVE/HOLD segment to theta_d.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from drivers.motor_model import MotorModel
from drivers.settings import WATCHDOG_STEP_S, watchdog_register
from drivers.state import JointGroup, JointStates
from hil import laws
from hil.baselines import PolyakovILF
from hil.clock import Clock, RealClock, VirtualClock
from hil.config import AppConfig, JointConfig, with_overrides
from hil.control import Sampling
from hil.controllers.pendulum import LawChoice, PendulumController
from hil.controllers.schedule import Segment
from hil.errors import UserError
from hil.pendulum import FrictionCompensation, PendulumParams
from hil.runtime.run import Run, RunResult, RunSpec
from hil.safety import Feasibility, check_feasibility, stall_torque
from hil.schema import from_mapping
from hil.tbg import TBG
from hil.telemetry import MultiSink, NullSink, Phase, RunRecorder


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


@dataclass(frozen=True, slots=True)
class PolyakovTuning:
    """The Polyakov law used for law = "polyakov": its time scale w, how it was chosen, and what it does on
    the double integrator from the tuning point (settling time, Polyakov's bound)."""

    law: PolyakovILF
    w: float
    method: str
    x0: tuple[float, float] | None
    settling_time: float
    settling_bound: float

    def describe(self) -> str:
        how = (
            f"settles in {self.settling_time:.3f} s from e = [{self.x0[0]:.3f}, {self.x0[1]:.3f}] "
            "on the double integrator"
            if self.x0 is not None
            else "its settling-time bound is the nominal time"
        )
        return f"Polyakov ILF time scale w = {self.w:.4f} ({how}; bound {self.settling_bound:.3f} s)"


def tune_polyakov(cfg: AppConfig) -> PolyakovTuning:
    """PolyakovILF from [polyakov], time-scaled to a nominal [polyakov] nominal_s (see PolyakovConfig).

    "bound": w = T_bound(1) / nominal_s (the bound scales as 1/w). "first_start": hil.baselines.tuning's
    batched search on the double integrator at the loop period, from e = [q0 - theta_d, 0]."""
    from hil.baselines.tuning import tune

    p = cfg.polyakov
    base = PolyakovILF(p.K, p.mu0, p.mu_inf, p.alpha)
    if p.tuning == "bound":
        w = base.settling_bound / p.nominal_s  # the bound is for time scale 1 and scales as 1 / w
        return PolyakovTuning(base.time_scaled(w), w, "bound", None, math.nan, p.nominal_s)
    if p.tune_from:
        x0 = (float(p.tune_from[0]), float(p.tune_from[1]))
    else:
        assert cfg.sequence is not None and cfg.sequence.starts  # checked by the config
        x0 = (cfg.sequence.starts[0] - cfg.experiment.theta_d, 0.0)
    dt = 1.0 / cfg.experiment.rate_hz
    try:
        tuned = tune([base], target=p.nominal_s, x0=x0, dt=dt, refinements=1)[0]
    except ValueError as exc:
        raise UserError(f"{cfg.source} [polyakov]: {exc}") from None
    law = tuned.law
    assert isinstance(law, PolyakovILF)
    bound = base.settling_bound / tuned.w
    return PolyakovTuning(law, tuned.w, "first_start", x0, tuned.settling_time, bound)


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


def motor_model(cfg: AppConfig) -> MotorModel:
    """The identified motor model of [motor], friction terms included."""
    return from_mapping(MotorModel, cfg.motor, cfg.source, prefix="motor.") if cfg.motor else MotorModel()


def driver_motor_model(cfg: AppConfig) -> MotorModel:
    """The driver's motor model: its measured-velocity friction compensation only in mode "measured";
    otherwise zero friction, so that the loop's feed-forward is not counted twice."""
    motor = motor_model(cfg)
    if cfg.controller.friction_compensation == "measured":
        return motor
    return replace(motor, friction_coulomb=0.0, friction_viscous=0.0)


def friction_compensation(cfg: AppConfig) -> FrictionCompensation | None:
    """The loop's feed-forward (mode "reference") from [motor]'s identified friction, else None."""
    ctrl = cfg.controller
    if ctrl.friction_compensation != "reference":
        return None
    from drivers.control_table import RAD_S_PER_P2_VEL

    motor = motor_model(cfg)
    return FrictionCompensation(
        motor.friction_coulomb,
        motor.friction_viscous,
        ctrl.friction_deadband,
        back_emf=motor.damping,
        velocity_lsb=RAD_S_PER_P2_VEL if ctrl.velocity_truncated else 0.0,
    )


def _emulator_connect(
    cfg: AppConfig, clock: Clock, motor: MotorModel
) -> tuple[Callable[[], JointGroup], Any]:
    """The in-process emulator: its bus shares `clock`, so virtual time advances its physics. Without an
    `ids` key it serves exactly the configured joints."""
    from hil.emulator_config import emulator_config
    from sim_backend import build_bus
    from sim_backend.transport import EmulatedPortHandler

    table = dict(cfg.emulator)
    table.setdefault("baud", cfg.experiment.baudrate)  # a config without [emulator] still connects
    table.setdefault("ids", [j.id for j in cfg.joint_list()])
    ecfg = emulator_config(table, f"{cfg.source} [emulator]")
    # Virtual time is lock step: replies are ready at once (no wire time against a clock that jumps).
    bus_emu = build_bus(ecfg, clock, wire_timing=False if isinstance(clock, VirtualClock) else None)

    def connect() -> JointGroup:
        return _joint_group(EmulatedPortHandler(bus_emu), cfg, motor, clock)

    return connect, bus_emu


def _joint_group(port: Any, cfg: AppConfig, motor: MotorModel, clock: Clock) -> JointGroup:
    from drivers.dynamixel import Bus
    from drivers.servo import DriverSettings, ServoSettings, TorqueServo

    exp = cfg.experiment
    # A pty's peer is an emulator process that the OS may not schedule for several ms: a wider reply
    # margin turns those waits into late cycles instead of lost replies.
    margin = {"margin_ms": 10.0} if isinstance(port, str) and _is_pty(port) else {}
    bus = Bus.open(port, exp.baudrate, exp.protocol, **margin)
    try:
        return TorqueServo(
            bus,
            [ServoSettings(id=j.id, motor=motor) for j in cfg.joint_list()],
            clock=clock,
            settings=DriverSettings(watchdog_s=exp.watchdog_s, failure_tolerance=cfg.limits.max_missed_reads),
        )
    except BaseException:
        bus.close()
        raise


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
            )
        )
    if not sinks:
        return NullSink(), None
    return (sinks[0] if len(sinks) == 1 else MultiSink(sinks)), recorder


@dataclass
class Experiment:
    """A configured run, ready to `execute()`; exposes the emulator (if any) for tests and reports."""

    cfg: AppConfig
    options: RunOptions
    clock: Clock
    run: Run
    emulator: Any = None
    recorder: RunRecorder | None = None
    polyakov: PolyakovTuning | None = None

    def execute(self) -> RunResult:
        return self.run.execute()


def _joint_model(cfg: AppConfig, joint: JointConfig) -> PendulumParams:
    return joint.model if joint.model is not None else cfg.model


def build_controller(
    cfg: AppConfig, motor: MotorModel, polyakov: PolyakovTuning | None
) -> tuple[PendulumController, TBGCache]:
    """The pendulum controller of `cfg`: the registered law per joint, the TBGs built before the loop."""
    if cfg.arm:  # a URDF arm: computed torque on its rigid-body model (hil.controllers.arm)
        from hil.controllers.arm import build_arm_controller

        arm_tbgs = TBGCache(cfg)
        arm = build_arm_controller(cfg, motor, arm_tbgs, segments_for(cfg), friction_compensation(cfg))
        return arm, arm_tbgs  # type: ignore[return-value]
    ctrl, exp = cfg.controller, cfg.experiment
    joints = cfg.joint_list()
    models = [_joint_model(cfg, j) for j in joints]
    tbgs = TBGCache(cfg)
    segments = segments_for(cfg)
    for seg in segments:
        tbgs(seg.tau_s)  # build before the loop starts
    entry = laws.get(ctrl.law, cfg.source)
    move = LawChoice(entry, cfg.law_params[entry.name], polyakov)
    reach = move if entry.uses_tbg else LawChoice(laws.get("linear"), cfg.law_params["linear"])
    dt = 1.0 / exp.rate_hz
    sampling = Sampling(dt, "zoh") if ctrl.sampling == "zoh" else None
    margin = cfg.limits.feasibility_margin

    fr = friction_compensation(cfg)

    def feasibility(j: int, seg: Segment, target: float, e_i: np.ndarray, voltage: float) -> Feasibility:
        # the loop's own model: the driver's motor (duty with back-EMF) and the controller's friction push
        return check_feasibility(tbgs, seg.tau_s, e_i, target, models[j], motor, voltage, margin, friction=fr)

    controller = PendulumController(
        [j.name for j in joints],
        models,
        segments,
        move,
        reach,
        tbgs,
        dt,
        sampling,
        [fr] * len(joints),
        feasibility,
    )
    return controller, tbgs


def _hardware_connect(cfg: AppConfig, options: RunOptions, clock: Clock, motor: MotorModel, notes: list[str]):
    port = options.port or cfg.experiment.port
    if not _is_pty(port):
        from drivers.latency import ensure_low_latency

        # an FTDI adapter at its default 16 ms holds every reply that long: 1 kHz needs 1 ms
        lat = ensure_low_latency(port)
        if lat.changed or not lat.ok:
            notes.append(lat.advice)

    def connect() -> JointGroup:
        return _joint_group(port, cfg, motor, clock)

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
    use_hw = options.port is not None or (exp.backend == "hardware" and not options.emulator)
    if options.port is not None and options.emulator:
        raise UserError("--port and --emulator exclude each other: pick the serial device or the emulator")
    if use_hw and options.virtual_time:
        raise UserError("--virtual-time needs the in-process emulator: drop --port (or pass --emulator)")
    _refuse_a_bus_too_slow(cfg)
    if clock is None:
        clock = VirtualClock() if options.virtual_time else RealClock()
    motor = driver_motor_model(cfg)
    full_motor = motor_model(cfg)
    emulator = None
    notes: list[str] = []
    if use_hw:
        connect = _hardware_connect(cfg, options, clock, motor, notes)
    else:
        connect, emulator = _emulator_connect(cfg, clock, motor)
    polyakov = tune_polyakov(cfg) if cfg.controller.law == "polyakov" else None
    controller, _tbgs = build_controller(cfg, motor, polyakov)

    def torque_limit(states: JointStates) -> np.ndarray:
        if cfg.limits.torque_max:
            return np.full(states.m, cfg.limits.torque_max)
        return np.array([stall_torque(full_motor, float(v)) for v in states.voltage])

    realtime = exp.realtime and not options.virtual_time
    if realtime and use_hw and _is_pty(options.port or exp.port):
        # The SDK busy-polls for replies: at SCHED_FIFO it would starve an emulator process serving the
        # pty on the same CPU until every read timed out.
        realtime = False
        notes.append("real-time hardening off: the port is a pty (an emulator on this machine)")
    arm_warnings = _watchdog_messages(exp.watchdog_s, notes)
    from hil.joint_limits import joint_limits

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
    if polyakov is not None:
        notes.append(polyakov.describe())
    run.notes.extend(notes)
    return Experiment(cfg, options, clock, run, emulator, recorder, polyakov)


def _is_pty(port: str) -> bool:
    real = os.path.realpath(port)
    return real.startswith("/dev/pts/") or real.startswith("/dev/pty")


def run_experiment(
    cfg: AppConfig, options: RunOptions | None = None, log: Callable[[str], None] | None = None
) -> RunResult:
    return build_experiment(cfg, options, log=log).execute()


__all__ = [
    "Experiment",
    "PolyakovTuning",
    "RunOptions",
    "TBGCache",
    "build_controller",
    "build_experiment",
    "driver_motor_model",
    "friction_compensation",
    "run_experiment",
    "segments_for",
    "tune_polyakov",
    "with_overrides",
]
