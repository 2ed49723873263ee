"""The USB-serial adapter's latency timer (Linux, FTDI-based adapters such as the U2D2).

An FTDI chip holds a partial packet for `latency_timer` ms (default 16) before sending it over USB, so
every status packet arrives up to 16 ms late: a 1 kHz loop needs 1 ms. The kernel exposes it at
/sys/bus/usb-serial/devices/<ttyUSBn>/latency_timer (writable by root only, unless a udev rule sets it).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

SYSFS_ROOT = Path("/sys/bus/usb-serial/devices")
UDEV_RULE = 'ACTION=="add", SUBSYSTEM=="usb-serial", DRIVER=="ftdi_sio", ATTR{latency_timer}="1"'
UDEV_RULE_FILE = "/etc/udev/rules.d/99-dynamixel-latency.rules"


@dataclass(frozen=True, slots=True)
class LatencyReport:
    """What we found and did. `value_ms` is None when the port has no latency timer (a pty, a
    non-FTDI adapter, not Linux): then there is nothing to tune and `ok` is True."""

    port: str
    path: str | None
    value_ms: int | None
    ok: bool
    changed: bool
    advice: str


def latency_timer_path(port: str, sysfs_root: Path = SYSFS_ROOT) -> Path | None:
    """The sysfs latency_timer file of `port` (symlinks such as /dev/serial/by-id/... resolved)."""
    try:
        device = os.path.basename(os.path.realpath(port))
    except (OSError, ValueError):
        return None
    path = sysfs_root / device / "latency_timer"
    return path if path.exists() else None


def read_latency_timer(port: str, sysfs_root: Path = SYSFS_ROOT) -> int | None:
    path = latency_timer_path(port, sysfs_root)
    if path is None:
        return None
    try:
        return int(path.read_text().strip())
    except (OSError, ValueError):
        return None


def how_to_fix(path: Path | str, target_ms: int = 1) -> str:
    return (
        f"set it now with `echo {target_ms} | sudo tee {path}`, or permanently with the udev rule "
        f"'{UDEV_RULE}' in {UDEV_RULE_FILE} (then `sudo udevadm control --reload` and replug)"
    )


def ensure_low_latency(port: str, target_ms: int = 1, sysfs_root: Path = SYSFS_ROOT) -> LatencyReport:
    """Read the latency timer; lower it to `target_ms` when permitted, else say exactly how."""
    path = latency_timer_path(port, sysfs_root)
    if path is None:
        return LatencyReport(
            port, None, None, True, False, "no USB latency timer for this port (nothing to tune)"
        )
    value = read_latency_timer(port, sysfs_root)
    if value is not None and value <= target_ms:
        return LatencyReport(port, str(path), value, True, False, f"latency timer {value} ms")
    try:
        path.write_text(f"{target_ms}\n")
        new = read_latency_timer(port, sysfs_root)
    except OSError:
        new = value
    if new is not None and new <= target_ms:
        return LatencyReport(port, str(path), new, True, True, f"latency timer lowered {value} -> {new} ms")
    return LatencyReport(
        port,
        str(path),
        value,
        False,
        False,
        f"latency timer is {value} ms (each reply waits up to that long; 1 kHz needs {target_ms} ms): "
        + how_to_fix(path, target_ms),
    )
