"""The joint group a run drives: on the in-process emulator (its bus shares the run's clock) or on a
device path (a serial adapter, or a pty served by `tbg-hil emulate`)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from drivers.latency import is_pty
from drivers.motor_model import MotorModel
from drivers.state import JointGroup
from hil.clock import Clock, VirtualClock
from hil.config.app import AppConfig
from hil.wiring.servo_models import joint_servo, servo_settings


def emulator_bus(cfg: AppConfig, clock: Clock) -> Any:
    """The in-process emulator's bus (sim_backend): it shares `clock`, so virtual time advances its
    physics. Without an `ids` key it serves exactly the configured joints."""
    from hil.config.emulator import emulator_config
    from sim_backend import build_bus

    table = dict(cfg.emulator)
    table.setdefault("baud", cfg.experiment.baudrate)  # a config without [emulator] still connects
    table.setdefault("ids", [j.id for j in cfg.joint_list()])
    if "model" not in table and "models" not in table:  # each ID emulates its joint's servo model
        names = [joint_servo(j).name for j in cfg.joint_list()]
        if len(set(names)) == 1:
            table["model"] = names[0]
        else:
            table["models"] = names
    ecfg = emulator_config(table, f"{cfg.source} [emulator]")
    if isinstance(clock, VirtualClock):
        # Virtual time is lock step: replies are ready at once (no wire time against a clock that jumps).
        return build_bus(ecfg, clock, wire_timing=False)
    # Real time: a bus call's catch-up is bounded, so that a plant costlier than real time drops behind
    # the clock instead of stretching every transaction, and the run's stop (signals) stays prompt.
    from sim_backend.catchup import LaggingClock

    return build_bus(ecfg, LaggingClock(clock))


def emulator_lag_note(bus_emu: Any) -> str | None:
    """The run's note when the in-process emulator dropped behind real time (sim_backend.catchup), else
    None."""
    clock = getattr(bus_emu, "clock", None)
    lag, cuts = getattr(clock, "since_mark", (0.0, 0))
    if not cuts:
        return None
    return (
        f"the in-process emulator fell {lag:.3f} s behind real time ({cuts} catch-ups cut short at "
        f"{clock.budget * 1e3:g} ms): its physics could not keep up on this machine, so the emulated arm "
        "ran slower than the clock; this run's timing figures are this machine's, not a servo bus's"
    )


def emulator_port(bus_emu: Any) -> Any:
    """A dynamixel_sdk port onto the in-process emulator's bus."""
    from sim_backend.transport import EmulatedPortHandler

    return EmulatedPortHandler(bus_emu)


def emulator_connect(
    cfg: AppConfig, clock: Clock, motors: Sequence[MotorModel]
) -> tuple[Callable[[], JointGroup], Any]:
    """`connect()` for the run's joint group on the in-process emulator (`emulator_bus`), and its bus."""
    bus_emu = emulator_bus(cfg, clock)

    def connect() -> JointGroup:
        lagging = getattr(bus_emu.clock, "mark", None)
        if lagging is not None:  # the time since the bus was built (imports, planning) is not the run's lag
            bus_emu.tick()
            lagging()
        return joint_group(emulator_port(bus_emu), cfg, motors, clock)

    return connect, bus_emu


def joint_group(
    port: Any, cfg: AppConfig, motors: Sequence[MotorModel], clock: Clock, servos: Sequence[Any] | None = None
) -> JointGroup:
    """The joint group on `port` (a device path or an SDK port object): a TorqueServo on a Bus at the
    config's baud rate and protocol, with `servos` (drivers.servo.ServoSettings; default: every joint
    with its own driver motor model, `motors` in [[joint]] order), the Bus Watchdog and the missed-read
    tolerance of the config. The bus is closed again if the group cannot be built."""
    from drivers.dynamixel import Bus
    from drivers.servo import DriverSettings, TorqueServo

    exp = cfg.experiment
    # A pty's peer is an emulator process that the OS may not schedule for several ms: a wider reply
    # margin turns those waits into late cycles instead of lost replies.
    margin = {"margin_ms": 10.0} if isinstance(port, str) and is_pty(port) else {}
    if servos is None:
        servos = servo_settings(cfg, motors)
    bus = Bus.open(port, exp.baudrate, exp.protocol, **margin)
    try:
        return TorqueServo(
            bus,
            list(servos),
            clock=clock,
            settings=DriverSettings(watchdog_s=exp.watchdog_s, failure_tolerance=cfg.limits.max_missed_reads),
        )
    except BaseException:
        bus.close()
        raise
