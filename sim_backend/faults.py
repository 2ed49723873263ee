"""Seeded fault injection for the emulated bus: what goes wrong on a real Dynamixel bus, on demand.

Two ways in, one mechanism: configured probabilities (`FaultConfig`, e.g. `[emulator.faults]` in TOML) drawn
from a seeded `random.Random`, and one-shot programmatic faults for tests (`drop_next(k)`, ...). Reply
faults act on each status packet as the bus queues it, instruction faults on each instruction packet the
host writes, before any servo sees it; the others act on the bus or a servo at once.

Status packets (servo -> host):
- drop a reply: the status packet never reaches the host (host sees a timeout);
- corrupt a byte: one byte of the reply XOR a random non-zero mask (host sees a bad CRC);
- delay a reply: the reply becomes readable `delay_ms` later. How a late reply meets the host depends on
  `late_replies`: "on_time" (default) makes it readable when its time comes on the clock; the port's
  flush (the SDK's `clearPort` before every packet) discards only bytes already readable, as a USB
  adapter's does, so in lock step (transactions take no virtual time) the late reply is seen only by a
  host that reads without flushing first. "next_request" holds it until the first request the host
  writes at or after that time and makes it readable right after that request, ahead of the request's
  own reply: the late reply lands inside the next transaction, as one on a real bus does, so a host that
  flushes first but does not check the reply's ID, length and instruction takes it as fresh;
- mute a servo: it still executes instructions but never answers (a broken TX line).

Instruction packets (host -> servos), optionally only those of one instruction (e.g. "WRITE") and/or
those that read or write a given address (e.g. 64, Torque Enable; 100, Goal PWM):
- drop: no servo hears the packet (lost on the wire or in the adapter): not executed, not answered;
- corrupt: a byte of the packet is damaged; the servos' CRC/checksum check fails (a single damaged byte
  always fails CRC-16 and the 1.0 checksum), so they count a bad frame and neither execute nor answer it;
- delay: the servos receive the packet `seconds` later (a host or USB stall) and execute and answer it
  then; the Bus Watchdog sees it then too.

Others:
- raise a hardware error: latch Hardware Error Status bits now (torque off, alert bit);
- brown-out: the servo resets: RAM to defaults (torque off), EEPROM kept;
- close the port: the host's next read or write raises `serial.SerialException`.
"""

from __future__ import annotations

import random
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

from sim_backend.instructions import (
    BULK_READ,
    BULK_WRITE,
    INSTRUCTION_NAMES,
    READ,
    REG_WRITE,
    SYNC_READ,
    SYNC_WRITE,
    WRITE,
)
from sim_backend.protocol import Frame


class FaultTarget(Protocol):
    """What the injector needs of a servo on the bus (sim_backend.servo.EmulatedServo)."""

    @property
    def id(self) -> int: ...

    def raise_hardware_error(self, bits: int) -> None: ...

    def brown_out(self) -> None: ...


_CODES = {name: code for code, name in INSTRUCTION_NAMES.items()}
# An instruction filter: a code (0x03), a name ("WRITE"), several of them, or None for any instruction.
Instructions = int | str | Iterable[int | str] | None
LATE_REPLY_MODES = ("on_time", "next_request")
_P = {"lo": 0.0, "hi": 1.0}


@dataclass(frozen=True)
class FaultConfig:
    """`[emulator.faults]`: probabilities per packet, a seed, and servos muted from the start.

    drop_reply, corrupt_byte, delay_reply: per status packet; drop_instruction, corrupt_instruction,
    delay_instruction: per instruction packet the host writes (every instruction; the programmatic
    `drop_instructions(...)` etc. can pick one instruction or address). delay_ms [ms] is the delay of
    both kinds; late_replies says how a delayed reply meets the host (module docstring).
    """

    seed: int = 0
    drop_reply: float = field(default=0.0, metadata=_P)
    corrupt_byte: float = field(default=0.0, metadata=_P)
    delay_reply: float = field(default=0.0, metadata=_P)
    delay_ms: float = field(default=5.0, metadata={"lo": 0.0, "unit": "ms"})
    late_replies: str = field(default="on_time", metadata={"choices": LATE_REPLY_MODES})
    drop_instruction: float = field(default=0.0, metadata=_P)
    corrupt_instruction: float = field(default=0.0, metadata=_P)
    delay_instruction: float = field(default=0.0, metadata=_P)
    mute_ids: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        if self.late_replies not in LATE_REPLY_MODES:
            raise ValueError(f"late_replies: use one of {', '.join(LATE_REPLY_MODES)}")


def touched_ranges(frame: Frame) -> list[tuple[int, int]]:
    """The (address, length) ranges of the control table an instruction packet reads or writes; [] for
    instructions without an address (PING, ACTION, REBOOT, ...). e-manual Protocol 2.0 / 1.0, per
    instruction: READ (addr, len), WRITE/REG_WRITE (addr, data), SYNC (addr, len, ...), BULK (per ID)."""
    p, inst = frame.params, frame.instruction
    if frame.protocol == 2:
        if len(p) < 2:
            return []
        addr = p[0] | p[1] << 8
        if inst in (READ, SYNC_READ, SYNC_WRITE):
            return [(addr, p[2] | p[3] << 8)] if len(p) >= 4 else []
        if inst in (WRITE, REG_WRITE):
            return [(addr, len(p) - 2)]
        out = []
        k = 0
        while inst in (BULK_READ, BULK_WRITE) and k + 5 <= len(p):
            n = p[k + 3] | p[k + 4] << 8
            out.append((p[k + 1] | p[k + 2] << 8, n))
            k += 5 + (n if inst == BULK_WRITE else 0)
        return out
    if not p:
        return []
    if inst in (READ, SYNC_WRITE):
        return [(p[0], p[1])] if len(p) >= 2 else []
    if inst in (WRITE, REG_WRITE):
        return [(p[0], len(p) - 1)]
    if inst == BULK_READ:  # 0x00, then (length, id, address) per servo
        return [(p[k + 2], p[k]) for k in range(1, len(p) - 2, 3)]
    return []


class _Rule:
    """A one-shot instruction fault armed for the next `left` matching packets."""

    __slots__ = ("address", "instruction", "kind", "left", "seconds")

    def __init__(
        self, kind: str, k: int, instruction: frozenset[int] | None, address: int | None, s: float
    ) -> None:
        self.kind, self.left, self.instruction, self.address, self.seconds = kind, k, instruction, address, s

    def matches(self, frame: Frame) -> bool:
        if self.instruction is not None and frame.instruction not in self.instruction:
            return False
        if self.address is None:
            return True
        a = self.address
        return any(lo <= a < lo + n for lo, n in touched_ranges(frame))


def _codes(instruction: Instructions) -> frozenset[int] | None:
    """None (any instruction), or the codes of one instruction or several, given by code or name."""
    if instruction is None:
        return None
    items = [instruction] if isinstance(instruction, int | str) else list(instruction)
    codes = set()
    for item in items:
        if isinstance(item, int):
            codes.add(item)
        elif item.upper() in _CODES:
            codes.add(_CODES[item.upper()])
        else:
            raise ValueError(f"instruction {item!r}: use one of {', '.join(_CODES)}")
    return frozenset(codes)


class FaultInjector:
    """Applies `FaultConfig` and one-shot faults; the bus's servos are attached by `EmulatedBus` (`attach`):
    the injector holds the servos it may fault, not the bus.

    `late_replies` (from the config, may be changed) is how a delayed reply meets the host when
    `delay_next` is not told otherwise. `injected` counts what was done, by kind."""

    def __init__(self, config: FaultConfig | None = None) -> None:
        self.config = config or FaultConfig()
        self._rng = random.Random(self.config.seed)
        self._drop = 0
        self._corrupt = 0
        self._delay: list[tuple[float, str | None]] = []
        self._rules: list[_Rule] = []
        self.muted: set[int] = set(self.config.mute_ids)
        self.late_replies = self.config.late_replies
        self.port_closed = False
        self._servos: Sequence[FaultTarget] = ()
        self.injected: dict[str, int] = dict.fromkeys(
            (
                "drop",
                "corrupt",
                "delay",
                "mute",
                "drop_instruction",
                "corrupt_instruction",
                "delay_instruction",
            ),
            0,
        )

    # ---- programmatic, for tests --------------------------------------------------------------------------
    def drop_next(self, k: int = 1) -> None:
        """Drop the next k status packets."""
        self._drop += k

    def corrupt_next(self, k: int = 1) -> None:
        """Damage one byte of each of the next k status packets."""
        self._corrupt += k

    def delay_next(self, k: int = 1, seconds: float | None = None, *, late: str | None = None) -> None:
        """Delay the next k status packets by `seconds` (default: the config's delay_ms); `late` is
        "on_time" or "next_request" (module docstring), default `self.late_replies`."""
        if late is not None and late not in LATE_REPLY_MODES:
            raise ValueError(f"late={late!r}: use one of {', '.join(LATE_REPLY_MODES)}")
        d = self.config.delay_ms * 1e-3 if seconds is None else seconds
        self._delay.extend([(d, late)] * k)

    def drop_instructions(
        self, k: int = 1, *, instruction: Instructions = None, address: int | None = None
    ) -> None:
        """No servo hears the next k instruction packets that are `instruction` (a code or a name such as
        "WRITE", or several, e.g. ("WRITE", "SYNC_WRITE"); None: any) and read or write `address` (None:
        any)."""
        self._arm("drop", k, instruction, address, 0.0)

    def corrupt_instructions(
        self, k: int = 1, *, instruction: Instructions = None, address: int | None = None
    ) -> None:
        """The next k matching instruction packets arrive damaged: bad frames, not executed or answered."""
        self._arm("corrupt", k, instruction, address, 0.0)

    def delay_instructions(
        self,
        k: int = 1,
        seconds: float | None = None,
        *,
        instruction: Instructions = None,
        address: int | None = None,
    ) -> None:
        """The servos receive the next k matching instruction packets `seconds` late (default delay_ms)."""
        d = self.config.delay_ms * 1e-3 if seconds is None else seconds
        if not d >= 0.0:
            raise ValueError(f"seconds={seconds!r}: use a delay >= 0")
        self._arm("delay", k, instruction, address, d)

    def pending_instruction_faults(self) -> int:
        """How many armed one-shot instruction faults have not met their packet yet."""
        return sum(r.left for r in self._rules)

    def _arm(self, kind: str, k: int, instruction: Instructions, address: int | None, s: float) -> None:
        if k < 1:
            raise ValueError(f"k={k}: arm at least one packet")
        self._rules.append(_Rule(kind, k, _codes(instruction), address, s))

    def mute(self, servo_id: int, on: bool = True) -> None:
        if on:
            self.muted.add(servo_id)
        else:
            self.muted.discard(servo_id)

    def attach(self, servos: Sequence[FaultTarget]) -> None:
        """The servos `raise_hardware_error` and `brown_out` act on (the bus's own list, kept live)."""
        self._servos = servos

    def _servo(self, servo_id: int) -> FaultTarget:
        for s in self._servos:
            if s.id == servo_id:
                return s
        raise KeyError(f"no emulated servo with ID {servo_id} (IDs: {[s.id for s in self._servos]})")

    def raise_hardware_error(self, servo_id: int, bits: int) -> None:
        self._servo(servo_id).raise_hardware_error(bits)

    def brown_out(self, servo_id: int) -> None:
        self._servo(servo_id).brown_out()

    def close_port(self) -> None:
        self.port_closed = True

    # ---- applied by the bus to every instruction packet ---------------------------------------------------
    def on_instruction(self, frame: Frame) -> tuple[str, float] | None:
        """None (deliver the packet), or ("drop" | "corrupt" | "delay", delay [s]) for one packet: the
        first armed rule that matches, else the configured probabilities."""
        for rule in self._rules:
            if rule.matches(frame):
                rule.left -= 1
                if rule.left == 0:
                    self._rules.remove(rule)
                return self._count(rule.kind, rule.seconds)
        cfg = self.config
        r = self._rng
        if cfg.drop_instruction and r.random() < cfg.drop_instruction:
            return self._count("drop", 0.0)
        if cfg.corrupt_instruction and r.random() < cfg.corrupt_instruction:
            return self._count("corrupt", 0.0)
        if cfg.delay_instruction and r.random() < cfg.delay_instruction:
            return self._count("delay", cfg.delay_ms * 1e-3)
        return None

    def _count(self, kind: str, seconds: float) -> tuple[str, float]:
        self.injected[kind + "_instruction"] += 1
        return kind, seconds

    # ---- applied by the bus to every status packet --------------------------------------------------------
    def on_reply(self, servo_id: int, data: bytes) -> tuple[bytes | None, float, bool]:
        """(the bytes to send or None, extra delay [s], whether a late reply waits for the next request)
        for one status packet."""
        cfg = self.config
        if servo_id in self.muted:
            self.injected["mute"] += 1
            return None, 0.0, False
        r = self._rng
        if self._drop > 0 or (cfg.drop_reply and r.random() < cfg.drop_reply):
            self._drop = max(0, self._drop - 1)
            self.injected["drop"] += 1
            return None, 0.0, False
        if self._corrupt > 0 or (cfg.corrupt_byte and r.random() < cfg.corrupt_byte):
            self._corrupt = max(0, self._corrupt - 1)
            self.injected["corrupt"] += 1
            buf = bytearray(data)
            buf[r.randrange(len(buf))] ^= r.randrange(1, 256)
            data = bytes(buf)
        delay, late = 0.0, None
        if self._delay:
            delay, late = self._delay.pop(0)
        elif cfg.delay_reply and r.random() < cfg.delay_reply:
            delay = cfg.delay_ms * 1e-3
        if delay:
            self.injected["delay"] += 1
        hold = delay > 0.0 and (late or self.late_replies) == "next_request"
        return data, delay, hold
