"""The driver's per-servo state (drivers/servo.py): its settings, model, table, actuation, read packets and
last state. Mutable, and private to the driver: nothing here crosses a module boundary."""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence

from drivers import actuation as actuations
from drivers.actuation import Actuation
from drivers.control_table import MX28_P1, MX28_P2, RAD_PER_TICK, RAD_S_PER_P1_SPEED, ControlTable
from drivers.dynamixel import Bus
from drivers.errors import (
    CommError,
    DriverError,
    HardwareError,
    ServoReset,
    TorqueSwitchedOff,
    WatchdogTripped,
)
from drivers.freshness import TickCheck, stale_watchdog
from drivers.models import ServoModel
from drivers.settings import ServoSettings
from drivers.state import ServoState

NARROW_START, NARROW_LEN = 120, 16  # Realtime Tick .. Present Position
WIDE_START, WIDE_LEN = 64, 83  # Torque Enable .. Present Temperature
P1_START, P1_LEN = 36, 8  # Present Position .. Present Temperature (Protocol 1.0)
_P1 = struct.Struct("<HHHBB")


def p1_state(t: float, data: bytes, error: int) -> ServoState:
    """The state in a Protocol 1.0 reply to the P1_START block (MX-28 1.0 e-manual: Present Position (36),
    Speed (38), Load (40), Voltage (42), Temperature (43)); Present PWM does not exist there (0)."""
    pos, speed, load, volt, temp = _P1.unpack(data)
    speed_rad = MX28_P1["present_speed"].decode(speed) * RAD_S_PER_P1_SPEED
    load_frac = MX28_P1["present_load"].decode(load) * 1e-3
    return ServoState(
        t, pos * RAD_PER_TICK, speed_rad, 0.0, load_frac, volt * 0.1, float(temp), hardware_error=error
    )


def read_p1_states(bus: Bus, slots: Sequence[Slot], t: float) -> tuple[ServoState, ...]:
    """Protocol 1.0 (1.0 firmware): one READ per servo (no SYNC READ in 1.0), each slot's state updated.
    Raises CommTimeout / CorruptReply on a failed read, HardwareError on an alarm (the caller stops)."""
    out = []
    for s in slots:
        reply = bus.transact_read(s.p1_pkt, s.id, P1_LEN, "READ state")
        if reply.error & 0x25:
            raise HardwareError(s.id, reply.error, protocol=1)
        st = p1_state(t, reply.data, reply.error)
        s.voltage, s.temperature, s.state = st.voltage, st.temperature, st
        out.append(st)
    return tuple(out)


def armed_fault(servo_id: int, hardware_error: int, torque_enable: int) -> DriverError | None:
    """An armed servo's Hardware Error Status (70) and Torque Enable (64): an alarm is a hardware error
    (its firmware switched torque off); Torque Enable 0 without one is another client's write."""
    if hardware_error:
        return HardwareError(servo_id, hardware_error)
    return TorqueSwitchedOff(servo_id) if torque_enable == 0 else None


class Slot:
    """Per-servo mutable driver state (not crossing module boundaries)."""

    __slots__ = (
        "act",
        "current_scale",
        "found_mode",
        "id",
        "model",
        "narrow_pkt",
        "p1_pkt",
        "settings",
        "state",
        "table",
        "temperature",
        "ticks",
        "voltage",
        "wide_pkt",
    )

    def __init__(self, settings: ServoSettings, bus: Bus) -> None:
        self.id = settings.id
        self.settings = settings
        # until identify() has read Model Number: the MX-28's table, and no actuation yet
        self.model: ServoModel | None = None
        self.table: ControlTable = MX28_P2 if bus.protocol == 2 else MX28_P1
        self.current_scale = 0.0
        self.act: Actuation | None = None
        self.found_mode: int | None = None  # Operating Mode (11) as configure() found it
        self.voltage = self.temperature = math.nan  # not measured yet
        self.state: ServoState | None = None
        self.ticks = TickCheck()  # Realtime Tick: tells a late reply from this cycle's
        if bus.protocol == 2:
            self.narrow_pkt = bus.read_packet(self.id, NARROW_START, NARROW_LEN)
            self.wide_pkt = bus.read_packet(self.id, WIDE_START, WIDE_LEN)
        else:  # the packets of the other protocol stay unset: never read
            self.p1_pkt = bus.read_packet(self.id, P1_START, P1_LEN)

    def bind(self, model: ServoModel) -> None:
        """This servo's model (read at identify), its table and its actuation."""
        self.model = model
        self.table = model.table
        # Present Current (126) scale [A/LSB] where the model measures current, else 0 (Present Load)
        self.current_scale = model.current_unit or 0.0
        st = self.settings
        try:
            self.act = actuations.for_model(model, st.actuation, st.motor, st.pwm_limit)
        except ValueError as exc:
            raise DriverError(f"servo ID {self.id}: {exc}") from None

    def wide_fault(self, data: bytes) -> DriverError | None:
        """`armed_fault` of a widened read's reply (WIDE_START..)."""
        return armed_fault(self.id, data[70 - WIDE_START], data[64 - WIDE_START])

    def watchdog_fault(
        self, bus: Bus, data: bytes, armed_raw: int, silence: float, watchdog_s: float
    ) -> tuple[DriverError | None, DriverError | None]:
        """(stale, fatal) of a widened read's Bus Watchdog (98, signed) on an armed servo: -1 is a trip, 0
        while we armed it non-zero a reset (RAM back to defaults); either is confirmed by a fresh read first
        (drivers.freshness.stale_watchdog: a late reply is `stale`, a comm failure, not a fault)."""
        watchdog = struct.unpack_from("<b", data, 98 - WIDE_START)[0]
        if not (watchdog == -1 or (watchdog == 0 and armed_raw > 0)):
            return None, None
        stale = stale_watchdog(bus, self.table, self.id, watchdog)
        if stale is not None:
            return stale, None
        if watchdog == -1:
            return None, WatchdogTripped(self.id, silence, watchdog_s)
        return None, ServoReset(self.id)

    def torque_fault(self, bus: Bus) -> DriverError | None:
        """`armed_fault` of Hardware Error Status and Torque Enable read now; None when a read fails."""
        try:
            hw = bus.read_register(self.id, self.table["hardware_error_status"])
            on = bus.read_register(self.id, self.table["torque_enable"])
        except CommError:
            return None
        return armed_fault(self.id, hw, on)
