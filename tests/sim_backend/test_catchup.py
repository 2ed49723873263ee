"""The bounded catch-up of an emulated bus on a `LaggingClock` (sim_backend.catchup), in injected time.

A host clock whose every reading costs `cost` seconds stands for a machine on which integrating is slow:
the catch-up looks at it once per chunk, so the budget is spent after a number of chunks known here.
- a backlog of 10 s is not integrated in one transaction: the packet is answered after at most
  budget / cost + 1 chunks of emulated time, the rest of the backlog is the clock's lag, counted once;
- a bus that keeps up (gaps shorter than a chunk, or a reading that costs nothing) is the unbounded bus:
  the same trajectory to the bit, lag 0."""

from __future__ import annotations

import itertools
import math

import pytest
from dynamixel_sdk import PacketHandler

from hil.clock import VirtualClock
from sim_backend.catchup import LaggingClock
from sim_backend.transport import EmulatedPortHandler, EmulatorConfig, build_bus

BAUD = 3_000_000
GOAL_PWM, TORQUE_ENABLE, OPERATING_MODE, PRESENT_POSITION = 100, 64, 11, 132


class CostlyClock:
    """Host time that advances by `cost` at every reading (and by `advance`)."""

    def __init__(self, cost: float) -> None:
        self.t, self.cost = 0.0, cost

    def now(self) -> float:
        self.t += self.cost
        return self.t

    def advance(self, dt: float) -> None:
        self.t += dt


def _bus(clock):
    bus = build_bus(EmulatorConfig(ids=(1,), baud=BAUD, theta0=0.3), clock, wire_timing=False)
    port = EmulatedPortHandler(bus)
    assert port.openPort() and port.setBaudRate(BAUD)
    ph = PacketHandler(2.0)
    assert ph.write1ByteTxRx(port, 1, OPERATING_MODE, 16)[1] == 0  # PWM mode
    assert ph.write1ByteTxRx(port, 1, TORQUE_ENABLE, 1)[1] == 0
    assert ph.write2ByteTxRx(port, 1, GOAL_PWM, 300)[1] == 0  # the pendulum swings up: real motion
    return bus, port, ph


def test_a_backlog_is_not_caught_up_in_one_transaction_but_dropped_into_the_lag() -> None:
    cost, budget, chunk = 1e-3, 0.02, 0.005
    host = CostlyClock(cost)
    clock = LaggingClock(host, budget=budget, chunk=chunk)
    bus, port, ph = _bus(clock)
    servo = bus.servo(1)
    t_before = servo.physics.state.t
    host.advance(10.0)  # a 10 s backlog (a plant that cost more than real time for a while)
    _, result, _ = ph.read4ByteTxRx(port, 1, PRESENT_POSITION)
    assert result == 0  # answered
    covered = servo.physics.state.t - t_before
    # one reading per chunk: the budget is spent after budget / cost chunks, the last one finished
    max_chunks = math.ceil(budget / cost) + 1
    assert chunk <= covered <= max_chunks * chunk + 1e-9, covered
    assert clock.cut_short == 1 and clock.armed_cut_short == 1  # torque was on: the lag changed the run
    assert clock.since_mark == (clock.armed_lag, 1)
    # the backlog, less what was integrated, is the lag (the host's time spent meanwhile is not)
    assert 10.0 - max_chunks * chunk - 1e-9 <= clock.lag <= 10.0
    # the emulated time goes on from where the catch-up stopped: not 10 s later, and never backwards
    t1 = clock.now()
    assert t_before + covered <= t1 < t_before + covered + 1.0
    _, result, _ = ph.read4ByteTxRx(port, 1, PRESENT_POSITION)
    assert result == 0 and servo.physics.state.t >= t1 and clock.cut_short == 1


def test_a_bus_that_keeps_up_is_the_unbounded_bus() -> None:
    plain, lagging = VirtualClock(), VirtualClock()
    clock = LaggingClock(lagging, budget=0.02, chunk=0.005)
    (bus_a, port_a, ph_a), (bus_b, port_b, ph_b) = _bus(plain), _bus(clock)
    gaps = [1e-3] * 200 + [0.05, 1e-3, 0.2, 3e-3]  # longer gaps are caught up in chunks (free readings)
    for gap in gaps:
        plain.advance(gap)
        lagging.advance(gap)
        a = ph_a.read4ByteTxRx(port_a, 1, PRESENT_POSITION)
        b = ph_b.read4ByteTxRx(port_b, 1, PRESENT_POSITION)
        assert a == b
    sa, sb = bus_a.servo(1).physics.state, bus_b.servo(1).physics.state
    assert (sb.t, sb.theta, sb.omega) == pytest.approx((sa.t, sa.theta, sa.omega), abs=1e-12)
    assert abs(sa.theta - 0.3) > 0.1  # it moved
    assert clock.lag == 0.0 and clock.cut_short == 0


def test_a_backlog_with_every_torque_off_is_lag_but_not_a_run_s_lag() -> None:
    host = CostlyClock(1e-3)
    clock = LaggingClock(host, budget=0.02, chunk=0.005)
    _, port, ph = _bus(clock)
    assert ph.write1ByteTxRx(port, 1, TORQUE_ENABLE, 0)[1] == 0
    clock.mark()
    host.advance(10.0)  # the client idles (plans, imports) with the servo unpowered
    assert ph.read4ByteTxRx(port, 1, PRESENT_POSITION)[1] == 0
    assert clock.cut_short == 1 and clock.lag > 9.0
    assert clock.since_mark == (0.0, 0)


def test_lagging_clock_refuses_a_budget_or_chunk_of_zero() -> None:
    with pytest.raises(ValueError, match="budget and chunk"):
        LaggingClock(VirtualClock(), budget=0.0)


def test_idle_ticks_pay_the_lag_back_and_the_servo_is_where_an_unbounded_one_would_be() -> None:
    """A packet's catch-up was cut short (0.5 s dropped); the idle ticks that follow have budget to spare
    and integrate on towards the host's time: the lag goes to 0, and the pendulum, which held its Goal PWM
    all along, stands where a bus that never fell behind has it at the same host time."""
    plain, host = VirtualClock(), CostlyClock(0.0)
    clock = LaggingClock(host, budget=0.02, chunk=0.005, packet_budget=0.0005)
    (bus_a, port_a, ph_a), (bus_b, port_b, ph_b) = _bus(plain), _bus(clock)  # commands at the same times
    host.cost = 1e-4  # from here integrating is slow enough for a packet's budget to be spent
    host.advance(0.5)
    plain.advance(0.5)
    assert ph_b.read4ByteTxRx(port_b, 1, PRESENT_POSITION)[1] == 0
    assert clock.cut_short == 1 and clock.lag > 0.45  # the packet's own budget: a few chunks
    dropped = clock.lag
    for _ in range(20):  # the pty server's idle ticks, 1 ms apart
        host.advance(1e-3)
        bus_b.tick(clock.now())
    assert clock.lag == pytest.approx(0.0, abs=1e-12) and clock.recovered == pytest.approx(dropped)
    assert clock.dropped == pytest.approx(dropped) and clock.peak_lag == pytest.approx(dropped)
    sb = bus_b.servo(1).physics.state
    plain.sleep_until(sb.t)  # the unbounded bus read at the time the lagging one reached
    assert ph_a.read4ByteTxRx(port_a, 1, PRESENT_POSITION)[1] == 0
    sa = bus_a.servo(1).physics.state
    assert sb.t == pytest.approx(host.t, abs=2e-3)  # caught up with the host's clock
    assert (sb.t, sb.theta, sb.omega) == pytest.approx((sa.t, sa.theta, sa.omega), abs=1e-9)
    assert abs(sa.theta - 0.3) > 0.1  # it moved meanwhile


def test_a_plant_costlier_than_real_time_stays_behind_and_its_time_never_repeats() -> None:
    """Integrating 5 ms costs 10 ms of host time: no idle tick has budget left to pay anything back."""
    host = CostlyClock(0.01)
    clock = LaggingClock(host, budget=0.02, chunk=0.005)
    bus, _port, _ph = _bus(clock)
    servo = bus.servo(1)
    host.advance(1.0)
    lags, times = [], []
    for _ in range(10):
        host.advance(1e-3)
        bus.tick(clock.now())
        lags.append(clock.lag)
        times.append(servo.physics.state.t)
    assert all(b >= a for a, b in itertools.pairwise(lags)) and lags[0] > 0.9
    assert all(b >= a for a, b in itertools.pairwise(times))
    assert clock.recovered == 0.0


def test_an_idle_tick_yields_to_a_waiting_packet_after_one_chunk_and_drops_nothing() -> None:
    """A packet waits for the bus (the pty reader has read it) while an idle tick has 20 ms to catch up: the
    tick stops at the end of its first chunk, with nothing dropped into the lag, and the packet's own
    catch-up goes on from there, so the reply reports the servo at the packet's time. Without the yield the
    packet waited for the whole tick (here 4 chunks), a client's reply timeout running."""
    host = CostlyClock(0.0)
    clock = LaggingClock(host, budget=1.0, chunk=0.005)  # a budget that never runs out: only the yield stops
    bus, port, ph = _bus(clock)
    servo = bus.servo(1)
    t0 = servo.physics.state.t
    waiting = [True]
    bus.yield_to = lambda: waiting[0]
    host.advance(0.02)
    bus.tick(clock.now())
    assert servo.physics.state.t == pytest.approx(t0 + 0.005, abs=1e-12)  # one chunk, then it yielded
    assert clock.lag == 0.0 and clock.cut_short == 0 and clock.dropped == 0.0
    waiting[0] = False
    _, result, _ = ph.read4ByteTxRx(port, 1, PRESENT_POSITION)  # the packet, stamped at the host's now
    assert result == 0
    assert servo.physics.state.t == pytest.approx(host.t, abs=1e-12)  # brought to the packet's time
    assert clock.lag == 0.0 and clock.cut_short == 0


def test_a_packet_s_own_catch_up_does_not_yield() -> None:
    """The yield is an idle tick's: a packet's catch-up, which the yield exists to serve, goes to its time
    whatever the flag says."""
    host = CostlyClock(0.0)
    clock = LaggingClock(host, budget=1.0, chunk=0.005)
    bus, port, ph = _bus(clock)
    bus.yield_to = lambda: True
    host.advance(0.02)
    assert ph.read4ByteTxRx(port, 1, PRESENT_POSITION)[1] == 0
    assert bus.servo(1).physics.state.t == pytest.approx(host.t, abs=1e-12)
