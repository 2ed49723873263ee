"""drivers.freshness: the wrap boundary of the Realtime Tick check, and `stale_watchdog`'s fresh READ of
Bus Watchdog (98) through dynamixel_sdk against the emulated MX-28(2.0).

Realtime Tick (120) is a 15-bit millisecond counter (0..32767, e-manual MX-28(2.0)). A step d between two
ticks is read modulo 32768 as the signed 15-bit difference: -16384 <= d <= 16383. So a step of 16383 ms
forward is fresh and one of 16384 is the same as 16384 back: a late reply. Bus Watchdog is 1 byte, signed:
-1 after a trip, 0 off, 1..127 armed (20 ms/LSB)."""

from __future__ import annotations

import pytest

from drivers.control_table import MX28_P2
from drivers.errors import CommTimeout, CorruptReply
from drivers.freshness import TickCheck, stale_watchdog
from tests.drivers.conftest import Rig, RigFactory

HALF = 32768 // 2  # 2**15 / 2: the signed 15-bit range is -16384..16383


def _signed_step(a: int, b: int) -> int:
    """b - a as a signed 15-bit number (written out here, not taken from drivers.freshness)."""
    d = (b - a) & 0x7FFF
    return d - 0x8000 if d & 0x4000 else d


@pytest.mark.parametrize("last", [0, 5000, 32767])
def test_half_the_tick_range_forward_is_read_as_a_step_back(last: int) -> None:
    for step, fresh in ((HALF - 1, True), (HALF, False), (HALF + 1, False), (32767, False), (1, True)):
        tick = (last + step) % 32768
        assert (_signed_step(last, tick) >= 0) is fresh  # the independent reading of the same step
        check = TickCheck()
        assert check.fresh(last)
        assert check.fresh(tick) is fresh, (last, step)


def _bus(rig: RigFactory) -> Rig:
    r = rig(torque_servo=False)
    r.clock.advance(1e-3)
    return r


@pytest.mark.parametrize("value", [-1, 0, 5])
def test_a_fresh_read_that_confirms_the_seen_watchdog_value_is_no_error(rig: RigFactory, value: int) -> None:
    r = _bus(rig)
    r.emu.servo(1).poke("Bus Watchdog", value)
    r.emu.counters.reset()
    assert stale_watchdog(r.bus, MX28_P2, 1, value) is None
    assert dict(r.emu.counters.received) == {"READ": 1}  # exactly one fresh READ, at address 98


def test_a_fresh_read_that_disagrees_makes_the_reply_stale(rig: RigFactory) -> None:
    r = _bus(rig)
    r.emu.servo(1).poke("Bus Watchdog", 5)  # armed 100 ms: the servo never tripped nor reset
    err = stale_watchdog(r.bus, MX28_P2, 1, -1)
    assert isinstance(err, CorruptReply)
    assert err.servo_id == 1
    assert "servo ID 1 to READ state (stale reply: Bus Watchdog -1, a fresh read says 5)" in str(err)
    err0 = stale_watchdog(r.bus, MX28_P2, 1, 0)
    assert isinstance(err0, CorruptReply) and "Bus Watchdog 0, a fresh read says 5" in str(err0)


@pytest.mark.parametrize(("fault", "error"), [("drop_next", CommTimeout), ("corrupt_next", CorruptReply)])
def test_a_lost_confirming_read_is_returned_not_retried(rig: RigFactory, fault: str, error: type) -> None:
    # At 1 kHz the confirmation gets one try: a retry would cost another reply timeout in the cycle.
    r = _bus(rig)
    r.emu.servo(1).poke("Bus Watchdog", -1)
    getattr(r.emu.faults, fault)(1)
    r.emu.counters.reset()
    err = stale_watchdog(r.bus, MX28_P2, 1, -1)
    assert isinstance(err, error)
    assert dict(r.emu.counters.received) == {"READ": 1}
