"""TorqueServo: the `JointGroup` seam (drivers/state.py) for one or N MX-28T on one bus.

Torque is commanded through PWM mode (Operating Mode 16) and the motor model (drivers/motor_model.py).

Per cycle, exactly one round trip plus one un-acknowledged write:
- read: one READ (one servo) or one SYNC READ (N servos). Most cycles read Realtime Tick .. Present
  Position (120..135, 16 bytes: status packet 27 B per servo; the tick tells a late reply from a fresh
  one, drivers/freshness.py). Every `slow_period_s` (100 ms), and whenever the host has been silent long
  enough to risk a watchdog trip, the same single read is widened to 98..146 (49 bytes: status 60 B)
  which adds Bus Watchdog (98), Goal PWM (100), Present Input Voltage (144) and Present Temperature
  (146). Why not always read 120..146 (27 bytes)? At 1 Mbps that costs 11 B = 110 us per servo on every
  cycle; the widened read costs 37 B once per 100 cycles (0.37 B per cycle on average) and sees the
  watchdog register too. Voltage and temperature change over seconds.
- write: Goal PWM (100) with Status Return Level 1 (WRITE, no reply) for one servo, SYNC WRITE for N.

Configuration (torque control, 2.0 firmware), each step read back: torque off -> Bus Watchdog 0 (clears a
previous trip, which would make Goal PWM read-only) -> Return Delay Time 0 -> Operating Mode 16 -> PWM Limit
-> Status Return Level 1 -> Goal PWM 0 (switching mode sets Goal PWM to PWM Limit) -> Bus Watchdog.
Torque goes on only in `enable()`, after Goal PWM 0. EEPROM values already right are not rewritten.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import struct
import time
from collections.abc import Sequence

import numpy as np

from drivers.angle_frame import require_factory_frame
from drivers.control_table import (
    MX28_P1,
    MX28_P2,
    PWM_FULL_SCALE,
    RAD_PER_TICK,
    RAD_S_PER_P1_SPEED,
    RAD_S_PER_P2_VEL,
    ControlTable,
    Register,
    table_for_model,
)
from drivers.dynamixel import Bus
from drivers.errors import (
    CommError,
    CommTimeout,
    ConfigMismatch,
    CorruptReply,
    DriverError,
    FirmwareUnsupported,
    HardwareError,
    ProtocolTypeOne,
    ServoNotFound,
    ServoReset,
    WatchdogTripped,
)
from drivers.freshness import TickCheck, stale_watchdog
from drivers.safe_stop import stop_servo
from drivers.scan import require_here
from drivers.settings import DriverSettings, ServoSettings, watchdog_register
from drivers.state import (
    Clock,
    JointCommand,
    JointStates,
    MonotonicClock,
    ServoState,
    StopReport,
    TorqueCommand,
)

NARROW_START, NARROW_LEN = 120, 16  # Realtime Tick .. Present Position
WIDE_START, WIDE_LEN = 98, 49  # Bus Watchdog .. Present Temperature
P1_START, P1_LEN = 36, 8  # Present Position .. Present Temperature (Protocol 1.0)
GOAL_PWM = 100

_NARROW = struct.Struct("<H2xhhii")  # tick, (Moving, Moving Status), PWM, load, velocity, position
_SUPPLY = struct.Struct("<HB")  # Present Input Voltage (144), Present Temperature (146)
_P1 = struct.Struct("<HHHBB")


class _Slot:
    """Per-servo mutable driver state (not crossing module boundaries)."""

    __slots__ = (
        "duty_limit",
        "id",
        "motor",
        "narrow_pkt",
        "p1_pkt",
        "pwm_limit_raw",
        "state",
        "temperature",
        "ticks",
        "voltage",
        "wide_pkt",
    )

    def __init__(self, settings: ServoSettings, bus: Bus) -> None:
        self.id = settings.id
        self.motor = settings.motor
        self.pwm_limit_raw = round(settings.pwm_limit * PWM_FULL_SCALE)
        self.duty_limit = self.pwm_limit_raw / PWM_FULL_SCALE
        self.voltage = self.temperature = math.nan  # not measured yet
        self.state: ServoState | None = None
        self.ticks = TickCheck()  # Realtime Tick: tells a late reply from this cycle's
        if bus.protocol == 2:
            self.narrow_pkt = bus.read_packet(self.id, NARROW_START, NARROW_LEN)
            self.wide_pkt = bus.read_packet(self.id, WIDE_START, WIDE_LEN)
        else:  # the packets of the other protocol stay unset: never read
            self.p1_pkt = bus.read_packet(self.id, P1_START, P1_LEN)


class TorqueServo:
    """MX-28T servos on one `Bus`, torque-controlled through PWM. See the module docstring.

    `read()` -> JointStates and `write(tau)` -> JointCommand are the JointGroup seam; `read_all()` and
    `command_torques(taus)` are the same transactions with per-servo results.
    """

    def __init__(
        self,
        bus: Bus,
        servos: Sequence[ServoSettings | int],
        clock: Clock | None = None,
        settings: DriverSettings | None = None,
    ) -> None:
        if not servos:
            raise ValueError("TorqueServo needs at least one servo")
        items = [s if isinstance(s, ServoSettings) else ServoSettings(id=int(s)) for s in servos]
        ids = [s.id for s in items]
        if len(set(ids)) != len(ids):
            raise ValueError(f"servo IDs must be distinct, got {ids}")
        self.bus = bus
        self.clock: Clock = clock if clock is not None else MonotonicClock()
        self.settings = settings or DriverSettings()
        self._slots = [_Slot(s, bus) for s in items]
        self.ids: tuple[int, ...] = tuple(ids)
        self._sync = len(items) > 1
        self._table: ControlTable = MX28_P2 if bus.protocol == 2 else MX28_P1
        self._configured = False
        self._enabled = False
        self._failures = 0
        self._next_wide = float("-inf")
        self._last_tx_t = float("-inf")
        wd = self.settings.watchdog_s
        # Widen the read once the host has been quiet for half the watchdog period: a trip is then
        # possible and the next read must look at the Bus Watchdog register.
        self._gap_check = 0.5 * wd if wd > 0 else float("inf")
        self._watchdog_raw = watchdog_register(wd)
        self.stop_log: list[str] = []
        self._answered: set[int] = set()  # IDs that answered a ping on this bus (identify)

    # ---------------------------------------------------------------- lifecycle

    @property
    def enabled(self) -> bool:
        return self._enabled

    @property
    def consecutive_failures(self) -> int:
        return self._failures

    def _drain(self) -> None:
        """Wait out the reply a servo at Status Return Level 2 sends to an un-acked write. Every caller
        sends next, and dynamixel_sdk's txPacket clears the input buffer before it sends: that discards it."""
        time.sleep(self.bus.reply_timeout_ms(12) / 1000.0)

    def _read_back(self, sid: int, reg: Register, expect: int | None = None) -> int:
        """`reg`, tried 3 times; a failed read or a value other than `expect` is read again (a late reply
        may have stood in); the third read's value or error is the answer."""
        for _ in range(2):
            try:
                got = self.bus.read_register(sid, reg)
            except (CorruptReply, CommTimeout):  # e.g. a late acknowledgement in the way
                self._drain()
                continue
            if expect is None or got == expect:
                return got
            self._drain()
        return self.bus.read_register(sid, reg)

    def _set(self, sid: int, name: str, value: int, *, skip_if_equal: bool = False) -> None:
        """Write `name` := value without waiting for an acknowledgement, then verify by reading back."""
        reg = self._table[name]
        if skip_if_equal and self._read_back(sid, reg) == value:
            return
        self.bus.write_register(sid, reg, value, ack=False)
        self._drain()
        got = self._read_back(sid, reg, value)
        if got != value:
            raise ConfigMismatch(sid, name, value, got)

    def identify(self) -> None:
        """Ping every servo and check its model (30, and 29 on a Protocol 1.0 bus; others refused)."""
        for s in self._slots:
            for _ in range(2):  # a lost reply is not "not found": 2 tries, then a third whose error stands
                try:
                    model = self.bus.require(s.id)
                    break
                except (ServoNotFound, CorruptReply):
                    pass
            else:
                model = require_here(self.bus, s.id)  # "not found" says where it answers
            self._answered.add(s.id)
            table_for_model(model, s.id)
            if self.bus.protocol == 1 and model != MX28_P1.model_number:
                # the 2.0 firmware answers Protocol 1.0 once Protocol Type (13) is 1, but keeps its own
                # control table: the 1.0 addresses read here (36.. Present Position) would be PWM Limit ..
                raise ProtocolTypeOne(s.id, model, on_2_0_bus=False)

    def configure(self) -> None:
        """Prepare every servo for torque control (module docstring), each write verified by reading back."""
        self.identify()
        if self.bus.protocol == 1:  # a Protocol 1.0 bus: the 1.0 firmware (model 29) has no PWM mode
            raise FirmwareUnsupported(self._slots[0].id)  # identify(): model 29
        for s in self._slots:
            sid = s.id
            try:
                self.bus.read_register(sid, "status_return_level")
            except CommTimeout:  # Status Return Level 0: reads are not answered; restore the default
                self.bus.write_register(sid, "status_return_level", 2, ack=False)
                self._drain()
            self._set(sid, "torque_enable", 0)
            require_factory_frame(self.bus, sid)  # Homing Offset 0, normal direction (drivers/angle_frame.py)
            hw = self._read_back(sid, self._table["hardware_error_status"])
            if hw:
                raise HardwareError(sid, hw)
            self._set(sid, "bus_watchdog", 0)
            self._set(sid, "return_delay_time", 0, skip_if_equal=True)
            self._set(sid, "operating_mode", 16, skip_if_equal=True)
            self._set(sid, "pwm_limit", s.pwm_limit_raw, skip_if_equal=True)
            self._set(sid, "status_return_level", 1)
            self._set(sid, "goal_pwm", 0)
            self._set(sid, "bus_watchdog", self._watchdog_raw)
            # for a command before the first read; temperature waits for that read (always widened)
            s.voltage = self.bus.read_register(sid, "present_input_voltage") * 0.1
        self._configured = True

    def enable(self) -> None:
        """Bus Watchdog armed (again: a safe stop clears it), Goal PWM 0, then torque on; read back."""
        if not self._configured:
            raise DriverError("TorqueServo.enable() before configure(): call configure() first")
        for s in self._slots:
            if self._read_back(s.id, self._table["bus_watchdog"]) != self._watchdog_raw:
                self._set(s.id, "bus_watchdog", 0)  # 0 first: that also clears a trip (e-manual)
                self._set(s.id, "bus_watchdog", self._watchdog_raw)
            self._set(s.id, "goal_pwm", 0)
            self.bus.write_register(s.id, "torque_enable", 1, ack=False)
            self._drain()
            if self._read_back(s.id, self._table["torque_enable"], 1) != 1:
                hw = self._read_back(s.id, self._table["hardware_error_status"])
                if hw:
                    raise HardwareError(s.id, hw)
                raise ConfigMismatch(s.id, "torque_enable", 1, 0)
        self._enabled = True
        self._last_tx_t = self.clock.now()
        self._next_wide = float("-inf")

    def disable(self) -> None:
        """Goal PWM 0, torque off; verified by reading back Torque Enable."""
        for s in self._slots:
            if self._table is MX28_P2:
                self.bus.write_register(s.id, "goal_pwm", 0, ack=False)
            self.bus.write_register(s.id, "torque_enable", 0, ack=False)
            self._drain()
            got = self._read_back(s.id, self._table["torque_enable"], 0)
            if got != 0:
                raise ConfigMismatch(s.id, "torque_enable", 0, got)
        self._enabled = False

    def safe_stop(self) -> StopReport:
        """Never raises. Per servo: Goal PWM 0 and Torque Enable 0, then Torque Enable read back, tried for
        up to `stop_confirm_s` on the clock (drivers/safe_stop.py); a servo that never answered a ping on
        this bus (not found, other baud rate or protocol) was never armed and is skipped; only once torque
        off is confirmed is the Bus Watchdog cleared (so that a servo whose stop could not be confirmed
        keeps its watchdog, which stops it if the host is gone).
        After a watchdog trip the servo ignores Goal writes until Bus Watchdog is written 0, so Goal PWM is
        written 0 again after that, for the next torque-on. The SDK's busy flag is cleared before each
        transaction: a stop may come in the middle of one. Failures go to the report and `stop_log`."""
        self._enabled = False
        failures: list[str] = []
        confirmed = True
        for s in self._slots:
            if s.id not in self._answered and s.state is None:  # never reached: never armed by this bus
                self.stop_log.append(f"servo ID {s.id}: never answered on this bus: nothing to stop")
                continue
            # every servo is stopped, even after one that could not be confirmed
            armed, budget = self._watchdog_raw > 0, self.settings.stop_confirm_s
            ok = stop_servo(self.bus, self._table, s.id, armed, failures, self.clock, budget)
            confirmed = confirmed and ok
        with contextlib.suppress(Exception):
            self.bus.port.is_using = False
        self.stop_log.extend(failures)
        return StopReport(confirmed, tuple(failures))

    def close(self) -> None:
        """Safe stop if armed, then release the port."""
        if self._enabled:
            self.safe_stop()
        self.bus.close()

    @property
    def supply_voltages(self) -> tuple[float, ...]:
        """The last measured Present Input Voltage of each servo [V] (read at configure, then every
        widened read)."""
        return tuple(s.voltage for s in self._slots)

    # ---------------------------------------------------------------- the cycle

    def _failed(self, exc: CommTimeout | CorruptReply) -> tuple[ServoState, ...]:
        self._failures += 1
        last = [s.state for s in self._slots]
        if self._failures > self.settings.failure_tolerance or any(st is None for st in last):
            self.safe_stop()
            n = self._failures
            raise type(exc)(
                exc.servo_id,
                "READ state",
                f"{n} consecutive failed cycle{'s' if n != 1 else ''}, tolerance "
                f"{self.settings.failure_tolerance}; torque stopped",
            ) from exc
        return tuple(dataclasses.replace(st, stale=True) for st in last if st is not None)

    def _fatal(self, exc: DriverError) -> None:
        self.safe_stop()
        raise exc

    def _alert(self, sid: int) -> None:
        try:
            bits = self.bus.hardware_error_status(sid)
        except CommError:
            bits = 0
        self._fatal(HardwareError(sid, bits))

    def read(self) -> JointStates:
        """Every joint's state from one transaction (READ for one servo, SYNC READ for several)."""
        return JointStates.stack(self.read_all())

    def read_all(self) -> tuple[ServoState, ...]:
        """Every servo's state from one round trip (READ for one servo, SYNC READ for several)."""
        t = self.clock.now()
        bus = self.bus
        if bus.protocol == 1:
            return self._read_p1(t)
        wide = t >= self._next_wide or (t - self._last_tx_t) > self._gap_check
        gap = t - self._last_tx_t
        self._last_tx_t = t
        start, length = (WIDE_START, WIDE_LEN) if wide else (NARROW_START, NARROW_LEN)
        replies = []
        try:
            if self._sync:
                bus.sync_read_send(start, length, self.ids)
                for s in self._slots:
                    replies.append(bus.sync_read_receive(s.id, length))
            else:
                s = self._slots[0]
                replies.append(
                    bus.transact_read(s.wide_pkt if wide else s.narrow_pkt, s.id, length, "READ state")
                )
        except (CommTimeout, CorruptReply) as exc:
            return self._failed(exc)
        out = []
        for s, reply in zip(self._slots, replies, strict=True):
            err = reply.error
            if err:
                if err & 0x80:
                    self._alert(s.id)
                return self._failed(CorruptReply(s.id, "READ state", f"instruction error {err & 0x7F}"))
            data = reply.data
            if wide:  # a trip or reset first (a reset restarts the tick), confirmed by a fresh read
                watchdog = struct.unpack_from("<b", data)[0]  # Bus Watchdog (98), signed
                if self._enabled and (watchdog == -1 or (watchdog == 0 and self._watchdog_raw > 0)):
                    stale = stale_watchdog(bus, self._table, s.id, watchdog)
                    if stale is not None:
                        return self._failed(stale)
                    if watchdog == -1:
                        self._fatal(WatchdogTripped(s.id, gap, self.settings.watchdog_s))
                    self._fatal(ServoReset(s.id))  # RAM back to defaults
            tick, pwm, load, vel, pos = _NARROW.unpack_from(data, NARROW_START - start)
            if not s.ticks.fresh(tick):  # a late reply to an earlier read; look wide next: a reset?
                self._next_wide = float("-inf")
                return self._failed(CorruptReply(s.id, "READ state", f"late reply (Realtime Tick {tick})"))
            if wide:
                volts, temp = _SUPPLY.unpack_from(data, 144 - WIDE_START)
                s.voltage, s.temperature = volts * 0.1, float(temp)
            st = ServoState(
                t,
                pos * RAD_PER_TICK,
                vel * RAD_S_PER_P2_VEL,
                pwm / PWM_FULL_SCALE,
                load * 1e-3,
                s.voltage,
                s.temperature,
            )
            s.state = st
            out.append(st)
        if wide:
            self._next_wide = t + self.settings.slow_period_s
        self._failures = 0
        return tuple(out)

    def _read_p1(self, t: float) -> tuple[ServoState, ...]:
        """Protocol 1.0 (1.0 firmware): one READ per servo (no SYNC READ in 1.0); reads only, no torque."""
        out = []
        speed_reg, load_reg = MX28_P1["present_speed"], MX28_P1["present_load"]
        for s in self._slots:
            try:
                reply = self.bus.transact_read(s.p1_pkt, s.id, P1_LEN, "READ state")
            except (CommTimeout, CorruptReply) as exc:
                return self._failed(exc)
            if reply.error & 0x25:
                self._fatal(HardwareError(s.id, reply.error, protocol=1))
            pos, speed, load, volt, temp = _P1.unpack(reply.data)
            s.voltage, s.temperature = volt * 0.1, float(temp)
            st = ServoState(
                t,
                pos * RAD_PER_TICK,
                speed_reg.decode(speed) * RAD_S_PER_P1_SPEED,
                0.0,
                load_reg.decode(load) * 1e-3,
                s.voltage,
                s.temperature,
                hardware_error=reply.error,
            )
            s.state = st
            out.append(st)
        self._failures = 0
        return tuple(out)

    def _command(self, s: _Slot, tau: float) -> TorqueCommand:
        st = s.state
        omega = st.dtheta if st is not None else 0.0
        duty = s.motor.duty_for_torque(tau, omega, s.voltage)
        lim = s.duty_limit
        saturated = duty > lim or duty < -lim
        if duty > lim:
            duty = lim
        elif duty < -lim:
            duty = -lim
        goal = round(duty * PWM_FULL_SCALE)
        return TorqueCommand(tau, goal / PWM_FULL_SCALE, goal, saturated)

    def write(self, tau: np.ndarray | Sequence[float]) -> JointCommand:
        """Joint torques [N m], shape (m,) in `ids` order -> Goal PWM via the motor model, clamped to the
        PWM limit; one un-acknowledged WRITE (one servo) or SYNC WRITE (several)."""
        return JointCommand.stack(self.command_torques(tau))

    def command_torques(self, taus: Sequence[float]) -> tuple[TorqueCommand, ...]:
        """One torque per servo (in `ids` order) -> one un-acknowledged write (WRITE or SYNC WRITE)."""
        if not self._configured:
            # not configurable at all on a Protocol 1.0 bus (configure() says why): say so here too;
            # model 29, the only one identify() takes there
            if self.bus.protocol == 1:
                raise FirmwareUnsupported(self.ids[0])
            raise DriverError("command_torque() before configure(): call configure() and enable() first")
        if len(taus) != len(self._slots):
            raise ValueError(f"expected {len(self._slots)} torques (servos {self.ids}), got {len(taus)}")
        cmds = tuple(self._command(s, float(tau)) for s, tau in zip(self._slots, taus, strict=True))
        self._send_goal_pwm(cmds)
        return cmds

    def _send_goal_pwm(self, cmds: Sequence[TorqueCommand]) -> None:
        """Every servo's Goal PWM (in `ids` order) in one un-acknowledged WRITE (one servo) or SYNC WRITE;
        2 bytes, little-endian, two's complement."""
        self._last_tx_t = self.clock.now()
        data = [[c.goal_pwm & 0xFF, (c.goal_pwm >> 8) & 0xFF] for c in cmds]
        if self._sync:
            self.bus.sync_write(GOAL_PWM, 2, list(zip(self.ids, data, strict=True)))
        else:
            self.bus.write(self.ids[0], GOAL_PWM, data[0], ack=False)

    def write_duty(self, duty: np.ndarray | Sequence[float]) -> JointCommand:
        """Raw PWM duties [-1, 1], shape (m,) in `ids` order, clamped to the PWM limit, without the motor
        model (system identification drives the bridge directly); one un-acknowledged WRITE or SYNC WRITE
        of Goal PWM (100), as `write`. The commands' `tau` is NaN: no torque was requested."""
        if not self._enabled:
            raise DriverError("write_duty() before enable(): call configure() and enable() first")
        if len(duty) != len(self._slots):
            raise ValueError(f"expected {len(self._slots)} duties (servos {self.ids}), got {len(duty)}")
        cmds = []
        for s, d in zip(self._slots, duty, strict=True):
            d, lim = float(d), s.duty_limit
            if not math.isfinite(d):
                raise ValueError(f"servo ID {s.id}: duty {d} is not finite")
            goal = round(max(-lim, min(lim, d)) * PWM_FULL_SCALE)
            cmds.append(TorqueCommand(math.nan, goal / PWM_FULL_SCALE, goal, abs(d) > lim))
        self._send_goal_pwm(cmds)
        return JointCommand.stack(tuple(cmds))


__all__ = ["DriverSettings", "ServoSettings", "TorqueServo"]
