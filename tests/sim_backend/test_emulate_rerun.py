"""`tbg-hil emulate --rerun`: the emulated servo's true state beside its present-value registers.

The subprocess test drives the real CLI through the stock dynamixel_sdk over the pty and reads the .rrd
back with rerun's reader; the in-process test runs the same monitor on virtual time, where the sampling
grid and the bus traffic are exact.
"""

from __future__ import annotations

import select
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
from dynamixel_sdk import COMM_SUCCESS, PacketHandler, PortHandler

from hil.clock import VirtualClock
from hil.telemetry.emulator_view import FIELDS, PLOTS, BusMonitor, entity
from hil.telemetry.offline import open_rerun, rerun_spec
from hil.telemetry.rerun_sink import read_rrd_scalars
from sim_backend.physics import RAD_PER_TICK, RAD_S_PER_VELOCITY_UNIT
from sim_backend.transport import EmulatedPortHandler, EmulatorConfig, build_bus

GOAL_PWM = 300
# Protocol 2.0 addresses (e-manual MX-28(2.0) control table)
OPERATING_MODE, TORQUE_ENABLE, BUS_WATCHDOG, GOAL_PWM_ADDR, PRESENT_POSITION = 11, 64, 98, 100, 132


def s32(v: int) -> int:
    return v - (1 << 32) if v & 0x80000000 else v


def _series(rrd: Path, servo_id: int = 1) -> dict[str, np.ndarray]:
    """Every field of FIELDS as a column, checking that all plots share one time index."""
    got = read_rrd_scalars(rrd)
    out: dict[str, np.ndarray] = {}
    t0 = None
    for plot in PLOTS:
        t, v = got[entity(servo_id, plot.name)]
        assert v.shape == (len(t), len(plot.fields)) and len(t) > 0
        if t0 is None:
            t0 = t
            out["t"] = t
        np.testing.assert_array_equal(t, t0)
        for k, f in enumerate(plot.fields):
            out[FIELDS[f]] = v[:, k]
    return out


def _assert_registers_agree_with_truth(s: dict[str, np.ndarray]) -> None:
    """What the bus reports is the true state, quantized as the e-manual's units say."""
    assert np.all(np.abs(s["theta"] - s["present_position"]) <= RAD_PER_TICK / 2 + 1e-9)
    # Present Velocity truncates toward zero: never more than the truth, less than one unit below it.
    assert np.all(np.abs(s["present_velocity"]) <= np.abs(s["omega"]) + 1e-12)
    assert np.all(np.abs(s["omega"] - s["present_velocity"]) < RAD_S_PER_VELOCITY_UNIT)
    assert np.all(np.abs(s["duty"] - s["present_pwm"]) <= 0.5 / 885 + 1e-12)
    assert np.all(np.abs(s["temperature"] - s["present_temperature"]) <= 0.5 + 1e-9)
    assert np.all(np.abs(s["voltage"] - s["present_voltage"]) <= 0.05 + 1e-9)


def _pwm_drive(ph: PacketHandler, port: object, tries: int = 1) -> None:
    # Goal PWM after the mode (writing the mode resets it to PWM Limit) and before torque on. Over a pty
    # an emulator process on a busy host may miss the SDK's stock reply timeout: the (idempotent) writes
    # are tried up to `tries` times, so that the test judges the monitor, not the host's scheduling.
    for write, addr, value in (
        (ph.write1ByteTxRx, OPERATING_MODE, 16),
        (ph.write2ByteTxRx, GOAL_PWM_ADDR, GOAL_PWM),
        (ph.write1ByteTxRx, TORQUE_ENABLE, 1),
    ):
        results = []
        for _ in range(tries):
            results.append(write(port, 1, addr, value)[0])
            if results[-1] == COMM_SUCCESS:
                break
        assert results[-1] == COMM_SUCCESS, results


def test_emulate_saves_true_state_beside_the_registers(tmp_path: Path) -> None:
    rrd = tmp_path / "emu.rrd"
    proc = subprocess.Popen(
        [sys.executable, "-m", "hil", "emulate", "--baud", "1000000", "--rerun", f"save={rrd}"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 20.0)
        assert ready, "tbg-hil emulate printed no device path"
        path = proc.stdout.readline().strip()  # type: ignore[union-attr]
        port = PortHandler(path)
        assert port.openPort() and port.setBaudRate(1_000_000)
        ph = PacketHandler(2.0)
        _pwm_drive(ph, port, tries=20)
        # The host polls as a control loop would (the monitor must not care) until the servo reports
        # the pendulum 0.1 rad from where it started; the cap is a hang guard, not a time bound.
        positions = []
        for _ in range(20000):
            pos, result, _ = ph.read4ByteTxRx(port, 1, PRESENT_POSITION)
            if result == COMM_SUCCESS:
                positions.append(s32(pos) * RAD_PER_TICK)
                if abs(positions[-1] - positions[0]) > 0.1:
                    break
        port.closePort()
        assert positions and abs(positions[-1] - positions[0]) > 0.1
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    s = _series(rrd)
    # The sampling grid is checked exactly on virtual time below; here, in real time, only its order.
    assert np.all(np.diff(s["t"]) > 0)
    _assert_registers_agree_with_truth(s)
    on = s["torque_enable"] == 1.0
    assert on.any() and not on[0]  # the plots show the host switching the torque on
    np.testing.assert_allclose(s["duty"][on], GOAL_PWM / 885)
    assert np.ptp(s["theta"][on]) > 0.05  # and the pendulum moving under it


def test_monitor_is_off_the_protocol_and_shows_a_watchdog_trip(tmp_path: Path) -> None:
    clock = VirtualClock()
    bus = build_bus(EmulatorConfig(baud=1_000_000), clock, wire_timing=False)
    port = EmulatedPortHandler(bus)
    assert port.openPort() and port.setBaudRate(1_000_000)
    ph = PacketHandler(2.0)
    rrd = tmp_path / "virt.rrd"
    sink = open_rerun(rerun_spec(f"save={rrd}"), "test-emulate")
    monitor = BusMonitor(bus, sink.rec)
    assert ph.write1ByteTxRx(port, 1, BUS_WATCHDOG, 5)[0] == COMM_SUCCESS  # 100 ms
    _pwm_drive(ph, port)
    sent_by_host = 4
    for k in range(1000):  # 1 s at 1 kHz; the host goes silent after 0.5 s
        clock.advance(1e-3)
        if k < 500:
            assert ph.read4ByteTxRx(port, 1, PRESENT_POSITION)[1] == COMM_SUCCESS
            sent_by_host += 1
        bus.tick()
        monitor.poll()
    monitor.close()
    sink.close()
    assert sum(bus.counters.received.values()) == sent_by_host  # the monitor sent no packet
    s = _series(rrd)
    # on virtual time the grid is exact: 1 ms, 2 ms, ... polls give a sample every 20 ms, plus the last
    np.testing.assert_allclose(np.diff(s["t"][:-1]), 0.02, atol=1e-9)
    assert len(s["t"]) == 50 + 1
    _assert_registers_agree_with_truth(s)
    # Sampling does not restart the Bus Watchdog: 100 ms after the host's last packet the output stops.
    tripped = s["watchdog_tripped"] == 1.0
    first = s["t"][np.argmax(tripped)]
    assert tripped.any() and 0.6 <= first <= 0.6 + 0.02 + 1e-9
    assert np.all(s["duty"][tripped] == 0.0) and np.all(s["duty"][(s["t"] > 0.01) & (s["t"] < 0.59)] > 0)


def test_protocol1_registers_decode_as_a_1_0_host_reads_them(tmp_path: Path) -> None:
    clock = VirtualClock()
    bus = build_bus(EmulatorConfig(protocol=1, baud=1_000_000), clock, wire_timing=False)
    port = EmulatedPortHandler(bus)
    assert port.openPort() and port.setBaudRate(1_000_000)
    ph = PacketHandler(1.0)
    # wheel mode (CW = CCW Angle Limit = 0), Moving Speed 300 counter-clockwise, torque on (MX-28(1.0))
    for addr, value in ((6, 0), (8, 0), (32, 300)):
        assert ph.write2ByteTxRx(port, 1, addr, value)[0] == COMM_SUCCESS
    assert ph.write1ByteTxRx(port, 1, 24, 1)[0] == COMM_SUCCESS
    rrd = tmp_path / "p1.rrd"
    sink = open_rerun(rerun_spec(f"save={rrd}"), "test-emulate-p1")
    monitor = BusMonitor(bus, sink.rec)
    for _ in range(1500):
        clock.advance(1e-3)
        bus.tick()
        monitor.poll()
    monitor.close()
    sink.close()
    s = _series(rrd)
    # 1.0 wraps Present Position into one turn (0..4095)
    wrapped = np.mod(s["theta"], 2 * np.pi)
    gap = np.abs(wrapped - s["present_position"])
    assert np.all(np.minimum(gap, 2 * np.pi - gap) <= RAD_PER_TICK / 2 + 1e-9)
    unit = 0.114 * 2 * np.pi / 60  # Present Speed (38), sign-magnitude, rounded
    assert np.all(np.abs(s["omega"] - s["present_velocity"]) <= unit / 2 + 1e-9)
    assert np.max(np.abs(s["omega"])) > 1.0 and np.all(np.isnan(s["present_pwm"]))  # 1.0 has no Present PWM
