"""The present-value registers an emulated MX-28 refreshes from its physics on every packet.

e-manual MX-28(2.0) "Moving(122)" (1 while the profile runs or Present Velocity exceeds Moving Threshold),
"Moving Status(123)" (bit 0 in position, bit 1 profile ongoing, bits 4-5 profile type), "Velocity
Trajectory(136)", "Position Trajectory(140)"; MX-28 1.0 "Present Speed (38)" (0.114 rpm units, bit 10 = CW),
"Present Load (40)", "Moving (46)".
"""

from __future__ import annotations

import math
import struct
from typing import TYPE_CHECKING

from sim_backend.physics import PhysicsState, velocity_units
from sim_backend.profile import PROFILE_VELOCITY_UNIT

if TYPE_CHECKING:
    from sim_backend.servo import EmulatedServo

RPM_P1 = 0.114  # Protocol 1.0 speed unit [rpm]
_P2_PRESENT_A = struct.Struct("<HBBhhii")
_P2_PRESENT_B = struct.Struct("<ii")
_P2_PRESENT_C = struct.Struct("<HB")


def _i32(v: int) -> int:
    return max(-(2**31), min(2**31 - 1, v))


def refresh_present(sv: EmulatedServo, s: PhysicsState) -> None:
    """Present-value registers from the physics state `s` and the firmware's output and profile."""
    c = sv.cache
    tick = round((s.t - sv.boot_time) * 1000.0) % 32768
    duty_fw = c.sign * sv.duty_applied
    v = max(s.voltage, 1e-3)
    load = duty_fw - (0.0 if sv.bridge_open else sv.k_e_nominal * c.sign * s.omega / v)
    vel = c.sign * velocity_units(s.omega)
    pos = sv.position_fw(s.theta)
    prof = sv.loop.profile
    if sv.protocol == 1:
        _refresh_p1(sv, s, pos, load, tick, prof.active)
        return
    moving = abs(vel) > c.moving_threshold or (prof.active and c.torque)
    status = 0
    if c.mode in (3, 4):
        status = prof.kind | (0x02 if prof.active else 0)
        if not prof.active and abs(c.goal_pos - pos) <= sv.fw.in_position_ticks:
            status |= 0x01
    pwm = max(-885, min(885, round(885.0 * duty_fw)))
    load_units = sv.register_126(s, load)  # Present Load, or Present Current on current models
    # 120..146 (Realtime Tick .. Present Temperature) in three packs: this runs per packet
    _P2_PRESENT_A.pack_into(sv.mem, 120, tick, int(moving), status, pwm, load_units, _i32(vel), _i32(pos))
    traj_v = round(prof.vel / PROFILE_VELOCITY_UNIT) if c.torque else 0
    traj_p = round(prof.pos) if c.mode in (3, 4) and c.torque else 0
    _P2_PRESENT_B.pack_into(sv.mem, 136, _i32(traj_v), _i32(traj_p))
    _P2_PRESENT_C.pack_into(
        sv.mem,
        144,
        max(0, min(65535, round(s.voltage * 10.0))),
        max(0, min(255, round(s.temperature))),
    )


def _refresh_p1(sv: EmulatedServo, s: PhysicsState, pos: int, load: float, tick: int, active: bool) -> None:
    sv.memory.set("Present Position", pos % 4096 if sv.cache.mode != 4 else pos & 0xFFFF)
    speed = min(1023, round(abs(s.omega) * 60.0 / (2.0 * math.pi) / RPM_P1))
    sv.memory.set("Present Speed", speed | (1024 if s.omega < 0 else 0))
    load1 = min(1023, abs(round(1023.0 * load)))
    sv.memory.set("Present Load", load1 | (1024 if load < 0 else 0))
    sv.memory.set("Present Voltage", max(0, min(255, round(s.voltage * 10.0))))
    sv.memory.set("Present Temperature", max(0, min(255, round(s.temperature))))
    sv.memory.set("Realtime Tick", tick)
    sv.memory.set("Moving", int(speed > 2 or (active and sv.cache.torque)))
