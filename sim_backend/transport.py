"""The emulated bus and the in-process port that `dynamixel_sdk` drives unchanged.

`EmulatedBus` holds several `EmulatedServo`s (own ID, own physics) on one clock. Bytes the host writes are
parsed at once (`sim_backend.protocol`), every servo that hears them (same protocol, same baud rate)
executes the instruction at the packet's arrival time, and the status packets are queued with the time at
which they become readable:

- lock step (`wire_timing=False`, the default with `VirtualClock`): arrival = write time, replies readable
  at once. A reply that is not there now will not be there within this transaction (which takes no
  virtual time), so `EmulatedPortHandler.isPacketTimeout()` is True as soon as nothing is readable: no
  real-time waiting (the SDK's own timeout would burn ~34 ms). A reply delayed by fault injection stays
  in flight until its time on the clock (`sim_backend.outbox`): a flush drops only readable bytes.
- real time (`wire_timing=True`, used with `RealClock` and on the pty): 10 bits per byte at the baud rate
  for the instruction and for each status packet, each servo's Return Delay Time before its packet, replies
  of one SYNC/BULK READ or broadcast PING back to back in their order, plus `latency` (the USB adapter's
  latency timer) before the host can read them.

A host at a baud rate no servo listens at gets no valid reply, as on a real bus (the servos' UARTs see
framing errors). Instruction packets pass the fault injector (`sim_backend.faults`) before any servo
hears them; each servo's supply follows `sim_backend.supply` when `[emulator.supply]` is set. On a
`sim_backend.catchup.LaggingClock` a packet's catch-up integration is bounded: an emulator that cannot keep
up with real time drops behind it (`clock.lag`) instead of making every transaction longer than the last.
`bus.counters` counts received instruction packets and sent status packets per instruction name, so a
test can prove what one control cycle costs on the wire.
"""

from __future__ import annotations

import heapq
import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from sim_backend.catchup import LaggingClock
from sim_backend.chain import ChainParams, ChainPlant
from sim_backend.clock import Clock
from sim_backend.control_table import code_from_baud
from sim_backend.coupled import CoupledArm, TwoLinkParams
from sim_backend.faults import FaultConfig, FaultInjector
from sim_backend.firmware_models import FirmwareModel, firmware_model
from sim_backend.outbox import Outbox
from sim_backend.physics import PhysicsParams, ServoPhysics
from sim_backend.port import EmulatedPortHandler as EmulatedPortHandler  # re-exported (its old home)
from sim_backend.port import EmulatedSerial as EmulatedSerial
from sim_backend.protocol import Frame, Parser1, Parser2
from sim_backend.servo import INSTRUCTION_NAMES, EmulatedServo, FirmwareParams, Reply
from sim_backend.supply import SupplyConfig, SupplyProfile

BITS_PER_BYTE = 10  # 8N1
INTER_BYTE_TIMEOUT = 0.01  # [s] a gap this long drops a partial packet (real time only)


@dataclass
class BusCounters:
    """received: valid instruction packets executed on the bus by instruction name; sent: status packets
    queued by the instruction they answer; bad_frames: CRC/checksum failures and truncated frames (an
    injected corruption counts here); garbage: skipped bytes; unheard: packets written at a baud rate no
    servo listens at; dropped: instruction packets lost by fault injection before any servo heard them."""

    received: Counter[str] = field(default_factory=Counter)
    sent: Counter[str] = field(default_factory=Counter)
    bad_frames: int = 0
    garbage: int = 0
    unheard: int = 0
    dropped: int = 0

    def reset(self) -> None:
        self.received.clear()
        self.sent.clear()
        self.bad_frames = self.garbage = self.unheard = self.dropped = 0


class EmulatedBus:
    """Several emulated servos on one half-duplex bus and one clock.

    `supply` (optional) gives every servo a `SupplyProfile` (sag while armed, brown-out), applied at each
    packet and tick; `set_supply` changes it later. Instruction packets delayed by fault injection wait in
    a queue and are executed at their arrival time, at the first bus call at or after it."""

    def __init__(
        self,
        servos: Sequence[EmulatedServo],
        clock: Clock,
        *,
        wire_timing: bool = False,
        latency: float = 0.0,
        faults: FaultInjector | None = None,
        supply: SupplyConfig | None = None,
        allow_duplicate_ids: bool = False,
    ) -> None:
        ids = [s.id for s in servos]
        # allow_duplicate_ids: an ID conflict, as users make it; servos sharing an ID all answer, in turn
        if len(set(ids)) != len(ids) and not allow_duplicate_ids:
            raise ValueError(f"servo IDs must be unique on a bus, got {ids}")
        self.servos = list(servos)
        self.clock = clock
        self.wire_timing = wire_timing
        self.latency = latency
        self.faults = faults or FaultInjector()
        self.faults.attach(self.servos)
        self.counters = BusCounters()
        self._parsers: dict[int, Parser1 | Parser2] = {1: Parser1(), 2: Parser2()}
        self._out = Outbox()
        self._delayed: list[tuple[float, int, Frame, list[EmulatedServo], float, int]] = []  # a heap
        self._delayed_seq = 0
        self._supplies: dict[int, SupplyProfile] = {}
        if supply is not None:
            self.set_supply(supply)
        self._last_rx = -math.inf
        self._rx_baud: int | None = None
        self._t_caught = clock.now()  # every servo's physics is at least here (see _catch_up)
        # True while a packet waits for the bus (the pty server's reader): an idle tick's catch-up stops at
        # the end of its chunk and leaves the rest to the packet and the next tick, nothing dropped
        self.yield_to: Callable[[], bool] | None = None

    def servo(self, servo_id: int) -> EmulatedServo:
        for s in self.servos:
            if s.id == servo_id:
                return s
        raise KeyError(f"no emulated servo with ID {servo_id} (IDs: {[s.id for s in self.servos]})")

    def set_supply(self, config: SupplyConfig) -> None:
        """Every servo's supply from now on follows `config`, from its present supply as the rest value."""
        self._supplies = (
            {s.id: SupplyProfile(config, s.physics.state.voltage) for s in self.servos}
            if config.active
            else {}
        )
        for s in self.servos:
            prof = self._supplies.get(s.id)
            if prof is not None:
                prof.observe(self.clock.now(), bool(s.register("Torque Enable")))

    def supply(self, servo_id: int) -> SupplyProfile | None:
        """The supply profile of one servo (None without `[emulator.supply]`)."""
        return self._supplies.get(servo_id)

    def tick(self, now: float | None = None) -> None:
        """Bring every servo's physics up to `now` (the pty server calls this while idle, so that a packet
        never waits for a long catch-up integration), and on a LaggingClock on towards the host's time
        within the same budget, paying the lag back (sim_backend.catchup)."""
        now = self._catch_up(self.clock.now() if now is None else now, recover=True)
        self._run_delayed(now)
        self._bring(now)

    def _bring(self, t: float) -> None:
        for s in self.servos:
            if self._supplies:
                self._power(s, t)
            s.update(t)

    def _catch_up(self, now: float, packet: bool = False, recover: bool = False) -> float:
        """On a LaggingClock: every servo brought towards `now` in chunks until the host's time budget (a
        received `packet`'s, or an idle tick's) is spent; with `recover`, on past `now` towards the host's
        time (now + lag) while budget remains, the part reached taken off the lag. The time reached: now,
        later by what was recovered, or earlier with the rest dropped into the clock's lag. Otherwise
        `now`, the servos left to integrate it themselves."""
        clock = self.clock
        if not isinstance(clock, LaggingClock):
            return now
        goal = now + clock.lag if recover else now
        # _t_caught moves only when every servo is brought (a servo at another baud hears no packet)
        if goal - self._t_caught <= clock.chunk:
            clock.recover(goal - now)
            return goal
        start = clock.host.now()
        budget = clock.packet_budget if packet else clock.budget
        yield_to = None if packet else self.yield_to
        t = self._t_caught
        while t < goal:
            t = min(t + clock.chunk, goal)
            self._bring(t)
            if t < goal and yield_to is not None and yield_to():
                self._t_caught = t  # the packet's own catch-up goes on from here: nothing is dropped
                clock.recover(t - now)
                return t
            if t < goal and clock.host.now() - start > budget:
                # never back behind a servo already brought further by a reader outside the bus (the
                # emulator's Rerun monitor samples `true_state()`): the emulated time must not repeat
                t = max(t, *(s.brought_to for s in self.servos))
                break
        if t < now:
            clock.drop(now - t, armed=any(s.mem_get("Torque Enable") for s in self.servos))
        else:
            clock.recover(t - now)
        self._t_caught = t
        return t

    # ---- host -> servos ----------------------------------------------------------------------------------
    def receive(self, data: bytes, baud: int, t: float | None = None) -> None:
        """Bytes from the host, written at `baud`, finishing their write at `t` (default: now)."""
        now = self._catch_up(self.clock.now() if t is None else t, packet=True)
        self._run_delayed(now)
        self._out.request(now)  # a late reply held for the next request lands in this transaction
        if baud != self._rx_baud or (self.wire_timing and now - self._last_rx > INTER_BYTE_TIMEOUT):
            for p in self._parsers.values():
                p.expire()
            self._rx_baud = baud
        self._last_rx = now
        byte_time = BITS_PER_BYTE / baud if self.wire_timing else 0.0
        # A UART samples mid-bit: a few percent of rate error still frames (the e-manual's 1.0 baud table
        # accepts up to 3 %), so 57600 talks to a 1.0 servo at 2 Mbps / 35 = 57143.
        listeners = [s for s in self.servos if abs(s.baud - baud) <= 0.03 * s.baud]
        protocols = {s.listens_protocol for s in listeners}
        if not listeners:
            self.counters.unheard += 1
            return
        for proto in sorted(protocols):
            parser = self._parsers[proto]
            bad0, skip0 = parser.bad_frames, parser.skipped_bytes
            frames = parser.feed(data)
            self.counters.bad_frames += parser.bad_frames - bad0
            self.counters.garbage += parser.skipped_bytes - skip0
            hearing = [s for s in listeners if s.listens_protocol == proto]
            arrival = now + byte_time * len(data) if self.wire_timing else now
            for frame in frames:
                fault = self.faults.on_instruction(frame)
                if fault is None:
                    self._execute(frame, hearing, arrival, byte_time, baud)
                elif fault[0] == "drop":
                    self.counters.dropped += 1
                elif fault[0] == "corrupt":
                    self.counters.bad_frames += 1
                else:
                    self._delayed_seq += 1
                    item = (arrival + fault[1], self._delayed_seq, frame, hearing, byte_time, baud)
                    heapq.heappush(self._delayed, item)

    def _execute(
        self, frame: Frame, hearing: list[EmulatedServo], arrival: float, byte_time: float, baud: int
    ) -> None:
        """Every servo that hears `frame` (sent at `baud`) executes it at `arrival`; their replies go on the
        wire at that rate (a host that has moved to another rate by the time it reads them gets garbage)."""
        name = INSTRUCTION_NAMES.get(frame.instruction, f"0x{frame.instruction:02X}")
        self.counters.received[name] += 1
        replies: list[Reply] = []
        for s in hearing:
            if self._supplies and not self._power(s, arrival):
                continue
            s.packet_seen(arrival)
            r = s.process(frame)
            if self._supplies:
                self._supplies[s.id].observe(arrival, bool(s.register("Torque Enable")))
            if r is not None:
                replies.append(r)
        if replies:
            replies.sort(key=lambda r: r.order)
            self._queue(replies, arrival, byte_time, name, baud)

    def _run_delayed(self, now: float) -> None:
        while self._delayed and self._delayed[0][0] <= now:
            t, _, frame, hearing, byte_time, baud = heapq.heappop(self._delayed)
            self._execute(frame, hearing, t, byte_time, baud)

    def _power(self, s: EmulatedServo, t: float) -> bool:
        """Bring `s` to `t` and apply its supply profile; False while it is held in reset (brown-out)."""
        prof = self._supplies[s.id]
        s.update(t)
        prof.observe(t, bool(s.register("Torque Enable")))
        v = prof.voltage(t)
        if v != prof.applied:
            s.physics.set_supply_voltage(v)
            prof.applied = v
            s.update(t)  # the present registers (Present Input Voltage) at the new supply
        if v >= prof.config.brown_out_v:
            prof.in_reset = False
            return True
        if not prof.in_reset:
            prof.in_reset = True
            self.faults.brown_out(s.id)  # RAM to defaults: torque off, so the load and the sag are gone
            prof.observe(t, False)
        return False

    def _queue(self, replies: list[Reply], start: float, byte_time: float, name: str, baud: int) -> None:
        ready_prev = -math.inf
        for r in replies:
            data, extra, hold = self.faults.on_reply(r.servo_id, r.data)
            if self.wire_timing:
                start += r.return_delay
                end = start + byte_time * len(r.data)
                ready = end + self.latency
                start = end  # the next servo waits for this packet on the wire, sent or corrupted
            else:
                ready = start
            if data is None:
                continue
            self.counters.sent[name] += 1
            if hold:
                self._out.put(ready + extra, data, hold=True, baud=baud)
                continue
            ready = max(ready + extra, ready_prev)
            ready_prev = ready
            self._out.put(ready, data, baud=baud)

    # ---- servos -> host ----------------------------------------------------------------------------------
    def in_waiting(self, now: float | None = None) -> int:
        now = self.clock.now() if now is None else now
        self._run_delayed(now)
        return self._out.readable(now)

    def take(self, n: int, now: float | None = None, baud: int | None = None) -> bytes:
        """Up to `n` readable bytes (n < 0: all readable), as a host port at `baud` receives them: replies
        sent at another rate arrive garbled (sim_backend.outbox); None: as sent."""
        now = self.clock.now() if now is None else now
        self._run_delayed(now)
        return self._out.take(n, now, baud)

    def next_ready_time(self) -> float | None:
        """When something next happens on the bus by itself: a reply becomes readable, or a delayed
        instruction packet arrives (the pty server sleeps until then at most)."""
        ready = self._out.next_ready_time()
        if not self._delayed:
            return ready
        arrival = self._delayed[0][0]
        return arrival if ready is None else min(ready, arrival)

    def discard_readable(self, now: float | None = None) -> None:
        """The host flushed its input buffer: bytes already received are gone, bytes in flight are not
        (also in lock step: a late reply still arrives when its time comes, as on a real adapter)."""
        now = self.clock.now() if now is None else now
        self._run_delayed(now)
        self._out.discard_readable(now)


# ---- configuration ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class EmulatorConfig:
    """The `[emulator]` table: which servos, on what bus, with what plant, supply and faults.

    ids, protocol (1 or 2), baud [bit/s], latency_ms (the USB adapter's latency timer), wire_timing,
    return_delay_us (None: the servo's default), theta0 [rad] (angle at power-up); subtables `faults`
    (`FaultConfig`), `firmware` (`FirmwareParams`), `plant` (`PhysicsParams`: the TRUE motor, friction
    and load, independent of the controller's `[motor]` and `[model]`) and `supply` (`SupplyConfig`: sag
    while armed and brown-out; the rest value is `plant.motor.supply_voltage`). `arm` (`TwoLinkParams`,
    optional): the two servos of `ids` drive one coupled two-link arm (sim_backend.coupled), each with the
    motor and friction of `plant` (its load is then unused). `model`: the servo model every ID emulates
    (sim_backend.firmware_models; Protocol 2 only); `models`, if given, one per ID; `plants`, if given, one
    `PhysicsParams` per ID (servos of different models on one bus have different motors).
    """

    ids: tuple[int, ...] = (1,)
    protocol: int = field(default=2, metadata={"choices": (1, 2)})
    baud: int = field(default=57600, metadata={"lo": 1})
    latency_ms: float = field(default=1.0, metadata={"lo": 0.0, "unit": "ms"})
    wire_timing: bool = True
    return_delay_us: int | None = None  # None: the servo's default (500 us); else written to EEPROM
    faults: FaultConfig = field(default_factory=FaultConfig)
    firmware: FirmwareParams = field(default_factory=FirmwareParams)
    plant: PhysicsParams = field(default_factory=PhysicsParams)
    supply: SupplyConfig = field(default_factory=SupplyConfig)
    theta0: float = 0.0
    arm: TwoLinkParams | None = None
    chain: ChainParams | None = None  # any URDF serial chain, one servo per joint (sim_backend.chain)
    model: str = "MX-28(2.0)"
    models: tuple[str, ...] = ()
    plants: tuple[PhysicsParams, ...] = ()

    def model_of(self, k: int) -> FirmwareModel:
        """The firmware model of the k-th ID."""
        return firmware_model(self.models[k] if self.models else self.model)

    def __post_init__(self) -> None:
        if not self.ids:
            raise ValueError("ids: give at least one servo ID, e.g. ids = [1]")
        for name in (self.model, *self.models):
            try:
                firmware_model(name)
            except ValueError as exc:
                raise ValueError(f"model: {exc}") from None
        if self.models and len(self.models) != len(self.ids):
            raise ValueError(f"models: give one model per ID ({len(self.ids)}), got {len(self.models)}")
        if self.plants and len(self.plants) != len(self.ids):
            raise ValueError(f"plants: give one plant per ID ({len(self.ids)}), got {len(self.plants)}")
        if self.protocol == 1 and any(self.model_of(k).model_number != 30 for k in range(len(self.ids))):
            raise ValueError("protocol: only the MX-28 is emulated with 1.0 firmware; use protocol = 2")
        if self.arm is not None and len(self.ids) != 2:
            raise ValueError("ids: the coupled arm spans two servos: give ids = [shoulder, elbow]")
        if self.arm is not None and self.chain is not None:
            raise ValueError(
                "chain: give [emulator.arm] (the two-link closed form) or [emulator.chain], not both"
            )
        hi = 252 if self.protocol == 2 else 253
        for i in self.ids:
            if not 0 <= i <= hi:
                raise ValueError(f"ids: servo ID {i} is outside 0..{hi}")
        if len(set(self.ids)) != len(self.ids):
            raise ValueError(f"ids: duplicate servo IDs {list(self.ids)}")
        code = code_from_baud(self.protocol, self.baud)
        n = len(self.ids) if self.protocol == 2 else 0
        tops = [self.model_of(k).table["Baud Rate"].hi for k in range(n)]
        if code is None or any(code > top for top in tops):
            raise ValueError(
                f"baud: {self.baud} is not a Baud Rate of the {self.model} on protocol {self.protocol}; use "
                "e.g. 57600, 115200, 1000000, 2000000, 3000000, 4000000 (2.0 also 9600; 4500000 but on the "
                "XL330/XC330)"
            )
        if self.return_delay_us is not None and not 0 <= self.return_delay_us <= 508:
            raise ValueError("return_delay_us: use 0..508 (2 us steps)")


def build_bus(config: EmulatorConfig, clock: Clock, *, wire_timing: bool | None = None) -> EmulatedBus:
    """The bus for `config` on `clock` (every servo gets its own `ServoPhysics` of `config.plant`).

    `wire_timing` overrides the config (the embedded emulator of a virtual-time run wants lock step)."""
    t0 = clock.now()
    servos = []
    arm: CoupledArm | ChainPlant | None = None
    arm_plant = config.plants[0] if config.plants else config.plant
    if config.arm is not None:
        arm = CoupledArm(config.arm, arm_plant, t0, (config.theta0,) * 2)
    elif config.chain is not None:  # N joints: each its own motor and friction
        arm = ChainPlant(config.chain, config.plants or (config.plant,) * len(config.ids), t0, config.theta0)
    for k, i in enumerate(config.ids):
        plant = config.plants[k] if config.plants else config.plant
        physics = arm.joint(k) if arm is not None else ServoPhysics(plant, t0=t0, theta0=config.theta0)
        model = config.model_of(k) if config.protocol == 2 else None
        s = EmulatedServo(
            i, physics, clock, config.protocol, baud=config.baud, firmware=config.firmware, model=model
        )
        if config.return_delay_us is not None:
            s.poke("Return Delay Time", config.return_delay_us // 2)
        if arm is not None:
            arm.bind(k, s)  # joint k's duty comes from this servo's firmware, whoever's packet came
        servos.append(s)
    timing = config.wire_timing if wire_timing is None else wire_timing
    return EmulatedBus(
        servos,
        clock,
        wire_timing=timing,
        latency=config.latency_ms * 1e-3,
        faults=FaultInjector(config.faults),
        supply=config.supply,
    )
