"""The MX-28 firmware's control loops: PWM, velocity PI and position PID behind the motion profile.

Gains and their scaling (e-manual MX-28(2.0) "Velocity PI Gain(76, 78)", "Position PID Gain(80, 82, 84)";
MX-28 1.0 "PID Gains (26, 27, 28)", facts file `dynamixel-mx28.md`): velocity K = gain/128 on the error in
0.229 rpm units and gain/65536 per ms for the integral; position gain/128, gain/65536 per ms, gain/16 per
ms on the error in ticks (1.0: P/8 * 0.85, I/2048, D/250). The output (PWM, 885 = full duty) is limited by
`limit` (PWM Limit and |Goal PWM| on 2.0, Torque Limit on 1.0).

Integrators. Each loop keeps its integral term in output units (gain already applied), so an I gain of 0
adds nothing. Anti-windup is conditional integration: the integral is held only while the output is
saturated *and* the error would drive it further into that saturation; an error of the other sign unwinds
it at once. Both integrators, the derivative memory and the profile restart on every change of the
operating mode, however it is made (Operating Mode on 2.0; CW/CCW Angle Limit on 1.0, where both 0 means
wheel mode), so that no position-loop state ever drives the velocity loop.
"""

from __future__ import annotations

from dataclasses import dataclass

from sim_backend.profile import (
    GOAL_ACCELERATION_UNIT,
    MOVING_SPEED_UNIT,
    PROFILE_ACCELERATION_UNIT,
    PROFILE_VELOCITY_UNIT,
    ProfileGenerator,
    ProfileLimits,
    time_based_limits,
)

PWM_FULL = 885.0
NO_PROFILE = ProfileLimits(0.0, 0.0)


@dataclass
class FirmwareCache:
    """Firmware parameters decoded from memory after every write (the control loop runs at 10 kHz).

    Velocities in 0.229 rpm units (goal_vel), positions in ticks; profile limits in ticks/s, ticks/s^2."""

    torque: bool = False
    mode: int = 3
    sign: int = 1
    homing: int = 0
    pwm_limit: int = 885
    goal_pwm: int = 885
    goal_current: int = 0  # current models only (Goal Current(102), Current Limit(38)), current units
    current_limit: int = 0
    goal_vel: int = 0
    goal_pos: int = 0
    kvp: float = 0.0
    kvi: float = 0.0
    kpp: float = 0.0
    kpi: float = 0.0
    kpd: float = 0.0
    wd_timeout: float = 0.0
    shutdown: int = 0
    alarm_led: int = 0
    v_min: float = 0.0
    v_max: float = 1e9
    temp_limit: float = 80.0
    torque_limit: int = 1023
    moving_threshold: int = 10
    profile: ProfileLimits = NO_PROFILE
    time_based: bool = False
    span_ms: int = 0  # Time-based Profile: Profile Velocity as t3 [ms]
    accel_ms: int = 0  # Time-based Profile: Profile Acceleration as t1 [ms]


def decode_p2(g: object) -> FirmwareCache:
    """The cache of a 2.0 control table; `g(name)` reads a register."""
    get = g  # type: ignore[assignment]
    c = FirmwareCache()
    c.torque = bool(get("Torque Enable"))
    c.mode = get("Operating Mode")
    drive = get("Drive Mode")
    c.sign = -1 if drive & 1 else 1
    c.time_based = bool(drive & 4)
    c.homing = get("Homing Offset")
    c.pwm_limit = get("PWM Limit")
    c.goal_pwm = get("Goal PWM")
    c.goal_vel = get("Goal Velocity")
    c.goal_pos = get("Goal Position")
    c.kvp, c.kvi = get("Velocity P Gain") / 128.0, get("Velocity I Gain") / 65536.0
    c.kpp = get("Position P Gain") / 128.0
    c.kpi = get("Position I Gain") / 65536.0
    c.kpd = get("Position D Gain") / 16.0
    wd = get("Bus Watchdog")
    c.wd_timeout = 0.02 * wd if wd > 0 else 0.0
    c.shutdown = get("Shutdown")
    c.v_min, c.v_max = get("Min Voltage Limit") / 10.0, get("Max Voltage Limit") / 10.0
    c.temp_limit = float(get("Temperature Limit"))
    c.moving_threshold = get("Moving Threshold")
    pv, pa = get("Profile Velocity"), get("Profile Acceleration")
    c.span_ms, c.accel_ms = pv, pa
    # e-manual: Profile Velocity is bounded by Velocity Limit(44)
    pv = min(pv, get("Velocity Limit")) if pv else 0
    c.profile = ProfileLimits(pv * PROFILE_VELOCITY_UNIT, pa * PROFILE_ACCELERATION_UNIT)
    return c


def decode_p1(g: object) -> FirmwareCache:
    """The cache of a 1.0 control table: joint mode unless both angle limits are 0 (wheel) or 4095
    (multi-turn); Moving Speed is the joint-mode profile velocity and the wheel-mode goal."""
    get = g  # type: ignore[assignment]
    c = FirmwareCache()
    c.torque = bool(get("Torque Enable"))
    cw, ccw = get("CW Angle Limit"), get("CCW Angle Limit")
    wheel = cw == 0 and ccw == 0
    c.mode = 1 if wheel else (4 if cw == 4095 and ccw == 4095 else 3)
    c.homing = get("Multi Turn Offset")
    c.torque_limit = get("Torque Limit")
    speed = get("Moving Speed")
    magnitude = speed & 1023
    c.goal_vel = round(magnitude * 0.114 / 0.229) * (-1 if wheel and speed & 1024 else 1)
    c.goal_pos = get("Goal Position")
    c.kpp, c.kpi, c.kpd = get("P Gain") / 8.0 * 0.85, get("I Gain") / 2048.0, get("D Gain") / 250.0
    c.kvp, c.kvi = 100 / 128.0, 1920 / 65536.0
    c.shutdown = get("Shutdown")
    c.alarm_led = get("Alarm LED")
    c.v_min, c.v_max = get("Min Voltage Limit") / 10.0, get("Max Voltage Limit") / 10.0
    c.temp_limit = float(get("Temperature Limit"))
    c.profile = ProfileLimits(
        magnitude * MOVING_SPEED_UNIT, get("Goal Acceleration") * GOAL_ACCELERATION_UNIT
    )
    return c


def _clip(x: float, lim: float) -> float:
    return max(-lim, min(lim, x))


def _integrate(integ: float, p_part: float, increment: float, limit: float) -> tuple[float, float]:
    """(new integral, output) with conditional anti-windup (module docstring)."""
    cand = _clip(integ + increment, PWM_FULL)
    out = p_part + cand
    if abs(out) > limit and out * increment > 0.0:
        cand = integ
        out = p_part + cand
    return cand, _clip(out, limit)


class ControlLoop:
    """The loop state of one servo: integrators, derivative memory, motion profile."""

    def __init__(self) -> None:
        self.profile = ProfileGenerator()
        self.vel_i = 0.0
        self.pos_i = 0.0
        self.prev_err: float | None = None
        self.mode: int | None = None
        self._goal_seen: int | None = None
        self._lim = NO_PROFILE

    def reset(self, present_pos: float, present_vel: float = 0.0) -> None:
        """Torque on, reboot or mode change: no integral, no derivative history, profile from here."""
        self.vel_i = self.pos_i = 0.0
        self.prev_err = None
        self.profile.reset(present_pos, present_vel)
        self._goal_seen = None

    def pwm(self, c: FirmwareCache, dt: float, pos: float, vel_units: int, limit: float) -> float:
        """The output for one firmware step of `dt` s: present position `pos` [ticks], velocity in 0.229
        rpm units."""
        if c.mode != self.mode:
            self.mode = c.mode
            self.reset(pos, vel_units * PROFILE_VELOCITY_UNIT)
        if c.mode == 16:
            return _clip(float(c.goal_pwm), limit)
        if c.mode == 1:
            return self._velocity(c, dt, vel_units, limit)
        return self._position(c, dt, pos, limit)

    def _velocity(self, c: FirmwareCache, dt: float, vel_units: int, limit: float) -> float:
        goal = c.goal_vel * PROFILE_VELOCITY_UNIT
        self.profile.step_velocity(goal, dt, c.profile.a_max)
        err = self.profile.vel / PROFILE_VELOCITY_UNIT - vel_units
        self.vel_i, out = _integrate(self.vel_i, c.kvp * err, c.kvi * err * dt * 1000.0, limit)
        return out

    def _limits_for(self, c: FirmwareCache) -> ProfileLimits:
        """The limits of the present move; a time-based profile is planned once per new goal."""
        if not c.time_based:
            self._goal_seen = c.goal_pos
            return c.profile
        if c.goal_pos != self._goal_seen:
            self._goal_seen = c.goal_pos
            self._lim = time_based_limits(c.goal_pos - self.profile.pos, c.span_ms, c.accel_ms)
        return self._lim

    def _position(self, c: FirmwareCache, dt: float, pos: float, limit: float) -> float:
        new_goal = c.goal_pos != self._goal_seen
        lim = self._limits_for(c)
        if new_goal:
            self.profile.classify(c.goal_pos, lim)
        self.profile.step_position(c.goal_pos, dt, lim)
        err = self.profile.pos - pos
        deriv = 0.0
        if self.prev_err is not None and dt > 0:
            deriv = (err - self.prev_err) / (dt * 1000.0)
        self.prev_err = err
        p_part = c.kpp * err + c.kpd * deriv
        self.pos_i, out = _integrate(self.pos_i, p_part, c.kpi * err * dt * 1000.0, limit)
        return out
