"""Emulator throughput: READ transactions per second through dynamixel_sdk in-process (lock step), and the
cost of the emulated physics + firmware per emulated millisecond in each operating mode.

Run: /work/venv/bin/python benchmarks/bench_emulator.py
"""

from __future__ import annotations

import time

from dynamixel_sdk import COMM_SUCCESS, GroupSyncRead, GroupSyncWrite, PacketHandler

from hil.clock import VirtualClock
from sim_backend.transport import EmulatedPortHandler, EmulatorConfig, build_bus


def _rig(ids: tuple[int, ...] = (1,)) -> tuple[VirtualClock, object, EmulatedPortHandler, object]:
    clock = VirtualClock()
    bus = build_bus(EmulatorConfig(ids=ids, baud=4_000_000), clock, wire_timing=False)
    port = EmulatedPortHandler(bus)
    port.openPort()
    port.setBaudRate(4_000_000)
    return clock, bus, port, PacketHandler(2.0)


def bench_reads(n: int = 20_000) -> float:
    _, _, port, ph = _rig()
    t0 = time.perf_counter()
    for _ in range(n):
        _, result, _ = ph.readTxRx(port, 1, 124, 12)
    dt = time.perf_counter() - t0
    assert result == COMM_SUCCESS
    return n / dt


def bench_cycle(n: int = 5_000, ids: tuple[int, ...] = (1,)) -> float:
    """One 1 kHz control cycle: sync read 124..135, sync write Goal PWM, 1 ms of physics (PWM mode)."""
    clock, _, port, ph = _rig(ids)
    for i in ids:
        ph.write1ByteTxRx(port, i, 11, 16)
        ph.write2ByteTxRx(port, i, 100, 0)
        ph.write1ByteTxRx(port, i, 64, 1)
    sr = GroupSyncRead(port, ph, 124, 12)
    for i in ids:
        sr.addParam(i)
    sw = GroupSyncWrite(port, ph, 100, 2)
    t0 = time.perf_counter()
    for k in range(n):
        assert sr.txRxPacket() == COMM_SUCCESS
        sw.clearParam()
        for i in ids:
            sw.addParam(i, [(k % 200) & 0xFF, 0])
        sw.txPacket()
        clock.advance(1e-3)
    return (time.perf_counter() - t0) / n * 1e6


def bench_physics(mode: int, seconds: float = 2.0) -> float:
    """Microseconds of CPU per emulated millisecond for one servo in `mode` (0 = torque off)."""
    clock, bus, port, ph = _rig()
    if mode:
        ph.write1ByteTxRx(port, 1, 11, mode)
        ph.write2ByteTxRx(port, 1, 100, 300 if mode == 16 else 885)
        ph.write4ByteTxRx(port, 1, 116, 1024)
        ph.write4ByteTxRx(port, 1, 104, 50)
        ph.write1ByteTxRx(port, 1, 64, 1)
    servo = bus.servo(1)  # type: ignore[attr-defined]
    n = round(seconds * 1000)
    t0 = time.perf_counter()
    for _ in range(n):
        clock.advance(1e-3)
        servo.update(clock.now())
    return (time.perf_counter() - t0) / n * 1e6


def main() -> None:
    rate = bench_reads()
    print(f"READ 12 bytes (readTxRx), in-process lock step: {rate:,.0f} transactions/s (target >= 10,000)")
    print(f"1 kHz cycle, 1 servo (sync read + sync write + 1 ms physics): {bench_cycle():.0f} us/cycle")
    print(f"1 kHz cycle, 2 servos: {bench_cycle(ids=(1, 2)):.0f} us/cycle")
    for mode, name in (
        (0, "torque off"),
        (16, "PWM mode, held duty"),
        (3, "position mode"),
        (1, "velocity mode"),
    ):
        print(f"physics + firmware per emulated ms, {name}: {bench_physics(mode):.1f} us")


if __name__ == "__main__":
    main()
