"""Serial ports: list them, recognise the U2D2, pick the only one, and say why a port will not open.

The U2D2 is an FTDI FT232H bridge, USB VID:PID 0403:6014 (other FTDI chips share the vendor 0403, e.g.
the FT232R 0403:6001 of the older USB2DYNAMIXEL). Its stable Linux name is the udev link
/dev/serial/by-id/usb-FTDI_..._<serial>-if00-port0: unlike /dev/ttyUSBn it survives a replug and the order
in which adapters enumerate.

`SerialPortHandler` is the SDK PortHandler the driver opens device paths with (any baud rate, exclusive).

Port errors are classified per platform, each with its fix: missing, permission denied (Linux dialout),
busy or "Access is denied" (Windows: another program, usually DYNAMIXEL Wizard, holds it), and on Linux
the two services that grab USB-serial adapters: brltty (a braille driver that claims some adapters, CH340
and some FTDI ones, so the ttyUSB node vanishes) and ModemManager (probes every new serial device for a
modem for ~10 s).
"""

from __future__ import annotations

import contextlib
import errno
import os
import platform
import select
import shutil
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import dynamixel_sdk as sdk
import serial
from serial.tools import list_ports
from serial.tools.list_ports_common import ListPortInfo

from drivers.errors import PortError, PortNotChosen

FTDI_VID = 0x0403
U2D2_PID = 0x6014  # FT232H
BY_ID_DIR = Path("/dev/serial/by-id")
PROC = Path("/proc")
GRABBERS = {
    "brltty": "brltty (a braille display driver) claims USB-serial adapters: remove it "
    "(`sudo apt remove brltty`) or mask it (`sudo systemctl mask brltty-udev.service`), then replug",
    "ModemManager": "ModemManager probes new serial devices for a modem: stop it (`sudo systemctl stop "
    'ModemManager`) or exclude the U2D2 with the udev rule ENV{ID_MM_DEVICE_IGNORE}="1"',
}


@dataclass(frozen=True, slots=True)
class PortInfo:
    """One serial port as `tbg-hil ports` shows it; `tags` holds "U2D2" and/or "FTDI"."""

    device: str
    description: str
    vid: int | None
    pid: int | None
    serial_number: str | None
    by_id: str | None
    tags: tuple[str, ...]

    @property
    def is_u2d2(self) -> bool:
        return "U2D2" in self.tags

    @property
    def stable(self) -> str:
        """The path to give `--port`: the by-id link when there is one."""
        return self.by_id or self.device

    def line(self) -> str:
        vidpid = f"{self.vid:04x}:{self.pid:04x}" if self.vid is not None and self.pid is not None else "-"
        fields = [self.device, self.description or "-", vidpid, f"serial {self.serial_number or '-'}"]
        fields.append(self.by_id or "(no by-id link)")
        if self.tags:
            fields.append(" ".join(self.tags))
        return "  ".join(fields)


def by_id_links(by_id_dir: Path = BY_ID_DIR) -> dict[str, str]:
    """realpath(device) -> its /dev/serial/by-id link (Linux udev; empty elsewhere)."""
    out: dict[str, str] = {}
    try:
        entries = sorted(by_id_dir.iterdir())
    except OSError:
        return out
    for link in entries:
        try:
            out.setdefault(os.path.realpath(link), str(link))
        except (OSError, ValueError):
            continue
    return out


def classify(info: ListPortInfo, links: dict[str, str] | None = None) -> PortInfo:
    """A pyserial port description -> PortInfo, with the U2D2 recognised by its VID:PID."""
    tags: list[str] = []
    if info.vid == FTDI_VID:
        if info.pid == U2D2_PID:
            tags.append("U2D2")
        tags.append("FTDI")
    links = by_id_links() if links is None else links
    by_id = links.get(os.path.realpath(info.device)) if os.path.isabs(info.device) else None
    desc = info.description if info.description and info.description != "n/a" else (info.product or "")
    return PortInfo(info.device, desc, info.vid, info.pid, info.serial_number, by_id, tuple(tags))


def list_serial_ports(infos: Iterable[ListPortInfo] | None = None) -> list[PortInfo]:
    """Every serial port pyserial sees (or the given descriptions), U2D2s first."""
    links = by_id_links()
    raw = list(list_ports.comports()) if infos is None else list(infos)
    ports = [classify(i, links) for i in raw]
    return sorted(ports, key=lambda p: (not p.is_u2d2, "FTDI" not in p.tags, p.device))


def choose_port(ports: Sequence[PortInfo]) -> PortInfo:
    """The only U2D2; raises `PortNotChosen` (listing what there is and how to choose) otherwise."""
    u2d2 = [p for p in ports if p.is_u2d2]
    if len(u2d2) == 1:
        return u2d2[0]
    if u2d2:
        listed = ", ".join(p.stable for p in u2d2)
        raise PortNotChosen(f"{len(u2d2)} U2D2 adapters found ({listed}): choose one with --port")
    others = ", ".join(p.device for p in ports if p.vid is not None) or "no USB serial ports"
    raise PortNotChosen(
        f"no U2D2 found (USB VID:PID 0403:6014; seen: {others}): plug it in, or give --port "
        f"(`tbg-hil ports` lists the serial ports)"
    )


# ---------------------------------------------------------------- why a port does not open


def holders(port: str, proc: Path = PROC) -> list[tuple[int, str]]:
    """(pid, command name) of the processes that have `port` open (Linux /proc; empty elsewhere or when
    their fds are not readable, i.e. other users' processes without root)."""
    try:
        target = os.path.realpath(port)
        pids = [p for p in proc.iterdir() if p.name.isdigit()]
    except OSError:
        return []
    found: list[tuple[int, str]] = []
    for pdir in pids:
        try:
            fds = list((pdir / "fd").iterdir())
        except OSError:
            continue
        for fd in fds:
            try:
                if os.readlink(fd) == target:
                    name = (pdir / "comm").read_text().strip()
                    found.append((int(pdir.name), name))
                    break
            except OSError:
                continue
    return found


def running_services(names: Iterable[str], proc: Path = PROC) -> list[str]:
    """Which of `names` run as a process (by /proc/*/comm; comm is cut to 15 characters)."""
    wanted = {n[:15]: n for n in names}
    seen: set[str] = set()
    try:
        pids = [p for p in proc.iterdir() if p.name.isdigit()]
    except OSError:
        return []
    for pdir in pids:
        try:
            comm = (pdir / "comm").read_text().strip()
        except OSError:
            continue
        if comm in wanted:
            seen.add(wanted[comm])
    return sorted(seen)


def _system() -> str:
    return platform.system()


def _missing_fix(system: str) -> str:
    if system == "Windows":
        return "check Device Manager > Ports (COM & LPT) for the U2D2's COM number; `tbg-hil ports` lists all"
    if system == "Darwin":
        return "the U2D2 appears as /dev/cu.usbserial-<serial>; `tbg-hil ports` lists the serial ports"
    fix = "check that the U2D2 is plugged in; `tbg-hil ports` lists ports; use its /dev/serial/by-id/ path"
    if "brltty" in running_services(["brltty"]) or shutil.which("brltty"):
        fix += "; " + GRABBERS["brltty"]
    return fix


def _busy_fix(port: str, system: str) -> str:
    if system == "Windows":
        return "close the program that holds it (DYNAMIXEL Wizard, Arduino IDE, another tbg-hil), then retry"
    held = holders(port) if system == "Linux" else []
    for _pid, name in held:
        for grabber, fix in GRABBERS.items():
            if name.startswith(grabber[:15]):
                return fix
    if held:
        who = ", ".join(f"{name} (pid {pid})" for pid, name in held)
        return f"{who} has it open: close it"
    fix = "another program (DYNAMIXEL Wizard, another tbg-hil, a serial monitor) has it open: close it"
    if system == "Linux":
        for grabber in running_services(GRABBERS):
            fix += "; if none is running: " + GRABBERS[grabber]
    return fix


def port_error(port: str, exc: BaseException, system: str | None = None) -> PortError:
    """The typed error, with its fix, for an exception raised while opening `port`."""
    system = system or _system()
    err = getattr(exc, "errno", None)
    text = str(exc)
    if system == "Windows" and ("Access is denied" in text or "PermissionError" in text):
        return PortError(port, "Access is denied (another program holds it)", _busy_fix(port, system))
    if (
        err == errno.ENOENT
        or "No such file" in text
        or "cannot find the file" in text
        or ("could not open port" in text and "2]" in text)
    ):
        return PortError(port, "does not exist", _missing_fix(system))
    if err == errno.EACCES or "Permission denied" in text:
        if system == "Linux":
            fix = "add yourself to the dialout group (`sudo usermod -aG dialout $USER`, then log in again)"
        else:
            fix = "check that your user may open serial devices"
        return PortError(port, "permission denied", fix)
    if err in (errno.EBUSY, errno.EAGAIN, errno.EWOULDBLOCK) or "exclusively lock" in text or "busy" in text:
        return PortError(port, "is busy", _busy_fix(port, system))
    return PortError(port, f"cannot be opened ({text})", "check the device path and the adapter")


# The longest a read with nothing to take waits for the first byte [s]: the SDK's rxPacket calls readPort
# in a loop until its packet timeout, and a read that returns at once makes that loop a busy spin.
READ_WAIT_S = 0.002


class SerialPortHandler(sdk.PortHandler):  # type: ignore[misc]
    """PortHandler that opens any baud rate and takes the port exclusively (a second opener fails), and
    whose reads wait for bytes instead of spinning (`readPort`)."""

    def readPort(self, length: int) -> bytes:
        """Up to `length` bytes; with none waiting, first a wait of at most READ_WAIT_S (and never past the
        packet's timeout) for some to arrive. The SDK polls this until a reply is whole or timed out: on a
        non-blocking port that poll took a whole core for every reply, a core that a real-time run on a 2-core
        host shares with `tbg-hil emulate` (the OMX run held 97 Hz of 200 there, with stalls of up to 66
        ms). The wait ends as soon as a byte arrives (select), so a reply is taken no later than by the
        spin."""
        data = self.ser.read(length)
        if data or length <= 0:
            return data
        wait = min(READ_WAIT_S, (self.packet_timeout - self.getTimeSinceStart()) / 1000.0)
        if wait > 0.0:
            try:
                select.select([self.ser.fileno()], [], [], wait)
            except (OSError, ValueError, AttributeError):  # no descriptor (another platform's port): spin
                return data
            data = self.ser.read(length)
        return data

    def setBaudRate(self, baudrate: int) -> bool:
        if baudrate <= 0:
            return False
        self.baudrate = baudrate
        return bool(self.setupPort(baudrate))

    def setupPort(self, cflag_baud: int) -> bool:
        if self.is_open:
            self.ser.baudrate = self.baudrate  # reconfigure in place; keeps the exclusive lock
        else:
            self.ser = serial.Serial(
                port=self.port_name,
                baudrate=self.baudrate,
                bytesize=serial.EIGHTBITS,
                timeout=0,
                exclusive=True,
            )
            self.is_open = True
            # ASYNC_LOW_LATENCY sets the FTDI latency to 1 ms on most kernels; a pty refuses it, harmlessly.
            with contextlib.suppress(OSError, ValueError, AttributeError, NotImplementedError):
                self.ser.set_low_latency_mode(True)
        self.ser.reset_input_buffer()
        self.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
        return True
