"""`tbg-hil scan | doctor | setup`: find servos, check a servo's settings for 1 kHz torque control
(hil/commands/doctor.py), set ID and baud rate. Every user mistake (missing or busy port, no servo, wrong
baud rate or protocol, the 1.0 firmware) becomes a `UserError`: one line, exit 2. Without `--port`, the
only U2D2 present is used."""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
import time
from dataclasses import asdict

from drivers.angle_frame import REVERSE_BIT, AngleFrame
from drivers.control_table import MX28_P1
from drivers.dynamixel import UNKNOWN_LATENCY_MS, Bus, PingResult
from drivers.errors import (
    CommError,
    CommTimeout,
    CorruptReply,
    DriverError,
    FirmwareUnsupported,
)
from drivers.latency import is_pty, read_latency_timer
from drivers.models import MODELS, model_names
from drivers.scan import SCAN_BAUDRATES, ScanReport, count_steps, id_conflict, scan, scan_duration_s
from hil import jsonout
from hil.commands.ports import resolve_port
from hil.errors import UserError

RECOMMENDED_MIN_BAUD = 1_000_000  # 1 kHz needs one READ + one WRITE per ms (facts file, "The wire")
# These commands are not time-critical: wait longer for each reply than the 1 kHz loop does, so that a
# busy host or a slow adapter does not turn into "not found".
MARGIN_MS = 10.0
RETRIES = 3
PORT_HELP = "serial device, e.g. /dev/serial/by-id/usb-FTDI_... or COM3 (default: the only U2D2)"


def int_list(text: str, what: str, lo: int, hi: int) -> list[int]:
    """'1,2,5-7' -> [1, 2, 5, 6, 7], each in [lo, hi]."""
    out: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if not part:
                continue
            if "-" in part:
                a, b = (int(x) for x in part.split("-", 1))
                out.extend(range(a, b + 1))
            else:
                out.append(int(part))
    except ValueError:
        raise UserError(f"--{what} {text!r}: not a list of numbers; write e.g. 1,2,5-7") from None
    bad = [v for v in out if not lo <= v <= hi]
    if bad:
        raise UserError(f"--{what} {text!r}: {bad[0]} is outside {lo}..{hi}")
    if not out:
        raise UserError(f"--{what} {text!r}: empty; write e.g. 1,2,5-7")
    return out


def _bauds(args: argparse.Namespace) -> list[int]:
    return int_list(args.baud, "baud", 1, 10_000_000) if args.baud else list(SCAN_BAUDRATES)


def _protocols(args: argparse.Namespace) -> list[int] | None:
    """The protocol asked for, or None: 2.0 first, 1.0 only if 2.0 finds nothing."""
    return [args.protocol] if args.protocol else None


def scan_servos(args: argparse.Namespace, ids: list[int], all_bauds: bool = False) -> ScanReport:
    """`drivers.scan.scan` with a progress bar on stderr (shown on a terminal only)."""
    from tqdm import tqdm

    bauds, protocols = _bauds(args), _protocols(args)
    total = count_steps(bauds, protocols or [2, 1], ids)
    with tqdm(total=total, desc="scan", unit="step", file=sys.stderr, disable=None, leave=False) as bar:
        return scan(
            args.port, bauds, protocols, ids, args.reply_margin_ms, all_bauds=all_bauds, progress=bar.update
        )


def locate(args: argparse.Namespace, servo_id: int) -> PingResult:
    """Find `servo_id` at the given (or any) baud rate and protocol."""
    found: tuple[PingResult, ...] = ()
    for _ in range(RETRIES):  # one lost reply is not "not found"
        found = scan_servos(args, [servo_id]).found
        if found:
            break
    if not found:
        bauds = args.baud or "any standard rate"
        proto = args.protocol or "1 or 2"
        raise UserError(
            f"servo ID {servo_id} not found on {args.port} at {bauds}, protocol {proto}: check power and "
            f"cable, and run `tbg-hil scan --port {args.port}` to see which IDs and baud rates answer"
        )
    return found[0]


# ---------------------------------------------------------------- scan


def _scan_time_hint(args: argparse.Namespace, ids: list[int]) -> str:
    """How long the Protocol 1.0 sweep costs, and how to skip it (README, "Scan timing")."""
    bauds = _bauds(args)
    lat = 1.0 if is_pty(args.port) else float(read_latency_timer(args.port) or UNKNOWN_LATENCY_MS)
    p1 = scan_duration_s(bauds, [1], len(ids), lat, args.reply_margin_ms)
    p16 = scan_duration_s(bauds, [1], len(ids), UNKNOWN_LATENCY_MS, args.reply_margin_ms)
    return (
        f"the Protocol 1.0 sweep alone takes up to {p1:.0f} s here ({p16:.0f} s at a 16 ms latency "
        f"timer): `--protocol 2` skips it (an MX-28(2.0) answers 2.0), `--baud` and `--ids` narrow it"
    )


def cmd_scan(args: argparse.Namespace) -> int:
    args.port = resolve_port(args.port)
    ids = int_list(args.ids, "ids", 0, 252) if args.ids else list(range(253))
    report = scan_servos(args, ids, all_bauds=args.all_bauds)
    for c in report.conflicts:
        print(c.message(), file=sys.stderr)
    found = report.found
    if not found:
        hint = "" if args.protocol == 2 else f"; {_scan_time_hint(args, ids)}"
        raise UserError(
            f"no servo answered on {args.port} (baud {args.baud or 'all standard rates'}, protocol "
            f"{args.protocol or '1 and 2'}, IDs {args.ids or '0-252'}): check the servo's power (12 V) and "
            f"the cable; a U2D2 needs its power hub or a supply{hint}"
        )
    if args.json:
        rows = [{**asdict(f), "model_name": f.model_name} for f in found]
        print(jsonout.dumps(rows))
        return 0
    print(f"{'ID':>3}  {'model':<12} {'number':>6}  {'firmware':>8}  {'protocol':>8}  {'baud':>8}")
    for f in found:
        fw = "?" if f.firmware is None else str(f.firmware)
        row = f"{f.servo_id:>3}  {f.model_name:<12} {f.model_number:>6}  {fw:>8}"
        print(f"{row}  {f.protocol:>8}  {f.baudrate:>8}")
    if any(f.model_number == MX28_P1.model_number for f in found):
        print("note: model 29 runs the Protocol 1.0 firmware; torque control needs the 2.0 firmware")
    last = report.bauds_tried[-1]
    if not args.all_bauds and len(report.bauds_tried) < len(_bauds(args)) * len(_protocols(args) or [2]):
        print(f"(stopped at {last[1]} bps, the first rate that answered; --all-bauds tries the others)")
    return 0


# ---------------------------------------------------------------- setup


def refuse_shared_id(bus: Bus, sid: int) -> None:
    """Two servos answering one ID (two factory-new servos are both ID 1): reads return either one's bytes
    or a collision, and a write changes both. Refused (drivers/scan.py `id_conflict`)."""
    clash = id_conflict(bus, sid)
    if clash is not None:
        raise UserError(
            f"servo ID {sid} on {bus.name} at {bus.baudrate} bps: {clash.detail}: two servos answer this ID; "
            f"connect them one at a time and give each its own: `tbg-hil setup --port {bus.name} --id {sid} "
            f"--new-id N` with only one of them on the bus"
        )


def _read(bus: Bus, sid: int, name: str) -> int:
    """A register, retried: a lost reply here is noise, not a verdict. After a failed try the late reply
    is waited out and dropped (`_settle`), so that it cannot pass for the next try's (issue 25 item 1)."""
    for attempt in range(RETRIES):
        try:
            return bus.read_register(sid, name, retries=0)
        except (CommTimeout, CorruptReply):
            if attempt == RETRIES - 1:
                raise
            _settle(bus)
    raise AssertionError("unreachable")


def ping_only(bus: Bus, sid: int) -> UserError:
    """What to say when a servo that answered PING answers no READ: its Status Return Level is 0 (PING
    only), as another program may leave it; "check power and cabling" would send the user the wrong way."""
    return UserError(
        f"servo ID {sid} on {bus.name} answers PING but not READ: its Status Return Level is 0 (PING only; "
        f"another program may have set it). `tbg-hil setup --port {bus.name} --id {sid}` sets it back to 2 "
        "(`tbg-hil run` restores it when it configures the servo)"
    )


def restore_replies(bus: Bus, sid: int) -> list[str]:
    """Status Return Level 2 on a servo that answers PING but no READ (level 0), verified by reading it
    back; what was changed, in words (nothing when it already answers reads)."""
    try:
        _read(bus, sid, "status_return_level")
        return []
    except CommTimeout:
        pass
    bus.write_register(sid, "status_return_level", 2, ack=False)
    _settle(bus)
    try:
        _verify(bus, sid, "status_return_level", 2)
    except CommTimeout:
        raise ping_only(bus, sid) from None
    return ["status return level 0 (PING only) -> 2"]


def _settle(bus: Bus) -> None:
    """Let an unwanted acknowledgement arrive, then drop it, so the next read gets its own reply."""
    time.sleep(bus.reply_timeout_ms(12) / 1000.0)
    bus.port.clearPort()


def _ping(bus: Bus, sid: int) -> int | None:
    for _ in range(RETRIES):
        model = bus.ping(sid)
        if model is not None:
            return model
    return None


def _write(bus: Bus, sid: int, name: str, value: int, verify_id: int | None = None) -> None:
    bus.write_register(sid, name, value, ack=False)
    _settle(bus)
    _verify(bus, sid if verify_id is None else verify_id, name, value)


def _verify(bus: Bus, sid: int, name: str, wanted: int) -> None:
    got = _read(bus, sid, name)
    if got != wanted:
        raise UserError(f"servo ID {sid}: {name} reads {got} after writing {wanted}: retry; check the cable")


def _locate_for_setup(args: argparse.Namespace) -> tuple[PingResult, int | None]:
    """The servo to set up and the new rate. `--baud` is the CURRENT rate, as in scan, doctor and reboot;
    the new one is `--new-baud`. Before, `setup --baud N` meant the new rate: when only `--baud N` is given
    and the servo does not answer at N but does elsewhere, that old meaning is kept, with a line saying so;
    where it answers at N, both meanings agree (nothing to change)."""
    if args.current_baud is not None:
        print("note: `setup --current-baud` is deprecated: use `--baud` (the current rate)", file=sys.stderr)
        args.baud = args.baud or args.current_baud
    old_style = args.baud is not None and args.new_baud is None and "," not in args.baud
    if not old_style:
        return locate(args, args.id), args.new_baud
    found = scan_servos(args, [args.id]).found
    if found:
        return found[0], None
    wanted = int_list(args.baud, "baud", 1, 10_000_000)[0]
    args.baud = None
    info = locate(args, args.id)
    print(
        f"note: `setup --baud {wanted}` now names the servo's current rate (as in scan, doctor, reboot); the "
        f"new rate is `--new-baud {wanted}`: taken as the new rate, as before",
        file=sys.stderr,
    )
    return info, wanted


def cmd_setup(args: argparse.Namespace) -> int:
    args.port = resolve_port(args.port)
    info, wanted_baud = _locate_for_setup(args)
    model = MODELS.get(info.model_number)  # drivers/models: the models this tool drives
    if model is None:
        if info.model_number == MX28_P1.model_number:
            raise FirmwareUnsupported(args.id)
        names = ", ".join(sorted(model_names()))
        raise UserError(f"servo ID {args.id} is a {info.model_name}: `setup` handles {names}")
    new_id = args.new_id if args.new_id is not None else info.servo_id
    if not 0 <= new_id <= 252:
        raise UserError(f"--new-id {new_id}: a servo ID is 0..252")
    new_baud = wanted_baud if wanted_baud is not None else info.baudrate
    try:
        baud_code = model.table.baud_code(new_baud)  # the model's own codes (the X330 stop at 4 Mbps)
    except ValueError as exc:
        raise UserError(f"--new-baud {new_baud}: {exc}") from None
    sid = info.servo_id
    with Bus.open(args.port, info.baudrate, 2, margin_ms=args.reply_margin_ms) as bus:
        refuse_shared_id(bus, sid)
        if new_id != sid and _ping(bus, new_id) is not None:
            raise UserError(f"ID {new_id} is already taken on {args.port}: choose another --new-id")
        # Every write goes out unacknowledged and is verified by reading back: that works whatever the
        # Status Return Level, and for the ID and baud-rate writes, whose reply comes from the new ID or at
        # the new rate. Reading back needs level 1 or 2: a servo left at 0 answers PING only.
        bus.write_register(sid, "torque_enable", 0, ack=False)  # first of all: nothing moves meanwhile
        replies = restore_replies(bus, sid)  # Status Return Level is RAM (68) on Protocol 2.0
        _write(bus, sid, "torque_enable", 0)  # EEPROM is locked while torque is on
        if _read(bus, sid, "return_delay_time") != 0:
            _write(bus, sid, "return_delay_time", 0)
        changes = replies + _factory_frame(bus, sid)
        if new_id != sid:
            _write(bus, sid, "id", new_id, verify_id=new_id)
        if new_baud != info.baudrate:
            bus.write_register(new_id, "baud_rate", baud_code, ack=False)
            # Switching the host's rate while the packet is still leaving would garble it: drain the output,
            # then give the servo its reply time to act on it.
            with contextlib.suppress(OSError, AttributeError):
                bus.port.ser.flush()
            _settle(bus)
            bus.set_baudrate(new_baud)
            _settle(bus)
            if _ping(bus, new_id) is None:
                raise UserError(
                    f"servo ID {new_id} does not answer at {new_baud} bps after the change: run "
                    f"`tbg-hil scan --port {args.port}` to find it"
                )
            _verify(bus, new_id, "baud_rate", baud_code)
    print(
        f"servo ID {new_id} on {args.port}: {new_baud} bps (code {baud_code}), return delay 0 us, "
        f"protocol 2{''.join(f', {c}' for c in changes)}: verified"
    )
    return 0


def read_block(bus: Bus, sid: int, names: tuple[str, ...]) -> dict[str, int]:
    """The registers `names`, all from ONE block READ spanning them (retried as a whole). A Protocol 2.0
    status packet carries no address: after a lost reply, a late reply to an earlier read of the same
    length would pass for another register's value (issue 25 item 1). A block's reply has a length no
    other read here has, and every value in it comes from the same instant."""
    regs = [bus.table[n] for n in names]
    start = min(r.address for r in regs)
    length = max(r.address + r.size for r in regs) - start
    for attempt in range(RETRIES):
        try:
            reply = bus.read(sid, start, length, f"READ {start}+{length} (doctor's registers)")
            break
        except (CommTimeout, CorruptReply):
            if attempt == RETRIES - 1:
                raise
            _settle(bus)  # a late reply to this attempt must not meet the next one
    return {r.name: r.decode(r.from_bytes(reply.data, start)) for r in regs}


def _factory_frame(bus: Bus, sid: int) -> list[str]:
    """Homing Offset 0 and Drive Mode's Reverse bit cleared (drivers/angle_frame.py), each verified; what
    was changed, in words (another program's calibration is overwritten: say so)."""
    v = read_block(bus, sid, ("drive_mode", "homing_offset"))
    frame = AngleFrame(v["homing_offset"], v["drive_mode"], bus.table["homing_offset"].scale)
    changes = []
    if frame.homing_offset:
        _write(bus, sid, "homing_offset", 0)
        changes.append(f"homing offset {frame.offset_text()} -> 0")
    if frame.reverse:
        _write(bus, sid, "drive_mode", frame.drive_mode & ~REVERSE_BIT)
        changes.append("drive mode reverse -> normal")
    return changes


def guard(func):  # type: ignore[no-untyped-def]
    """Driver errors that are not user errors (none should escape, but a cable can fail mid-command)
    still become one line."""

    def run(args: argparse.Namespace) -> int:
        check_margin(args.reply_margin_ms)
        try:
            return int(func(args))
        except (DriverError, CommError) as exc:
            if isinstance(exc, UserError):
                raise
            raise UserError(str(exc)) from None

    return run


MAX_MARGIN_MS = 1000.0


def check_margin(value: float) -> float:
    """--reply-margin-ms must be finite and within 0..1000 ms: NaN or 1e9 would make every wait endless."""
    if not math.isfinite(value) or not 0.0 <= value <= MAX_MARGIN_MS:
        raise UserError(f"--reply-margin-ms {value:g}: outside 0..{MAX_MARGIN_MS:g} ms; give e.g. 10")
    return value


def _margin(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--reply-margin-ms",
        type=float,
        default=MARGIN_MS,
        help=f"extra wait for each reply beyond wire time and adapter latency (default {MARGIN_MS:g} ms)",
    )


def common_options(p: argparse.ArgumentParser, with_id: bool) -> None:
    p.add_argument("--port", default=None, help=PORT_HELP)
    _margin(p)
    p.add_argument("--baud", default=None, help="baud rate(s) to try, e.g. 57600,1000000 (default: all)")
    p.add_argument("--protocol", type=int, choices=(1, 2), default=None, help="1 or 2 (default: both)")
    if with_id:
        p.add_argument("--ids", default=None, help="IDs to ping, e.g. 1-10 (default 0-252)")


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = subparsers.add_parser("scan", help="find servos: ID, model, firmware, protocol, baud rate")
    common_options(p, with_id=True)
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--all-bauds", action="store_true", help="go on after the first rate that answers")
    p.set_defaults(func=guard(cmd_scan))

    p = subparsers.add_parser("setup", help="set a servo's ID, baud rate and return delay, verified")
    p.add_argument("--port", default=None, help=PORT_HELP)
    _margin(p)
    p.add_argument("--id", type=int, required=True, help="the servo's current ID")
    p.add_argument("--new-id", type=int, default=None, help="new ID (0-252)")
    p.add_argument("--new-baud", type=int, default=None, help="new baud rate, e.g. 3000000")
    p.add_argument("--baud", default=None, help="its current baud rate(s) to try (default: search)")
    p.add_argument("--current-baud", default=None, help=argparse.SUPPRESS)  # deprecated: --baud
    # 2.0 first, then 1.0: a 1.0 firmware is then named as such, not "not found"
    p.add_argument("--protocol", type=int, choices=(2,), default=None, help=argparse.SUPPRESS)
    p.set_defaults(func=guard(cmd_setup))
