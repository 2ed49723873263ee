"""TorqueServo: the `JointGroup` seam (drivers/state.py) for one or N servos of the shipped models
(drivers/models) on one bus.

Torque goes through each servo's actuation (drivers/actuation): PWM mode (Operating Mode 16) and the motor
model (drivers/motor_model.py) on the MX-28 and XL430, current mode (0) on models with current sensing.
Present Current (126, where measured) comes in the cycle's one read with position and velocity.

Per cycle, exactly one round trip plus one un-acknowledged write:
- read: one READ (one servo) or one SYNC READ (N servos). Most cycles read Realtime Tick .. Present
  Position (120..135, 16 bytes: status packet 27 B per servo; the tick tells a late reply from a fresh
  one, drivers/freshness.py). Every `slow_period_s` (100 ms), and whenever the host has been silent long
  enough to risk a watchdog trip, the same single read is widened to 64..146 (83 bytes: status 94 B):
  Torque Enable (64), Hardware Error Status (70), Bus Watchdog (98), Goal PWM (100), Present Input Voltage
  (144), Present Temperature (146). Not always 120..146 (27 bytes): at 1 Mbps that costs 11 B = 110 us per
  servo every cycle; the widened read, 67 B once per 100 cycles (0.67 B a cycle), sees the watchdog, and
  Torque Enable 0 while armed (another client switched torque off) within `slow_period_s`.
- write: the goal (Goal PWM (100) or Goal Current (102)) with Status Return Level 1 (WRITE, no reply) for
  one servo, SYNC WRITE for N (one per goal register when PWM and current servos share the bus).

Configuration (torque control, 2.0 firmware), each step read back: torque off -> Bus Watchdog 0 (clears a
previous trip, which would make the goals read-only) -> Return Delay Time 0 -> Operating Mode (16 or 0) ->
PWM Limit (and Current Limit) -> Status Return Level 1 -> the hold goal (Goal PWM 0; in current mode Goal
Current 0 with Goal PWM at PWM Limit) -> Bus Watchdog. Torque goes on only in `enable()`, after the hold
goal. EEPROM values already right are not rewritten.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import struct
import time
from collections.abc import Sequence

import numpy as np

from drivers.actuation import Actuation, PwmActuation
from drivers.angle_frame import require_factory_frame
from drivers.control_table import (
    MX28_P1,
    PWM_FULL_SCALE,
    RAD_PER_TICK,
    RAD_S_PER_P2_VEL,
    Register,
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
    ModelMismatch,
    ProtocolTypeOne,
    ServoNotFound,
)
from drivers.models import ServoModel, model_by_name, model_by_number
from drivers.operating_mode import restore_modes
from drivers.safe_stop import stop_servo
from drivers.scan import require_here
from drivers.servo_slot import NARROW_LEN, NARROW_START, WIDE_LEN, WIDE_START, read_p1_states
from drivers.servo_slot import Slot as _Slot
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

_NARROW = struct.Struct("<H2xhhii")  # tick, (Moving, Moving Status), PWM, load, velocity, position
_SUPPLY = struct.Struct("<HB")  # Present Input Voltage (144), Present Temperature (146)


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

    def _set(self, s: _Slot, name: str, value: int, *, skip_if_equal: bool = False) -> None:
        """Write `name` := value without waiting for an acknowledgement, then verify by reading back."""
        reg, sid = s.table[name], s.id
        if skip_if_equal and self._read_back(sid, reg) == value:
            return
        self.bus.write_register(sid, reg, value, ack=False)
        self._drain()
        got = self._read_back(sid, reg, value)
        if got != value:
            raise ConfigMismatch(sid, name, value, got)

    def identify(self) -> None:
        """Ping every servo and check its model: a shipped model (drivers/models) on a Protocol 2.0 bus,
        the one its settings name if they name one; the MX-28 on 1.0 firmware (29) on a Protocol 1.0 bus.
        Each servo then gets its model's table and actuation."""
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
            if self.bus.protocol == 1:
                if model == MX28_P1.model_number:
                    continue
                model_by_number(model, s.id)  # not a shipped model at all: say so
                # the 2.0 firmware answers Protocol 1.0 once Protocol Type (13) is 1, but keeps its own
                # control table: the 1.0 addresses read here (36.. Present Position) would be PWM Limit ..
                raise ProtocolTypeOne(s.id, model, on_2_0_bus=False)
            found = model_by_number(model, s.id)
            want = s.settings.model
            if want is not None and model_by_name(want) is not found:
                raise ModelMismatch(s.id, want, found.name, model)
            s.bind(found)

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
            act = s.act
            assert act is not None  # a Protocol 2.0 bus: identify() bound every servo's model
            self._set(s, "torque_enable", 0)
            # Homing Offset 0, normal direction (drivers/angle_frame.py)
            require_factory_frame(self.bus, sid, s.table)
            hw = self._read_back(sid, s.table["hardware_error_status"])
            if hw:
                raise HardwareError(sid, hw)
            self._set(s, "bus_watchdog", 0)
            self._set(s, "return_delay_time", 0, skip_if_equal=True)
            mode = self._read_back(sid, s.table["operating_mode"])
            s.found_mode = mode if s.found_mode is None else s.found_mode  # the first configure's
            if mode != act.operating_mode:
                self._set(s, "operating_mode", act.operating_mode)
            for name, value in act.limits:
                self._set(s, name, value, skip_if_equal=True)
            self._set(s, "status_return_level", 1)
            self._hold(s)
            self._set(s, "bus_watchdog", self._watchdog_raw)
            # for a command before the first read; temperature waits for that read (always widened)
            s.voltage = self.bus.read_register(sid, "present_input_voltage") * 0.1
        self._configured = True

    def enable(self) -> None:
        """Bus Watchdog armed (again: a safe stop clears it), Goal PWM 0, then torque on; read back."""
        if not self._configured:
            raise DriverError("TorqueServo.enable() before configure(): call configure() first")
        for s in self._slots:
            if self._read_back(s.id, s.table["bus_watchdog"]) != self._watchdog_raw:
                self._set(s, "bus_watchdog", 0)  # 0 first: that also clears a trip (e-manual)
                self._set(s, "bus_watchdog", self._watchdog_raw)
            self._hold(s)
            self.bus.write_register(s.id, "torque_enable", 1, ack=False)
            self._drain()
            if self._read_back(s.id, s.table["torque_enable"], 1) != 1:
                hw = self._read_back(s.id, s.table["hardware_error_status"])
                if hw:
                    raise HardwareError(s.id, hw)
                raise ConfigMismatch(s.id, "torque_enable", 1, 0)
        self._enabled = True
        self._last_tx_t = self.clock.now()
        self._next_wide = float("-inf")

    def _hold(self, s: _Slot) -> None:
        """The hold command before torque on, read back: Goal PWM 0 in PWM mode; in current mode Goal
        Current 0 and Goal PWM back at PWM Limit (outside PWM mode Goal PWM caps the bridge: a safe stop
        left it 0; switching mode had set it to PWM Limit)."""
        act = s.act
        assert act is not None
        if act.name == "current":
            self._set(s, "goal_pwm", dict(act.limits)["pwm_limit"])
        self._set(s, act.goal.name, 0)

    def disable(self) -> None:
        """Goal 0 (PWM or current), torque off; verified by reading back Torque Enable."""
        for s in self._slots:
            if s.act is not None:
                self.bus.write_register(s.id, s.act.goal, 0, ack=False)
            self.bus.write_register(s.id, "torque_enable", 0, ack=False)
            self._drain()
            got = self._read_back(s.id, s.table["torque_enable"], 0)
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
            ok = stop_servo(
                self.bus,
                s.table,
                s.id,
                self._watchdog_raw > 0,
                failures,
                self.clock,
                self.settings.stop_confirm_s,
            )
            confirmed = confirmed and ok
        with contextlib.suppress(Exception):
            self.bus.port.is_using = False
        self.stop_log.extend(failures)
        return StopReport(confirmed, tuple(failures))

    def close(self) -> None:
        """Safe stop if armed, the Operating Modes found at configure back where asked (restore_modes),
        then release the port."""
        if self._enabled:
            self.safe_stop()
        self.stop_log.extend(restore_modes(self.bus, self._slots))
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
        prev = self._last_tx_t  # a trip is judged by the silence up to the reply: a stall before the send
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
            if wide and self._enabled:  # a trip or reset first (a reset restarts the tick)
                stale, fatal = s.watchdog_fault(
                    bus, data, self._watchdog_raw, self.clock.now() - prev, self.settings.watchdog_s
                )
                if stale is not None:
                    return self._failed(stale)
                if fatal is not None:
                    self._fatal(fatal)
            tick, pwm, load, vel, pos = _NARROW.unpack_from(data, NARROW_START - start)
            if not s.ticks.fresh(tick):  # a late reply to an earlier read; look wide next: a reset?
                self._next_wide = float("-inf")
                return self._failed(CorruptReply(s.id, "READ state", f"late reply (Realtime Tick {tick})"))
            if wide:
                if self._enabled and (fault := s.wide_fault(data)) is not None:
                    self._fatal(fault)  # a fresh reply (the tick): an alarm, or torque off by another client
                volts, temp = _SUPPLY.unpack_from(data, 144 - WIDE_START)
                s.voltage, s.temperature = volts * 0.1, float(temp)
            # 126 is Present Current on models that measure it, Present Load on the others
            scale = s.current_scale
            st = ServoState(
                t,
                pos * RAD_PER_TICK,
                vel * RAD_S_PER_P2_VEL,
                pwm / PWM_FULL_SCALE,
                math.nan if scale else load * 1e-3,
                s.voltage,
                s.temperature,
                current=load * scale if scale else math.nan,
            )
            s.state = st
            out.append(st)
        if wide:
            self._next_wide = t + self.settings.slow_period_s
        self._failures = 0
        return tuple(out)

    def check_torque(self) -> None:
        """Torque Enable and Hardware Error Status of each armed servo read now (a limit tripped: why?)."""
        if faults := [f for s in self._slots if self._enabled and (f := s.torque_fault(self.bus))]:
            self._fatal(faults[0])  # after the safe stop; a read that failed says nothing

    def _read_p1(self, t: float) -> tuple[ServoState, ...]:
        """Protocol 1.0 (1.0 firmware): drivers.servo_slot.read_p1_states; reads only, no torque."""
        try:
            out = read_p1_states(self.bus, self._slots, t)
        except (CommTimeout, CorruptReply) as exc:
            return self._failed(exc)
        except HardwareError as exc:
            self._fatal(exc)
        self._failures = 0
        return out

    def write(self, tau: np.ndarray | Sequence[float]) -> JointCommand:
        """Joint torques [N m], shape (m,) in `ids` order -> each servo's goal through its actuation
        (drivers/actuation: Goal PWM via the motor model, or Goal Current via k_t), clamped to its limits;
        one un-acknowledged WRITE (one servo) or SYNC WRITE per goal register (several)."""
        return JointCommand.stack(self.command_torques(tau))

    @property
    def actuations(self) -> tuple[Actuation | None, ...]:
        """Each servo's actuation (after configure), in `ids` order."""
        return tuple(s.act for s in self._slots)

    @property
    def models(self) -> tuple[ServoModel | None, ...]:
        """Each servo's model (after identify/configure; None = MX-28 on 1.0 firmware), in `ids` order."""
        return tuple(s.model for s in self._slots)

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
        goals, cmds = [], []
        for s, tau in zip(self._slots, taus, strict=True):
            st = s.state
            goal, cmd = s.act.command(float(tau), st.dtheta if st is not None else 0.0, s.voltage)  # type: ignore[union-attr]
            goals.append(goal)
            cmds.append(cmd)
        self._send_goals([s.act.goal for s in self._slots], goals)  # type: ignore[union-attr]
        return tuple(cmds)

    def _send_goals(self, regs: Sequence[Register], goals: Sequence[int]) -> None:
        """Every servo's goal (in `ids` order, 2 bytes little-endian two's complement) in one
        un-acknowledged WRITE (one servo) or one SYNC WRITE per goal register (PWM and current servos on
        one bus need two)."""
        self._last_tx_t = self.clock.now()
        if not self._sync:
            self.bus.write(self.ids[0], regs[0].address, regs[0].to_bytes(goals[0]), ack=False)
            return
        groups: dict[tuple[int, int], list[tuple[int, list[int]]]] = {}
        for sid, reg, goal in zip(self.ids, regs, goals, strict=True):
            groups.setdefault((reg.address, reg.size), []).append((sid, reg.to_bytes(goal)))
        for (address, size), per_id in groups.items():
            self.bus.sync_write(address, size, per_id)

    def write_duty(self, duty: np.ndarray | Sequence[float]) -> JointCommand:
        """Raw PWM duties [-1, 1], shape (m,) in `ids` order, clamped to the PWM limit, without the motor
        model (system identification drives the bridge directly); one un-acknowledged WRITE or SYNC WRITE
        of Goal PWM (100), as `write`. The commands' `tau` is NaN: no torque was requested."""
        if not self._enabled:
            raise DriverError("write_duty() before enable(): call configure() and enable() first")
        if len(duty) != len(self._slots):
            raise ValueError(f"expected {len(self._slots)} duties (servos {self.ids}), got {len(duty)}")
        cmds, goals = [], []
        for s, d in zip(self._slots, duty, strict=True):
            act = s.act
            if not isinstance(act, PwmActuation):
                raise DriverError(f'servo ID {s.id}: write_duty() needs PWM mode (actuation "pwm")')
            d, lim = float(d), act.duty_limit
            if not math.isfinite(d):
                raise ValueError(f"servo ID {s.id}: duty {d} is not finite")
            goal = round(max(-lim, min(lim, d)) * act.full_scale)
            omega = s.state.dtheta if s.state is not None else 0.0
            cmds.append(act.describe(math.nan, goal, omega, s.voltage, abs(d) > lim))
            goals.append(goal)
        self._send_goals([s.act.goal for s in self._slots], goals)  # type: ignore[union-attr]
        return JointCommand.stack(tuple(cmds))


__all__ = ["DriverSettings", "ServoSettings", "TorqueServo"]
