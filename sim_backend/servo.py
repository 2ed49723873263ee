"""The emulated MX-28: memory, supervision and control loop of one servo on the bus, behind its physics.

One `EmulatedServo` is one servo: its control table (`sim_backend.memory`), its physics
(`sim_backend.physics.ServoPhysics`, integrated lazily up to the clock's now whenever a packet arrives or a
state is read), the firmware loop that decides the bridge duty on every physics step
(`sim_backend.firmware_loop`, with the motion profile of `sim_backend.profile`) and the instruction dispatch
(`sim_backend.instructions`).

Firmware behaviour (e-manual MX-28(2.0) control table, MX-28 1.0 control table, facts file
`dynamixel-mx28.md`):
- Torque off opens the bridge (no current, the pendulum swings freely); Goal PWM 0 with torque on brakes.
- Writing Operating Mode resets Goal PWM to PWM Limit, on every write of the register. Drive Mode bit 0
  reverses every goal and present value; Present Position = direction * encoder + Homing Offset, multi-turn,
  brought into 0..4095 at power-up/reboot (absolute encoder) and by CLEAR.
- Present Load is inferred from the output, as the firmware does (no current sensor): duty minus the
  firmware's back-EMF estimate k_e_nominal * omega / V, in 0.1 %.
- Hardware errors, 2.0 (e-manual "Shutdown(63)", "Hardware Error Status(70)", Protocol 2.0 "Error"): a
  condition is detected only if its bit is set in Shutdown; it then latches Hardware Error Status, clears
  Torque Enable and sets the Alert bit (0x80) of every status packet; only REBOOT clears it (Torque Enable =
  1 answers Result Fail meanwhile). Conditions: input voltage outside the limits (bit 0), overheating above
  Temperature Limit (bit 2), overload (bit 5: |duty| >= overload_duty with the joint below stall_speed for
  longer than overload_time); encoder (3) and electrical shock (4) only from fault injection.
- Hardware errors, 1.0 (e-manual MX-28 "Alarm LED (17)", "Shutdown (18)", Protocol 1.0 "Status Packet"
  error bits): the error byte of every status packet reports each condition while it holds (bit 0 voltage,
  2 overheating, 5 overload), whatever Alarm Shutdown says; Alarm Shutdown only chooses which conditions
  turn the torque off (Torque Limit 0, latched until a non-zero Torque Limit is written, the MX 1.0
  recovery, or a power cycle; a latched condition keeps its bit), Alarm LED which make the LED blink.
- Bus Watchdog (98, 20 ms/LSB): armed while torque is on and the register is 1..127; any valid instruction
  packet on the bus restarts it. On expiry the output stops (duty 0), the register reads -1 and writes to
  Goal PWM / Goal Velocity / Goal Position answer Data Range Error until 0 is written to it.
- Status Return Level (68): 0 = PING only, 1 = PING and reads, 2 = all. REBOOT and power-up reset RAM.
- Error numbers (2.0): 1 result fail, 2 instruction, 4 data range, 5 data length, 6 data limit, 7 access.
  Protocol 1.0 has bits: 6 instruction, 3 range (also for access and length errors, which 1.0 has no bit
  for), 1 angle limit, and the hardware bits above.
"""

from __future__ import annotations

import math

from sim_backend.clock import Clock
from sim_backend.control_table import MX28_P1, MX28_P2, TABLES, ControlTable, baud_from_code, code_from_baud
from sim_backend.current_mode import current_loop_pwm, register_126
from sim_backend.firmware_loop import PWM_FULL, ControlLoop, FirmwareCache, decode_p1, decode_p2
from sim_backend.firmware_models import FIRMWARE_MODELS, FirmwareModel
from sim_backend.instructions import INSTRUCTION_NAMES, Reply, process1, process2
from sim_backend.memory import (
    ACCESS,
    INSTRUCTION,
    LENGTH,
    LIMIT,
    OK,
    RANGE,
    RESULT_FAIL,
    ServoMemory,
    WriteState,
)
from sim_backend.physics import DutySource, PhysicsState, ServoPhysics, position_ticks, velocity_units
from sim_backend.present import refresh_present
from sim_backend.profile import PROFILE_VELOCITY_UNIT
from sim_backend.protocol import Frame, status1, status2
from sim_backend.servo_state import FirmwareParams, ServoTrueState

_P1_ERROR_BITS = {
    OK: 0,
    RESULT_FAIL: 0x08,
    INSTRUCTION: 0x40,
    RANGE: 0x08,
    LENGTH: 0x08,
    LIMIT: 0x02,
    ACCESS: 0x08,
}

# Hardware Error Status bits (2.0); on 1.0 the same bit numbers of the error byte (0, 2, 5).
HW_VOLTAGE, HW_OVERHEAT, HW_ENCODER, HW_SHOCK, HW_OVERLOAD = 0x01, 0x04, 0x08, 0x10, 0x20
_HW_P1 = HW_VOLTAGE | HW_OVERHEAT | HW_OVERLOAD

TICKS_PER_RAD = 4096.0 / (2.0 * math.pi)
RPM_P1 = 0.114  # Protocol 1.0 speed unit [rpm]
_PER_STEP = object()  # sentinel: run the firmware loop on every physics step


class EmulatedServo:
    """One emulated servo with its own physics: on Protocol 2 the `model` (sim_backend.firmware_models,
    default the MX-28(2.0), model 30), on Protocol 1 the MX-28 with 1.0 firmware (model 29).

    Current mode (Operating Mode 0): sim_backend.current_mode.
    """

    def __init__(
        self,
        servo_id: int,
        physics: ServoPhysics,
        clock: Clock,
        protocol: int = 2,
        baud: int | None = None,
        firmware: FirmwareParams | None = None,
        model: FirmwareModel | None = None,
    ) -> None:
        if protocol not in TABLES:
            raise ValueError(f"protocol must be 1 or 2, got {protocol}")
        if model is not None and protocol != 2:
            raise ValueError(f"the {model.name} speaks Protocol 2.0 only (its 2.0 firmware); use protocol 2")
        self.model: FirmwareModel = model or FIRMWARE_MODELS[30]
        self.table: ControlTable = self.model.table if protocol == 2 else TABLES[1]
        self._current_unit = (self.model.current_unit or 0.0) if protocol == 2 else 0.0
        self.srl_addr = self.table["Status Return Level"].addr
        self._id_addr = self.table["ID"].addr
        self._rdt_addr = self.table["Return Delay Time"].addr
        self._ptype_addr = self.table["Protocol Type"].addr if protocol == 2 else -1
        self._registered_name = "Registered Instruction" if protocol == 2 else "Registered"
        self.protocol = protocol
        self.physics = physics
        self.clock = clock
        self.fw = firmware or FirmwareParams()
        self.memory = ServoMemory(self.table)
        self.memory.eeprom[self.table["ID"].addr] = servo_id
        if baud is not None:
            code = code_from_baud(protocol, baud)
            if code is None or code > self.table["Baud Rate"].hi:
                raise ValueError(f"baud {baud} is not a Baud Rate the {self.model.name} supports")
            self.memory.eeprom[self.table["Baud Rate"].addr] = code
        self._c = FirmwareCache()
        self.loop = ControlLoop()
        self.muted = False
        self._t = physics.state.t
        self.power_up()

    @property
    def mem(self) -> bytearray:
        """The control-table bytes as stored (Indirect Data bytes unresolved)."""
        return self.memory.mem

    @property
    def cache(self) -> FirmwareCache:  # the decoded registers the firmware loop runs on
        return self._c

    @property
    def brought_to(self) -> float:  # [s] the emulated time this servo's physics has been brought to
        return self._t

    @property
    def current_unit(self) -> float:
        """[A] per LSB of Goal/Present Current (the model's); 0.0 without current sensing (or on 1.0)."""
        return self._current_unit

    # ---- lifecycle -------------------------------------------------------------------------------------
    def power_up(self) -> None:
        """Power-up / REBOOT: RAM to defaults, EEPROM kept, errors cleared, multi-turn count re-based."""
        self.memory.power_up()
        self.boot_time = self._t  # Realtime Tick counts from here
        self._last_packet_t = self._t
        self._wd_tripped = False
        self._hw_latched = 0
        self._conditions = 0
        self._stall_time = 0.0
        self.duty_applied = 0.0  # on the bridge, servo frame [-1, 1]; 0 when open
        self.bridge_open = True
        self._prev_step_t = self._t
        self._registered: tuple[int, bytes] | None = None
        self._turn_offset = 0
        self._rebase_turns()
        if self.protocol == 2:
            self._set("Goal PWM", self._get("PWM Limit"))
        else:
            self._set("Torque Limit", self._get("Max Torque"))
        self._refresh_cache()
        refresh_present(self, self.physics.state)
        goal = self.table["Goal Position"]
        self._set(goal.name, min(max(self._get("Present Position"), goal.lo), goal.hi))
        self._refresh_cache()
        self.loop.reset(self._present_loop_pos(self.physics.state.theta))

    def _rebase_turns(self) -> None:
        sign = -1 if (self.protocol == 2 and self.mem[self.table["Drive Mode"].addr] & 1) else 1
        raw = sign * position_ticks(self.physics.state.theta)
        self._turn_offset = -(raw // 4096) * 4096

    def clear_multi_turn(self) -> None:
        """CLEAR: the multi-turn count back into 0..4095."""
        self._rebase_turns()
        refresh_present(self, self.physics.state)
        self.loop.reset(self._present_loop_pos(self.physics.state.theta))

    # ---- register access ---------------------------------------------------------------------------------
    def _get(self, name: str) -> int:
        return self.memory.get(name)

    def _set(self, name: str, value: int) -> None:
        self.memory.set(name, value)

    mem_get = _get

    def register(self, name: str) -> int:
        """A register's value by e-manual name (signed where the register is), physics brought up to now."""
        self.update(self.clock.now())
        return self._get(name)

    def poke(self, name: str, value: int) -> None:
        """Set a register without any check (tests, tools, configuration); EEPROM values persist."""
        self._set(name, value)
        r = self.table[name]
        self.memory.persist(r.addr, r.size)
        self._refresh_cache()

    @property
    def id(self) -> int:
        return self.memory.mem[self._id_addr]

    @property
    def baud(self) -> int:
        return baud_from_code(self.protocol, self.mem[self.table["Baud Rate"].addr])

    @property
    def listens_protocol(self) -> int:
        """The protocol the firmware decodes (2.0 firmware can be switched to 1.0 by Protocol Type)."""
        return self.memory.mem[self._ptype_addr] if self._ptype_addr >= 0 else 1

    @property
    def return_delay(self) -> float:
        return 2e-6 * self.memory.mem[self._rdt_addr]

    def _refresh_cache(self) -> None:
        self._c = decode_p2(self._get) if self.protocol == 2 else decode_p1(self._get)
        if self._current_unit:
            self._c.goal_current = self._get("Goal Current")
            self._c.current_limit = self._get("Current Limit")

    @property
    def k_e_nominal(self) -> float:
        """The firmware's back-EMF estimate behind Present Load [V s/rad] (the model's, the MX-28's from
        `FirmwareParams`)."""
        return self.fw.k_e_nominal if self.model.model_number == 30 else self.model.k_e_nominal

    def register_126(self, s: PhysicsState, load: float) -> int:
        return register_126(self, s, load)

    # ---- physics and firmware loop ----------------------------------------------------------------------
    def position_fw(self, theta: float) -> int:  # Present Position: direction, turns, Homing Offset
        return self._c.sign * position_ticks(theta) + self._turn_offset + self._c.homing

    def _present_loop_pos(self, theta: float) -> int:
        """Present Position in the frame the position loop compares with Goal Position."""
        pos = self.position_fw(theta)
        return pos % 4096 if self.protocol == 1 and self._c.mode == 3 else pos

    def _trip_hw(self, bits: int) -> None:
        self._hw_latched |= bits
        if self.protocol == 2:
            self._set("Hardware Error Status", self._hw_latched)
        else:
            self._set("Torque Limit", 0)
        self._set("Torque Enable", 0)
        self._c.torque = False

    def _supervise(self, s: PhysicsState) -> None:
        """Detect the hardware conditions at `s`; latch (torque off) those Shutdown names."""
        c = self._c
        detected = 0
        if not (c.v_min <= s.voltage <= c.v_max):
            detected |= HW_VOLTAGE
        if s.temperature > c.temp_limit:
            detected |= HW_OVERHEAT
        if self._stall_time > self.fw.overload_time:
            detected |= HW_OVERLOAD
        self._conditions = detected
        trip = detected & c.shutdown
        if trip & ~self._hw_latched:
            self._trip_hw(trip)

    def _duty(self, s: PhysicsState) -> float | None:
        c = self._c
        dt = s.t - self._prev_step_t
        self._prev_step_t = s.t
        self._supervise(s)  # first: a latched error opens the bridge within the same step
        if not c.torque:
            self.duty_applied, self.bridge_open, self._stall_time = 0.0, True, 0.0
            return None
        self.bridge_open = False
        if c.wd_timeout and not self._wd_tripped and s.t - self._last_packet_t > c.wd_timeout:
            self._wd_tripped = True
            self.mem[self.table["Bus Watchdog"].addr] = 0xFF
        if self._wd_tripped:
            self.duty_applied, self._stall_time = 0.0, 0.0
            return 0.0
        p2 = self.protocol == 2
        limit = min(c.pwm_limit, abs(c.goal_pwm)) if p2 else c.torque_limit * 885 // 1023
        if c.mode == 0 and self._current_unit:
            duty_fw = current_loop_pwm(self, s, float(limit)) / PWM_FULL
            demand = max(abs(duty_fw), abs(c.goal_current) / max(1, self.model.current_limit_default))
        else:
            pos = self._present_loop_pos(s.theta)
            duty_fw = self.loop.pwm(c, dt, pos, c.sign * velocity_units(s.omega), float(limit)) / PWM_FULL
            demand = abs(duty_fw)
        if demand >= self.fw.overload_duty and abs(s.omega) < self.fw.stall_speed:
            self._stall_time += dt
        else:
            self._stall_time = 0.0
        self.duty_applied = c.sign * duty_fw
        return self.duty_applied

    def _held_duty(self, t: float) -> object:
        """The duty to hold over (self._t, t] when the firmware's output is constant, else _PER_STEP."""
        c = self._c
        if self._stall_time > 0.0:
            return _PER_STEP
        if not c.torque:
            return None
        if self._wd_tripped:
            return 0.0
        if c.mode != 16 or (c.wd_timeout and t - self._last_packet_t > c.wd_timeout):
            return _PER_STEP
        limit = min(c.pwm_limit, abs(c.goal_pwm))
        duty_fw = max(-limit, min(limit, c.goal_pwm)) / PWM_FULL
        if abs(duty_fw) >= self.fw.overload_duty:
            return _PER_STEP
        self.duty_applied = c.sign * duty_fw
        self.bridge_open = False
        return self.duty_applied

    def duty_source(self, t: float) -> DutySource:
        """What the firmware drives over (its last update, t]: the duty it holds (None: bridge open), or its
        per-step loop (a callable the physics asks at every step)."""
        held = self._held_duty(t)
        return self._duty if held is _PER_STEP else held  # type: ignore[return-value]

    def update(self, t: float) -> None:
        """Integrate physics (and the firmware loop) up to `t` and refresh the present-value registers."""
        if t > self._t:
            held = self.duty_source(t)
            s = self.physics.advance_to(t, held)
            if not callable(held):
                # A held output: supervise on the end state (voltage, temperature move slowly in a gap).
                self._prev_step_t = s.t
                self._duty(s)
            self._t = t
        else:
            s = self.physics.state
        refresh_present(self, s)

    def true_state(self) -> ServoTrueState:
        self.update(self.clock.now())
        s = self.physics.state
        return ServoTrueState(
            t=s.t,
            id=self.id,
            theta=s.theta,
            omega=s.omega,
            current=s.current,
            voltage=s.voltage,
            temperature=s.temperature,
            duty=self.duty_applied,
            bridge_open=self.bridge_open,
            torque_enable=bool(self._get("Torque Enable")),
            hardware_error=self._hw_latched,
            operating_mode=self._c.mode,
            goal_pwm=self._c.goal_pwm,
            watchdog_tripped=self._wd_tripped,
            alarm_led=bool((self._conditions | self._hw_latched) & self._c.alarm_led),
        )

    # ---- fault hooks -------------------------------------------------------------------------------------
    def raise_hardware_error(self, bits: int) -> None:
        """Latch hardware error bits now (fault injection), regardless of the Shutdown mask."""
        self.update(self.clock.now())
        self._trip_hw(bits)

    def brown_out(self) -> None:
        """Supply dip: the MCU resets; RAM back to defaults (torque off), EEPROM kept."""
        self.update(self.clock.now())
        self.power_up()

    # ---- reads and writes ------------------------------------------------------------------------------
    def _write_state(self) -> WriteState:
        return WriteState(hw_latched=bool(self._hw_latched), watchdog_tripped=self._wd_tripped)

    def _apply(self, segs: list) -> None:
        """Store a validated write and carry out its side effects."""
        old_torque, old_mode = self._c.torque, self._c.mode
        names = self.memory.apply(segs)
        if "Operating Mode" in names:
            self._set("Goal PWM", self._get("PWM Limit"))
            if self._current_unit:  # assumed by analogy with Goal PWM: the limit, not 0
                self._set("Goal Current", self._get("Current Limit"))
        if "Bus Watchdog" in names:
            if self._get("Bus Watchdog") == 0:
                self._wd_tripped = False
            elif self._wd_tripped:
                self.mem[self.table["Bus Watchdog"].addr] = 0xFF
        if "Drive Mode" in names:
            self._refresh_cache()
            self._rebase_turns()
        if self.protocol == 1 and "Torque Limit" in names and self._get("Torque Limit") > 0:
            self._hw_latched = 0
        self._refresh_cache()
        if not self._c.torque:
            self.bridge_open, self.duty_applied = True, 0.0
        theta = self.physics.state.theta
        if (self._c.torque and not old_torque) or self._c.mode != old_mode or "Operating Mode" in names:
            # torque on or any mode change (2.0 Operating Mode, 1.0 angle limits): loops start afresh
            self.loop.mode = self._c.mode
            self.loop.reset(
                self._present_loop_pos(theta),
                self._c.sign * velocity_units(self.physics.state.omega) * PROFILE_VELOCITY_UNIT,
            )
            self._stall_time = 0.0
        if self._c.torque and not old_torque:
            self._last_packet_t = self._t

    def write(self, addr: int, data: bytes) -> int:
        """Validate and apply a write; returns the error kind (0 = done)."""
        err, segs = self.memory.check_write(addr, data, self._write_state())
        if err == OK:
            self._apply(segs)
        return err

    def read(self, addr: int, length: int) -> tuple[int, bytes]:
        return self.memory.read(addr, length)

    def write_or_register(self, registered: bool, addr: int, data: bytes) -> int:
        """WRITE applies at once; REG_WRITE holds the write for ACTION (both protocols). Error code."""
        err, segs = self.memory.check_write(addr, data, self._write_state())
        if err == OK:
            if registered:
                self._registered = (addr, data)
                self._set(self._registered_name, 1)
            else:
                self._apply(segs)
        return err

    def action(self) -> int:
        """ACTION: apply the write REG_WRITE held; an instruction error when there is none."""
        if self._registered is None:
            return INSTRUCTION
        addr, data = self._registered
        self._registered = None
        self._set(self._registered_name, 0)
        return self.write(addr, data)

    def factory_reset(self, option: int) -> None:
        """FACTORY_RESET: EEPROM to defaults but ID (option 0x01) or ID and Baud Rate (0x02); reboot."""
        eeprom = self.memory.eeprom
        keep = {"ID": eeprom[self.table["ID"].addr], "Baud Rate": eeprom[self.table["Baud Rate"].addr]}
        fresh = self.table.defaults()[: self.table.eeprom_end]
        if option in (0x01, 0x02):
            fresh[self.table["ID"].addr] = keep["ID"]
        if option == 0x02:
            fresh[self.table["Baud Rate"].addr] = keep["Baud Rate"]
        self.memory.eeprom = fresh
        self.power_up()

    # ---- packets -----------------------------------------------------------------------------------------
    def _error_byte(self, kind: int) -> int:
        if self.protocol == 2 and self.listens_protocol == 2:
            return kind | (0x80 if self._hw_latched else 0)
        if self.protocol == 2:  # 2.0 firmware speaking 1.0: its latched Hardware Error Status bits
            return _P1_ERROR_BITS[kind] | (self._hw_latched & _HW_P1)
        return _P1_ERROR_BITS[kind] | ((self._conditions | self._hw_latched) & _HW_P1)

    def status(self, kind: int, params: bytes = b"") -> bytes:
        """The status packet of this servo for error `kind`, in the protocol it listens to."""
        if self.listens_protocol == 2:
            return status2(self.id, self._error_byte(kind), params)
        return status1(self.id, self._error_byte(kind), params)

    def packet_seen(self, t: float) -> None:
        """Any valid instruction packet on the bus restarts the Bus Watchdog (after checking it at `t`)."""
        self.update(t)
        self._last_packet_t = t

    def process(self, frame: Frame) -> Reply | None:
        """Execute `frame` (already `update`d to its arrival time); the status packet to send, if any."""
        if frame.protocol == 2:
            return process2(self, frame)
        return process1(self, frame)


def make_servo(
    servo_id: int,
    physics: ServoPhysics,
    clock: Clock,
    protocol: int = 2,
    baud: int | None = None,
    firmware: FirmwareParams | None = None,
) -> EmulatedServo:
    return EmulatedServo(servo_id, physics, clock, protocol=protocol, baud=baud, firmware=firmware)


__all__ = [
    "INSTRUCTION_NAMES",
    "MX28_P1",
    "MX28_P2",
    "EmulatedServo",
    "FirmwareParams",
    "Reply",
    "ServoTrueState",
    "make_servo",
]
