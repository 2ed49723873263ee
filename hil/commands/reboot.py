"""`tbg-hil reboot --id N`: clear a latched hardware error, after saying what it was.

A hardware error (MX-28(2.0) Hardware Error Status, addr 70: input voltage, overheating, encoder,
electrical shock, overload) turns torque off and sets the Alert bit of every status packet; only the REBOOT
instruction (Protocol 2.0, 0x08) or a power cycle clears it. The servo's RAM returns to its defaults, so
the next `run` configures it again. The cause must be gone, or the error latches again at once.
"""

from __future__ import annotations

import argparse

from drivers.control_table import MX28_P1
from drivers.dynamixel import Bus
from drivers.errors import CommTimeout, CorruptReply, FirmwareUnsupported, decode_hardware_error
from hil.commands.hardware import MARGIN_MS, PORT_HELP, RETRIES, check_margin, int_list, locate
from hil.commands.ports import resolve_port
from hil.errors import UserError

REBOOT_WAIT_S = 3.0  # [s] for the servo to answer a ping again (it boots in well under 1 s)


def _status(bus: Bus, sid: int) -> int:
    for attempt in range(RETRIES):
        try:
            return bus.hardware_error_status(sid)
        except (CommTimeout, CorruptReply):
            if attempt == RETRIES - 1:
                raise
    raise AssertionError("unreachable")


def _words(bits: int) -> str:
    return ", ".join(decode_hardware_error(bits)) or "none"


def _baud(args: argparse.Namespace, sid: int) -> int:
    """`--baud` as given (one rate), or the rate `sid` answers at, searched as `doctor` does."""
    if args.baud is not None and "," not in args.baud:
        return int_list(args.baud, "baud", 1, 10_000_000)[0]
    args.protocol = None  # 2.0 first, then 1.0: a 1.0 firmware is named (and told to power-cycle)
    info = locate(args, sid)
    if info.protocol == 1:
        if info.model_number == MX28_P1.model_number:
            raise UserError(f"{FirmwareUnsupported(sid)}; it has no REBOOT: power-cycle it instead")
        raise UserError(f"servo ID {sid} answers Protocol 1.0 only, which has no REBOOT: power-cycle it")
    return info.baudrate


def cmd_reboot(args: argparse.Namespace) -> int:
    check_margin(args.reply_margin_ms)
    args.port = resolve_port(args.port)
    sid = args.id
    if not 0 <= sid <= 252:
        raise UserError(f"--id {sid}: a servo ID is 0..252")
    baud = _baud(args, sid)
    with Bus.open(args.port, baud, 2, margin_ms=args.reply_margin_ms) as bus:
        try:
            bus.require(sid)
        except FirmwareUnsupported as exc:  # no REBOOT in Protocol 1.0
            raise UserError(f"{exc}; a Protocol 1.0 servo has no REBOOT: power-cycle it instead") from None
        before = _status(bus, sid)
        print(f"servo ID {sid} on {args.port}: hardware error status 0x{before:02X} ({_words(before)})")
        bus.reboot(sid, wait_s=REBOOT_WAIT_S)
        after = _status(bus, sid)
    if after == 0:
        verdict = "cleared" if before else "nothing to clear"
        print(
            f"servo ID {sid} rebooted: hardware error status 0x00 ({verdict}); torque is off, RAM at defaults"
        )
        return 0
    raise UserError(
        f"servo ID {sid} rebooted but its hardware error is back: 0x{after:02X} ({_words(after)}): the "
        f"cause is still there (supply voltage, temperature, a blocked or overloaded joint): remove it, then "
        f"rerun `tbg-hil reboot --port {args.port} --id {sid}`"
    )


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = subparsers.add_parser(
        "reboot", help="clear a servo's latched hardware error (REBOOT), saying what it was"
    )
    p.add_argument("--port", default=None, help=PORT_HELP)
    p.add_argument("--id", type=int, required=True, help="the servo's ID")
    p.add_argument(
        "--baud", default=None, help="its current baud rate(s) to try (default: search, as doctor)"
    )
    p.add_argument(
        "--reply-margin-ms",
        type=float,
        default=MARGIN_MS,
        help=f"extra wait for each reply (default {MARGIN_MS:g} ms)",
    )
    p.set_defaults(func=cmd_reboot)
