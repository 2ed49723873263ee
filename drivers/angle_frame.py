"""The servo's angle frame: Homing Offset (20) and Drive Mode (10) bit 0, Reverse Mode (MX-28(2.0)
e-manual: Present Position = direction x encoder + Homing Offset; Reverse Mode turns every goal and present
value around).

Another program (a robot arm's calibration, DYNAMIXEL Wizard) may leave them set; the driver's angles,
speeds and the sign of its PWM assume the factory frame (offset 0, normal direction), and a run in another
frame misses its target with no hint why (issue 25 item 8; the sign trap of offset against reverse mode:
dynamixel_hardware_interface PR #97, lerobot #1489/#1534/#1252). So the driver refuses a servo in another
frame before torque on, and `tbg-hil setup` writes the factory frame back. Drive Mode bit 2 (time-based
profile) only shapes position-mode profiles and is left alone."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from drivers.errors import BenchError

REVERSE_BIT = 0x01  # Drive Mode bit 0


@dataclass(frozen=True, slots=True)
class AngleFrame:
    """homing_offset: the Homing Offset register [device ticks]; drive_mode: the Drive Mode register."""

    homing_offset: int
    drive_mode: int
    rad_per_tick: float

    @property
    def reverse(self) -> bool:
        return bool(self.drive_mode & REVERSE_BIT)

    @property
    def is_factory(self) -> bool:
        return self.homing_offset == 0 and not self.reverse

    def offset_text(self) -> str:
        deg = math.degrees(self.homing_offset * self.rad_per_tick)
        return f"{self.homing_offset} ticks ({deg:.1f} deg)"


class AngleFrameNotDefault(BenchError):
    """Homing Offset or Reverse Mode set (module docstring): refused before torque on."""

    def __init__(self, servo_id: int, frame: AngleFrame, port: str) -> None:
        self.servo_id = servo_id
        self.frame = frame
        what = []
        if frame.homing_offset:
            what.append(f"Homing Offset is {frame.offset_text()}, not 0: every angle read is off by it")
        if frame.reverse:
            what.append("Drive Mode is Reverse: angles, speeds and torques are turned around")
        super().__init__(
            f"servo ID {servo_id}: {'; '.join(what)} (left by another program?); the controller assumes the "
            f"factory frame: run `tbg-hil setup --port {port} --id {servo_id}` (writes Homing Offset 0 and "
            "the normal direction, with torque off), then run again"
        )


def read_frame(bus: Any, servo_id: int, table: Any = None) -> AngleFrame:
    """Homing Offset and Drive Mode of `servo_id` (its Protocol 2.0 control table `table`, the bus's by
    default), read once each."""
    table = table if table is not None else bus.table
    reg = table["homing_offset"]
    return AngleFrame(
        bus.read_register(servo_id, reg),
        bus.read_register(servo_id, table["drive_mode"]),
        reg.scale,
    )


def require_factory_frame(bus: Any, servo_id: int, table: Any = None) -> None:
    """Raise `AngleFrameNotDefault` unless Homing Offset is 0 and Reverse Mode off."""
    frame = read_frame(bus, servo_id, table)
    if not frame.is_factory:
        raise AngleFrameNotDefault(servo_id, frame, bus.name)
