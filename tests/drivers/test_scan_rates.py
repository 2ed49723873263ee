"""Issue 28: `scan` finds servos that sit at different baud rates on one bus.

A bench bus often holds a factory-new servo (57600 bps, the e-manual's Baud Rate 1) next to ones already
set up (1 Mbps, 3 Mbps). Each servo only hears bytes at its own rate (sim_backend: a servo at another rate
counts the packet as unheard), so a scan that stops at the first rate that answers lists only the servos
at that rate. `--all-bauds` (drivers.scan.scan(all_bauds=True)) must list every one, each at its own
rate; without it the scan stops early and says so (`tbg-hil scan` prints the rate it stopped at).

Planted by hand and seen failing (then restored): `if hits and not all_bauds:` -> `if hits:` in
drivers/scan.py `scan` (the scan stops at the first rate that answers): the three tests with all_bauds fail
(only ID 3 at 57600 listed)."""

from __future__ import annotations

import json
import sys

import pytest

from drivers.scan import SCAN_BAUDRATES, count_steps, scan
from hil.cli import main
from hil.clock import RealClock, VirtualClock
from sim_backend import EmulatedPortHandler
from sim_backend.physics import PhysicsParams, ServoPhysics
from sim_backend.servo import EmulatedServo
from sim_backend.transport import EmulatedBus
from tests.drivers.pty_thread import served

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs Linux ptys")

# (ID, baud rate): one factory-new servo, one at 1 Mbps, one at 3 Mbps, on one bus
MIXED = ((3, 57600), (5, 1_000_000), (9, 3_000_000))


def _mixed_bus(clock: VirtualClock | RealClock, wire_timing: bool = False) -> EmulatedBus:
    servos = [
        EmulatedServo(i, ServoPhysics(PhysicsParams(), t0=clock.now()), clock, protocol=2, baud=b)
        for i, b in MIXED
    ]
    return EmulatedBus(servos, clock, wire_timing=wire_timing, latency=1e-3)


def test_all_bauds_lists_every_servo_each_at_its_own_rate() -> None:
    bus = _mixed_bus(VirtualClock())
    steps: list[int] = []
    report = scan(EmulatedPortHandler(bus), all_bauds=True, progress=steps.append)
    got = sorted((f.servo_id, f.baudrate, f.protocol, f.model_number) for f in report.found)
    assert got == [(i, b, 2, 30) for i, b in MIXED]
    # every rate tried once, in the scan's order (common rates first), and no Protocol 1.0 sweep: 2.0 found
    assert report.bauds_tried == tuple((2, b) for b in SCAN_BAUDRATES)
    assert report.conflicts == ()
    assert sum(steps) == len(SCAN_BAUDRATES)  # one step per 2.0 rate (count_steps' unit)


def test_all_bauds_finds_the_servos_whatever_the_order_of_the_rates() -> None:
    """The 3 Mbps servo first in the list, the factory one last: the same three are found."""
    bus = _mixed_bus(VirtualClock())
    rates = (3_000_000, 115200, 1_000_000, 57600)
    report = scan(EmulatedPortHandler(bus), baudrates=rates, protocols=[2], all_bauds=True)
    assert [(f.servo_id, f.baudrate) for f in report.found] == [(9, 3_000_000), (5, 1_000_000), (3, 57600)]
    assert [b for _p, b in report.bauds_tried] == list(rates)


def test_without_all_bauds_the_scan_stops_at_the_first_rate_that_answers_and_counts_the_rest_done() -> None:
    bus = _mixed_bus(VirtualClock())
    steps: list[int] = []
    report = scan(EmulatedPortHandler(bus), progress=steps.append)
    assert [(f.servo_id, f.baudrate) for f in report.found] == [(3, 57600)]
    assert report.bauds_tried == ((2, 57600),)
    # the bar reaches its total: the rates left out are counted as done
    assert sum(steps) == count_steps(SCAN_BAUDRATES, [2, 1], range(253)) - 253 * len(SCAN_BAUDRATES)


@pytest.mark.realtime  # a pty served by a thread in real time: a loaded host decides it
@linux_only
def test_cli_scan_all_bauds_lists_both_rates_and_the_default_says_where_it_stopped(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """The real CLI on a pty (a thread of this process, real time, wire timing)."""
    args = ["--reply-margin-ms", "50", "--protocol", "2", "--baud", "57600,1000000,3000000"]
    with served(_mixed_bus(RealClock(), wire_timing=True)) as path:
        assert main(["scan", "--port", path, *args, "--all-bauds", "--json"]) == 0
        rows = json.loads(capsys.readouterr().out)
        assert main(["scan", "--port", path, *args]) == 0
        table = capsys.readouterr().out
    assert [(r["servo_id"], r["baudrate"]) for r in rows] == [(i, b) for i, b in MIXED]
    assert "(stopped at 57600 bps, the first rate that answered; --all-bauds tries the others)" in table
    listed = [line.split() for line in table.splitlines() if line.strip()[:1].isdigit()]
    assert [(int(r[0]), int(r[-1])) for r in listed] == [(3, 57600)]
