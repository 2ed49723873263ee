"""The driver's port reads wait for bytes instead of spinning (drivers.ports.SerialPortHandler.readPort).

dynamixel-sdk's rxPacket calls readPort in a loop until the reply is whole or its packet timeout passes;
on a non-blocking port every pass returns at once, so the wait for a reply burned a whole core, one that
a real-time run on 2 cores shares with `tbg-hil emulate --config configs/omx.toml`. Real time on a pty
(`realtime` tier). The CPU check cannot fail falsely on a loaded machine (a waiting read uses next to no
CPU however busy the cores are); a spinning read fails it whenever it gets a fair share of a core."""

from __future__ import annotations

import os
import sys
import threading
import time
import tty

import pytest

from drivers.ports import SerialPortHandler

pytestmark = [
    pytest.mark.realtime,
    pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs Linux ptys"),
]


@pytest.fixture
def port():
    master, slave = os.openpty()
    tty.setraw(slave)
    handler = SerialPortHandler(os.ttyname(slave))
    assert handler.openPort() and handler.setBaudRate(1_000_000)
    try:
        yield handler, master
    finally:
        handler.closePort()
        os.close(master)
        os.close(slave)


def _sdk_wait(handler: SerialPortHandler, timeout_ms: float, want: int) -> bytes:
    """What rxPacket does: read until `want` bytes or the packet timeout."""
    handler.packet_start_time = handler.getCurrentTime()
    handler.packet_timeout = timeout_ms
    got = b""
    while len(got) < want and not handler.isPacketTimeout():
        got += handler.readPort(want - len(got))
    return got


def test_a_reply_that_never_comes_is_waited_for_without_spinning(port) -> None:
    handler, _master = port
    c0, w0 = time.thread_time(), time.perf_counter()
    assert _sdk_wait(handler, 50.0, 4) == b""
    cpu, wall = time.thread_time() - c0, time.perf_counter() - w0
    assert wall >= 0.05  # the timeout was waited out
    assert cpu < 0.25 * wall, (cpu, wall)  # a spin takes about all of it


def test_bytes_that_arrive_during_the_wait_are_taken_at_once(port) -> None:
    handler, master = port
    sent = []

    def later() -> None:
        time.sleep(0.01)
        sent.append(time.perf_counter())
        os.write(master, b"\xff\xff\xfd\x00")

    threading.Thread(target=later).start()
    got = _sdk_wait(handler, 500.0, 4)
    late = time.perf_counter() - sent[0]
    assert got == b"\xff\xff\xfd\x00"
    assert late < 0.1  # taken when they came, not at the end of a long wait (500 ms timeout)
