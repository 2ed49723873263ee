"""`tbg-hil doctor`: one servo's settings for 1 kHz torque control, each OK, FIX with its fix, or ? (what
this platform cannot check). The registers come from one block READ (`read_block`)."""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from drivers.angle_frame import AngleFrame
from drivers.control_table import MX28_P1
from drivers.dynamixel import Bus, PingResult
from drivers.errors import CommTimeout, FirmwareUnsupported, decode_hardware_error
from drivers.latency import ensure_low_latency
from drivers.models import MODELS, ServoModel, model_names
from hil.commands.hardware import (
    RECOMMENDED_MIN_BAUD,
    common_options,
    guard,
    locate,
    ping_only,
    read_block,
    refuse_shared_id,
    scan_servos,
)
from hil.commands.ports import resolve_port
from hil.errors import UserError


@dataclass(frozen=True, slots=True)
class Check:
    name: str
    value: str
    ok: bool
    fix: str = ""
    status: str = ""  # "?" for what could not be checked (shown as such, never as OK)


DOCTOR_REGISTERS = (
    "return_delay_time",
    "drive_mode",
    "operating_mode",
    "homing_offset",
    "temperature_limit",
    "max_voltage_limit",
    "min_voltage_limit",
    "pwm_limit",
    "status_return_level",
    "hardware_error_status",
    "bus_watchdog",
    "present_input_voltage",
    "present_temperature",
)


def _doctor_checks(bus: Bus, info: PingResult) -> list[Check]:
    sid = info.servo_id
    checks: list[Check] = []
    if info.model_number == MX28_P1.model_number:
        raise FirmwareUnsupported(sid)
    model = MODELS.get(info.model_number)  # drivers/models: the models this tool drives
    if model is None:
        names = ", ".join(sorted(model_names()))
        checks.append(Check("model", info.model_name, False, f"this tool drives {names}"))
        return checks
    checks.append(Check("firmware", f"{model.name} v{info.firmware}", True))
    try:
        values = read_block(bus, sid, DOCTOR_REGISTERS)
    except CommTimeout:  # it answered the PING that found it: a servo at Status Return Level 0
        raise ping_only(bus, sid) from None

    def reg(name: str) -> int:
        return values[name]

    baud_ok = info.baudrate >= RECOMMENDED_MIN_BAUD
    checks.append(
        Check(
            "baud rate",
            f"{info.baudrate} bps",
            baud_ok,
            ""
            if baud_ok
            else f"1 kHz needs >= 1 Mbps: `tbg-hil setup --port {bus.name} --id {sid} --new-baud 3000000`",
        )
    )
    rd = reg("return_delay_time")
    checks.append(
        Check(
            "return delay",
            f"{rd * 2} us",
            rd == 0,
            ""
            if rd == 0
            else "set to 0 (`tbg-hil setup` or `configure()` does it); each reply waits this long",
        )
    )
    srl = reg("status_return_level")
    checks.append(
        Check(
            "status return level",
            str(srl),
            srl in (1, 2),
            "" if srl in (1, 2) else "0 answers pings only: the driver restores it when configuring",
        )
    )
    mode = reg("operating_mode")
    names = {0: "current", 1: "velocity", 3: "position", 4: "extended position", 5: "current-based"}
    names[16] = "PWM"
    want = 0 if model.has_current_mode else 16  # what actuation "auto" configures
    checks.append(
        Check(
            "operating mode",
            f"{mode} ({names.get(mode, '?')})",
            True,
            "" if mode == want else f"the driver switches it to {want} ({names[want]}) when it configures",
        )
    )
    pwm = reg("pwm_limit")
    checks.append(
        Check(
            "PWM limit", f"{pwm} ({100 * pwm / 885:.0f} %)", pwm > 0, "" if pwm > 0 else "0 blocks all torque"
        )
    )
    wd = reg("bus_watchdog")
    checks.append(
        Check(
            "bus watchdog",
            "tripped (-1)" if wd == -1 else f"{wd * 20} ms" if wd else "off",
            wd != -1,
            "" if wd != -1 else "the host went silent with torque on; configuring clears it (writes 0)",
        )
    )
    return checks + _frame_checks(bus, sid, values) + _health_checks(bus, sid, model, values)


def _frame_checks(bus: Bus, sid: int, values: dict[str, int]) -> list[Check]:
    """Homing Offset and Drive Mode (drivers/angle_frame.py): `run` refuses anything but the factory frame."""
    frame = AngleFrame(values["homing_offset"], values["drive_mode"], bus.table["homing_offset"].scale)
    fix = f"`tbg-hil setup --port {bus.name} --id {sid}` writes 0 and the normal direction; `run` refuses it"
    mode = values["drive_mode"]
    return [
        Check("homing offset", frame.offset_text(), frame.homing_offset == 0, fix),
        Check(
            "drive mode",
            f"{mode} ({'reverse' if frame.reverse else 'normal'}"
            + (", time-based profile" if mode & 0x04 else "")
            + ")",
            not frame.reverse,
            fix,
        ),
    ]


def _health_checks(bus: Bus, sid: int, model: ServoModel, values: dict[str, int]) -> list[Check]:
    """Supply voltage, temperature and latched hardware errors (each model's e-manual, addr 144, 146, 70).
    The supply is judged against the model's own rated range (its row's `supply_range`), not the MX-28's:
    an XL330 at its rated 5 V is healthy."""
    checks: list[Check] = []

    def reg(name: str) -> int:
        return values[name]

    v = reg("present_input_voltage") * 0.1
    vmin, vmax = reg("min_voltage_limit") * 0.1, reg("max_voltage_limit") * 0.1
    lo, hi = model.supply_range
    v_ok = vmin <= v <= vmax and lo <= v <= hi
    checks.append(
        Check(
            "voltage",
            f"{v:.1f} V",
            v_ok,
            ""
            if v_ok
            else f"supply {lo:g}-{hi:g} V for the {model.name} (limits {vmin:.1f}-{vmax:.1f} V); "
            f"its motor constants are rated at {model.stall.voltage:g} V",
        )
    )
    temp = reg("present_temperature")
    tlim = reg("temperature_limit")
    t_ok = temp < tlim - 10
    checks.append(
        Check(
            "temperature",
            f"{temp} degC (limit {tlim})",
            t_ok,
            "" if t_ok else "let it cool; reduce duty",
        )
    )
    hw = reg("hardware_error_status")
    checks.append(
        Check(
            "hardware errors",
            ", ".join(decode_hardware_error(hw)) or "none",
            hw == 0,
            ""
            if hw == 0
            else f"remove the cause, then clear it: `tbg-hil reboot --port {bus.name} --id {sid}`",
        )
    )
    return checks


def _latency_check(port: str, bus: Bus, servo_id: int) -> Check:
    """The adapter's latency timer where it can be read (Linux); elsewhere "unknown", with the measured
    round trip and the platform's fix, never OK."""
    lat = ensure_low_latency(port)
    if lat.status == "unknown":
        bus.latency_known = False
        rtt = bus.calibrate(servo_id)
        return Check("latency timer", f"unknown (PING round trip {rtt:.1f} ms)", False, lat.advice, "?")
    value = "none (no adapter)" if lat.status == "none" else f"{lat.value_ms} ms"
    return Check("latency timer", value, lat.ok, lat.advice)


def cmd_doctor(args: argparse.Namespace) -> int:
    args.port = resolve_port(args.port)
    if args.id is None:
        found = scan_servos(args, list(range(253))).found
        if not found:
            raise UserError(f"no servo answered on {args.port}: check power and cable")
        info = found[0]
    else:
        info = locate(args, args.id)
    with Bus.open(args.port, info.baudrate, info.protocol, margin_ms=args.reply_margin_ms) as bus:
        refuse_shared_id(bus, info.servo_id)
        checks = [_latency_check(args.port, bus, info.servo_id)]
        checks += _doctor_checks(bus, info)
    print(f"servo ID {info.servo_id} on {args.port}, {info.baudrate} bps, protocol {info.protocol}")
    for c in checks:
        status = c.status or ("OK " if c.ok else "FIX")
        line = f"  {status} {c.name:<20} {c.value}"
        if c.fix and not c.ok:
            line += f"  -> {c.fix}"
        elif c.fix:
            line += f"  ({c.fix})"
        print(line)
    return 0 if all(c.ok or c.status == "?" for c in checks) else 1


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = subparsers.add_parser("doctor", help="check a servo's settings for 1 kHz torque control")
    common_options(p, with_id=False)
    p.add_argument("--id", type=int, default=None, help="servo ID (default: the first found)")
    p.set_defaults(func=guard(cmd_doctor))
