"""Whether a bus can carry the control loop: the wire time of one cycle's packets at a baud rate.

A cycle is what `TorqueServo` sends (drivers/servo.py): one READ of Realtime Tick .. Present Position
(16 bytes) for one servo, or a SYNC READ for N, and one un-acknowledged WRITE (SYNC WRITE) of Goal PWM.
Protocol 2.0 packet sizes (e-manual, Instruction and Status Packet: header FF FF FD 00, ID, LEN_L LEN_H,
instruction, parameters, CRC_L CRC_H; a status packet adds 0x55 and the error byte), 8N1 = 10 bits a byte:

- READ: 10 + 4 (address, length) = 14 B; its status 11 + 16 = 27 B per servo;
- SYNC READ: 14 + N (one ID each) B, then N status packets of 27 B;
- WRITE Goal PWM: 10 + 2 (address) + 2 (data) = 14 B; SYNC WRITE: 14 + 3 N (ID + 2 data bytes each).

At 57600 bps one servo's cycle is 55 B = 9.5 ms: a 1 kHz loop would overrun every deadline (issue 25 item
4: 3857 overruns in 222 cycles, then the tracking limit). Byte stuffing and the widened read every 100 ms
(67 B more per servo) are not counted: the refusal is for a rate the bus cannot carry at all.
"""

from __future__ import annotations

from dataclasses import dataclass

from drivers.servo import NARROW_LEN

BITS_PER_BYTE = 10  # 8N1
# MX-28(2.0) Baud Rate (8) values, ascending (e-manual)
STANDARD_BAUDS: tuple[int, ...] = (9600, 57600, 115200, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 4_500_000)
_HEAD = 10  # header 4, ID, length 2, instruction, CRC 2
_STATUS_HEAD = 11  # the same plus 0x55 and the error byte


def cycle_bytes(n_servos: int) -> int:
    """Bytes on the wire per control cycle for `n_servos` on one Protocol 2.0 bus (module docstring)."""
    if n_servos == 1:
        read = _HEAD + 4
        write = _HEAD + 2 + 2
    else:
        read = _HEAD + 4 + n_servos
        write = _HEAD + 4 + 3 * n_servos
    return read + n_servos * (_STATUS_HEAD + NARROW_LEN) + write


@dataclass(frozen=True, slots=True)
class WireBudget:
    """One cycle's wire time at `baud` against the loop period: `fits` when it is no longer than the period;
    `max_rate_hz` the fastest loop the bus carries; `min_baud` the slowest standard rate that carries
    `rate_hz` (None when none does)."""

    n_bytes: int
    baud: int
    rate_hz: float
    cycle_s: float
    max_rate_hz: float
    min_baud: int | None

    @property
    def fits(self) -> bool:
        return self.cycle_s <= 1.0 / self.rate_hz


def wire_budget(n_servos: int, baud: int, rate_hz: float) -> WireBudget:
    n = cycle_bytes(n_servos)
    cycle_s = n * BITS_PER_BYTE / baud
    need = n * BITS_PER_BYTE * rate_hz  # bit/s
    min_baud = next((b for b in STANDARD_BAUDS if b >= need), None)
    return WireBudget(n, baud, rate_hz, cycle_s, 1.0 / cycle_s, min_baud)
