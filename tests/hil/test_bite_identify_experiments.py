"""hil.identify.experiments against the spec, on the real driver and the in-process emulator in virtual
time (issue 28, round 6): the Rig's bookkeeping (one row per cycle, what was written, torque off as NaN
with the bridge open), and each sequence's duty / time profile and stop angles worked out here from the
SequenceSpec and the angle window.

`Legs` is a pass-through recorder around the real `Rig.leg`: it keeps what the sequence asked for (name,
kind, duration, the duty policy and the stop condition) and the trace the real leg returned; `cap`
shortens a leg's duration (its stop condition is kept, and evaluated here at the angles the spec names),
so that the long rotations cost 50 ms of emulated time each, not seconds.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hil.clock import VirtualClock
from hil.config.app import load_config, with_overrides
from hil.identify import session
from hil.identify.experiments import (
    Rig,
    SequenceSpec,
    Trace,
    breakaway,
    prbs,
    ramps,
    rotations,
    run_sequence,
    swing,
)
from hil.identify.session import IdentifyOptions
from hil.runtime.limits import joint_limits
from hil.runtime.outcome import ExitReason, StopRun
from hil.runtime.supervisor import Supervisor

ROOT = Path(__file__).resolve().parents[2]
TICK = 2 * math.pi / 4096
LSB = 0.229 * 2 * math.pi / 60
PWM_STEP = 1 / 885  # Goal PWM: 885 counts = 100 % (e-manual MX-28(2.0))


def _rig(spec: SequenceSpec, window: tuple[float, float] | None = None) -> tuple[Rig, Any, list[int]]:
    cfg = load_config(ROOT / "configs" / "pendulum.toml")
    cfg = with_overrides(cfg, experiment={"realtime": False})
    joint = session._joint(cfg, None)
    clock = VirtualClock()
    connect, emu = session._connector(cfg, IdentifyOptions(virtual_time=True, spec=spec), joint, clock)
    limits = joint_limits(cfg)[0]
    if window is not None:
        limits = dataclasses.replace(limits, angle_window=window)
    sup = Supervisor(limits, 1.0 / cfg.experiment.rate_hz, 1)
    group, _ = session._setup(connect, sup)
    calls: list[int] = []
    rig = Rig(group, sup, clock, cfg.experiment.rate_hz, 0.0, calls.append)
    rig.start()
    rig.emulator = emu  # type: ignore[attr-defined]  # the test's handle on the bus (faults)
    return rig, emu.servos[0], calls


class Legs:
    """The real Rig.leg, recorded (and, with `cap`, each leg at most `cap` seconds long)."""

    def __init__(self, rig: Rig, cap: float | None = None) -> None:
        self.real, self.cap, self.log = rig.leg, cap, []
        rig.leg = self  # type: ignore[method-assign]

    def __call__(self, name: str, kind: str, duration: float, policy: Any, until: Any = None) -> Trace:
        run_for = duration if self.cap is None else min(duration, self.cap)
        tr = self.real(name, kind, run_for, policy, until)
        self.log.append((name, kind, duration, policy, until, tr))
        return tr


def test_a_leg_records_one_row_per_cycle_of_what_was_written() -> None:
    rig, servo, calls = _rig(SequenceSpec())
    tr = rig.leg("x", "prbs", 0.05, lambda t, _q, _dq: 0.1 if t < 0.02 else -0.2)
    assert (tr.name, tr.kind) == ("x", "prbs")
    # a row per cycle strictly inside the leg, (t0, t0 + duration): the cycle at t0 + duration reads,
    # ends the leg and writes nothing (the duty of the last row holds until the next leg writes)
    assert tr.t.size == 49 and np.allclose(np.diff(tr.t), 1e-3)
    assert tr.t[0] == pytest.approx(0.001) and calls == list(range(1, 50))
    rel = tr.t - tr.t[0] + 1e-3
    want = np.where(rel < 0.02 - 1e-9, 0.1, -0.2)
    np.testing.assert_allclose(tr.duty, want, atol=PWM_STEP)
    assert servo.true_state().torque_enable and rig.armed
    np.testing.assert_allclose(tr.voltage, servo.true_state().voltage, atol=0.05)
    # what the servo reported, in SI: the angle within a tick of the truth then (the read precedes the write)
    assert abs(tr.theta[-1] - servo.true_state().theta) < 0.01
    assert np.all(np.diff(tr.theta) <= 2 * TICK)  # moving toward -0.2 at the end, from rest
    off = rig.leg("off", "swing", 0.03, lambda _t, _q, _dq: None)
    assert np.isnan(off.duty).all() and off.t.size == 29 and rig.cycles == 50 + 30
    state = servo.true_state()
    assert not state.torque_enable and state.bridge_open and not rig.armed and not rig.sup.armed
    early = rig.leg("until", "swing", 1.0, lambda _t, _q, _dq: 0.0, lambda t, _q, _dq: t >= 0.0105)
    assert early.t.size == 10 and rig.armed  # re-armed for the duty 0


def test_a_leg_outside_the_angle_window_stops_the_run_naming_the_leg() -> None:
    rig, _servo, _ = _rig(SequenceSpec(), window=(-1.6, 0.05))
    with pytest.raises(StopRun) as e:
        rig.leg("push", "swing", 2.0, lambda _t, _q, _dq: 0.3)
    assert e.value.reason is ExitReason.LIMIT and str(e.value.detail).startswith("identify push: ")


def test_prbs_is_plus_minus_its_amplitude_switching_at_the_seeded_bits() -> None:
    spec = SequenceSpec(duty_max=0.5, prbs_s=0.2, prbs_bit_s=0.02, prbs_fraction=0.4, seed=3)
    rig, _servo, _ = _rig(spec)
    tr = prbs(rig, spec)
    assert (tr.name, tr.kind, tr.t.size) == ("prbs", "prbs", 199)
    bits = np.random.default_rng(3).random(10) < 0.5  # True: the negative sign
    rel = tr.t - tr.t[0] + 1e-3  # since the leg's start
    want = 0.2 * np.where(bits[np.minimum(9, (rel / 0.02 + 1e-9).astype(int))], -1.0, 1.0)
    np.testing.assert_allclose(tr.duty, want, atol=PWM_STEP)
    assert {round(x, 2) for x in tr.duty} == {0.2, -0.2}


def test_breakaway_bisects_each_direction_between_the_steps_at_rest() -> None:
    spec = SequenceSpec(breakaway_steps=3, breakaway_step_s=0.15, breakaway_max=0.08, duty_max=0.025)
    rig, _servo, _ = _rig(spec)
    legs = Legs(rig)
    traces, steps = breakaway(rig, spec)
    names = [(n, k, d) for n, k, d, *_ in legs.log]
    assert [t.name for t in traces] == [n for n, *_ in names]
    tried = [s for s in names if s[1] == "breakaway"]
    assert [n for n, *_ in tried] == [f"breakaway {d}{i}" for d in "+-" for i in range(3)]
    assert all(d == 0.15 for *_, d in tried)
    # after each step (but a first step that moved nothing: that direction ends), 0.2 s at duty 0,
    # the winding shorted, so that the next starts from rest
    assert len(steps) == 6
    want = []
    for i, s in enumerate(steps):
        want.append("breakaway")
        if s.moved or i % 3:
            want.append("rest")
    assert [k for _n, k, _d in names] == want
    for entry in legs.log:
        if entry[1] == "rest":
            assert entry[2] == 0.2 and entry[3](0.0, 0.0, 0.0) == 0.0
    assert len(steps) == 6
    for sign, part in ((1.0, steps[:3]), (-1.0, steps[3:])):
        lo, hi = 0.0, 0.025  # the first try: min(breakaway_max, duty_max)
        for i, s in enumerate(part):
            d = hi if i == 0 else 0.5 * (lo + hi)
            assert s.duty == pytest.approx(sign * d, abs=1e-12)
            hi, lo = (d, lo) if s.moved else (hi, d)
    for s, tr in zip(steps, [t for t in traces if t.kind == "breakaway"], strict=True):
        sign = math.copysign(1.0, s.duty)
        assert (s.theta0, s.theta_end, s.voltage) == (tr.theta[0], tr.theta[-1], tr.voltage[0])
        moved = sign * (tr.theta[-1] - tr.theta[0]) > 1.5 * TICK or np.max(np.abs(tr.dtheta)) >= 2 * LSB
        assert s.moved == moved
        # the speed over the step's last 0.1 s (100 intervals of 1 ms) toward the duty
        n = tr.t.size
        speed = sign * (tr.theta[-1] - tr.theta[n - 101]) / (tr.t[-1] - tr.t[n - 101])
        assert s.speed_end == pytest.approx(speed, rel=1e-12, abs=1e-12)
    # a step that did not move, then another one bisected above it (the bracket's lower end used)
    assert any(not a.moved and i % 3 < 2 for i, a in enumerate(steps))


def test_breakaway_stops_a_direction_that_nothing_moves() -> None:
    spec = SequenceSpec(breakaway_steps=3, breakaway_step_s=0.05, breakaway_max=0.005)
    rig, _servo, _ = _rig(spec)
    traces, steps = breakaway(rig, spec)
    assert [s.duty for s in steps] == pytest.approx([0.005, -0.005]) and not any(s.moved for s in steps)
    assert [t.name for t in traces] == ["breakaway +0", "breakaway -0"]


@pytest.mark.parametrize(("sign", "window", "target"), [(1.0, (-1.6, 0.45), 0.15), (-1.0, (-0.4, 7.9), -0.1)])
def test_a_swing_drives_to_its_release_angle_inside_the_window_then_opens_the_bridge(
    sign: float, window: tuple[float, float], target: float
) -> None:
    spec = SequenceSpec(duty_max=0.5, release_angle=0.3, swing_s=0.5, leg_timeout_s=2.0)
    rig, servo, _ = _rig(spec, window)
    legs = Legs(rig)
    up, free = swing(rig, spec, 0.0, sign)  # the window is 0.3 rad nearer than rest + release_angle
    at = window[1] - 0.3 if sign > 0 else window[0] + 0.3  # 0.3 rad inside the window
    assert at == pytest.approx(target)
    until = legs.log[0][4]
    assert until(0.0, at, 0.0) and until(0.0, at + sign * 0.5, 0.0) and not until(0.0, at - sign * 1e-9, 0.0)
    assert legs.log[0][2] == 2.0 and legs.log[1][2] == 0.5 and legs.log[1][4] is None
    assert (up.name, free.name) == (
        f"swing {'+' if sign > 0 else '-'} drive",
        f"swing {'+' if sign > 0 else '-'} free",
    )
    assert up.kind == free.kind == "swing"
    np.testing.assert_allclose(up.duty, sign * 0.3, atol=PWM_STEP)  # 0.6 duty_max
    assert sign * (up.theta[-1] - target) < 0.0 <= sign * (free.theta[0] - target)  # stopped on crossing it
    # swing_s of rows (t - t0 >= swing_s ends it; the clock's float sum puts the last row either side)
    assert free.t.size in (499, 500) and np.isnan(free.duty).all() and servo.true_state().bridge_open


def test_the_rotations_turn_at_the_window_and_end_in_a_free_swing() -> None:
    spec = SequenceSpec(duty_max=0.4, release_angle=1.0, swing_s=0.6, leg_timeout_s=9.0)
    rest = 0.1
    for window, (hi, lo, end) in [
        ((-1.6, 7.9), (rest + 2 * math.pi + 0.8, rest - 0.8, rest + 2 * math.pi - 1.0)),
        ((-0.5, 2.0), (2.0 - 0.6, -0.5 + 0.6, 2.0 - 0.6)),  # 0.6 rad inside the window
    ]:
        rig, _servo, _ = _rig(spec, window)
        legs = Legs(rig, cap=0.02)
        out = rotations(rig, spec, rest)
        assert [t.name for t in out] == ["rotation +", "rotation -", "rotation slow", "rotation free"]
        assert [t.kind for t in out] == ["rotation"] * 3 + ["swing"]
        assert [d for _n, _k, d, *_ in legs.log] == [9.0, 9.0, 9.0, 0.6]
        duties = [legs.log[i][3](0.0, 0.0, 0.0) for i in range(4)]
        assert duties == [0.4, -0.4, pytest.approx(0.26), None]
        for i, (at, s) in enumerate([(hi, 1.0), (lo, -1.0), (end, 1.0)]):
            until = legs.log[i][4]
            assert until(0.0, at, 0.0) and until(0.0, at + s, 0.0), (window, i)  # at the angle: stop
            assert not until(0.0, at - s * 1e-6, 0.0), (window, i)
        assert legs.log[3][4] is None
        np.testing.assert_allclose(out[0].duty, 0.4, atol=PWM_STEP)


def test_the_whole_sequence_in_order_with_torque_off_at_the_end() -> None:
    for prbs_s, ramp_rate in ((0.1, 0.08), (0.0, 0.0)):
        spec = SequenceSpec(
            prbs_s=prbs_s,
            breakaway_steps=1,
            breakaway_step_s=0.05,
            swing_s=0.5,
            release_angle=0.8,
            ramp_rate=ramp_rate,
        )
        rig, servo, _ = _rig(spec)
        rig.mount = 0.02
        legs = Legs(rig, cap=0.03)
        t_start = rig.clock.now()
        rec = run_sequence(rig, spec)
        names = [t.name for t in rec.traces]
        mid = ["prbs", "rest"] if prbs_s else []
        ramp = ["ramp 1", "rest", "ramp 2", "rest"] if ramp_rate else []  # each ramp, then a braked rest
        b = [
            x
            for i, st in enumerate(rec.breakaway)
            for x in (["breakaway " + "+-"[i] + "0"] + ["rest"] * st.moved)
        ]
        assert names == ["rest", *b, *mid, *ramp,
                         "swing + drive", "swing + free", "swing - drive", "swing - free",
                         "rotation +", "rotation -", "rotation slow", "rotation free"]  # fmt: skip
        assert legs.log[0][2] == 0.3 and legs.log[0][3](0.0, 0.0, 0.0) is None
        if prbs_s:
            after = legs.log[names.index("prbs") + 1]
            assert after[2] == 0.3 and after[3](0.0, 0.0, 0.0) is None
        first = rec.traces[0].theta
        assert rec.rest_angle == pytest.approx(float(np.median(first[np.isfinite(first)])))
        # the swings and rotations are planned from the rest angle minus the mount
        kinds = ["rest", *["breakaway" if n.startswith("breakaway") else "rest" for n in b]]
        kinds += ["prbs", "rest"] if prbs_s else []
        kinds += ["ramp", "rest", "ramp", "rest"] if ramp_rate else []
        assert [t.kind for t in rec.traces] == [*kinds, *["swing"] * 4, *["rotation"] * 3, "swing"]
        for name, sign in (("swing + drive", 1.0), ("swing - drive", -1.0)):
            until = legs.log[names.index(name)][4]
            target = rec.rest_angle - 0.02 + sign * 0.8
            assert until(0.0, target + sign * 1e-9, 0.0) and not until(0.0, target - sign * 1e-6, 0.0)
        assert rec.duration == pytest.approx(rig.clock.now() - t_start, abs=1e-9)
        assert len(rec.breakaway) == 2
        assert not servo.true_state().torque_enable and not rig.armed


def test_a_torque_off_the_servo_does_not_confirm_stops_the_run_as_a_hardware_error() -> None:
    rig, _servo, _ = _rig(SequenceSpec())
    rig.leg("drive", "prbs", 0.01, lambda _t, _q, _dq: 0.1)
    assert rig.armed and rig.sup.armed
    rig.emulator.faults.mute(1)  # type: ignore[attr-defined]
    with pytest.raises(StopRun) as e:
        rig.torque_off()
    assert e.value.reason is ExitReason.HARDWARE_ERROR
    assert str(e.value.detail).startswith("torque off not confirmed: ") and len(e.value.detail) > 27
    assert not rig.armed and not rig.sup.armed
    rig.torque_off()  # nothing armed: nothing to do, no second stop


def test_the_ramps_creep_at_their_rate_hold_back_off_turn_and_end_as_specified() -> None:
    """The two duty ramps (issue 23) worked out here from the spec: a full 0 -> + -> - -> 0 cycle at
    ramp_rate, then 0 -> + -> 0 at three times it, each followed by a 0.3 s braked rest (duty 0). The duty
    grows at the rate while the joint creeps (|dq| < 0.6 rad/s), holds between that and three times it
    (toward the slope), backs off at ten times the rate above; it turns at rest +- ramp_angle *
    release_angle (kept 0.6 rad inside the window) or at +-duty_max, and the leg ends once its turns are
    done and the duty is back through 0, or with the joint 0.3 rad past a turn."""
    creep = 0.6  # [rad/s], the module's RAMP_CREEP, as the docstring states it
    spec = SequenceSpec(ramp_rate=0.1, ramp_angle=0.5, release_angle=1.0, duty_max=0.3, leg_timeout_s=5.0)
    rig, _servo, _ = _rig(spec, window=(-1.0, 1.5))
    legs = Legs(rig, cap=1e-9)  # each policy called once at t = 0 (duty 0): fresh for the checks below
    rest = 0.1
    out = ramps(rig, spec, rest)
    assert [t.name for t in out] == ["ramp 1", "rest", "ramp 2", "rest"]
    assert [t.kind for t in out] == ["ramp", "rest", "ramp", "rest"]
    assert [d for _n, _k, d, *_ in legs.log] == [10.0, 0.3, 10.0, 0.3]
    assert legs.log[1][3](0.0, 0.0, 0.0) == 0.0 and legs.log[1][4] is None  # braked, not torque off
    hi, lo = min(1.5 - 0.6, rest + 0.5), max(-1.0 + 0.6, rest - 0.5)  # 0.6 and -0.4
    for i, rate, need in ((0, 0.1, 2), (2, 0.3, 1)):
        pol, done = legs.log[i][3], legs.log[i][4]

        def at(x: float, rate: float = rate) -> float:  # the time at which the ramp reached duty 0.1 x
            return x * 0.1 / rate

        assert pol(at(1.0), rest, 0.0) == pytest.approx(0.1)  # creeping: up at the rate
        assert pol(at(1.5), rest, 0.3 * creep) == pytest.approx(0.15)
        assert pol(at(2.0), rest, 2.0 * creep) == pytest.approx(0.15)  # moving: held
        assert pol(at(2.1), rest, 3.5 * creep) == pytest.approx(0.15 - 10 * 0.01)  # backs off
        assert pol(at(2.2), rest, -2.0 * creep) == pytest.approx(0.05)  # away from the slope: held
        assert not done(at(2.2), rest, 0.0)
        assert pol(at(2.3), hi, 0.0) == pytest.approx(0.06)  # at the turn: this call still ramps up
        assert pol(at(3.3), rest, 0.0) == pytest.approx(-0.04)  # now down
        if need == 2:
            assert not done(at(3.3), rest, 0.0)  # one turn of two
            assert pol(at(30.0), rest, 0.0) == -0.3  # a long creep: clipped at -duty_max, turned there
            assert pol(at(31.0), rest, 0.0) == pytest.approx(-0.2)  # up again
            assert not done(at(31.0), rest, 0.0)  # two turns, but the duty is not back through 0
            assert pol(at(33.5), rest, 0.0) == pytest.approx(0.05)
            assert done(at(33.5), rest, 0.0)  # back through 0: the full cycle ends
        else:
            assert done(at(3.3), rest, 0.0)  # its one turn done and the duty back through 0: it ends
        assert done(0.0, hi + 0.31, 0.0) and done(0.0, lo - 0.31, 0.0)  # 0.3 rad past a turn


@pytest.mark.parametrize("rest", [0.1, -0.1])
def test_the_ramps_turn_and_stop_at_their_exact_angles_and_speeds(rest: float) -> None:
    """The ramps' boundaries, each policy fresh: the turn angles from the window where it binds (0.6 rad
    inside, window (-1, 1)) and from rest +- ramp_angle * release_angle (0.5 x 0.8) where that does; the
    turn at the angle itself; the back-off from exactly three times the creep speed, the hold from exactly
    the creep speed; the leg's end only beyond 0.3 rad past a turn."""
    creep = 0.6
    spec = SequenceSpec(ramp_rate=0.1, ramp_angle=0.5, release_angle=0.8, duty_max=0.3, leg_timeout_s=5.0)
    rig, _servo, _ = _rig(spec, window=(-1.0, 1.0))
    legs = Legs(rig, cap=1e-9)
    ramps(rig, spec, rest)
    hi, lo = min(1.0 - 0.6, rest + 0.4), max(-1.0 + 0.6, rest - 0.4)  # one of each binds per case
    assert (hi, lo) == pytest.approx((0.4, -0.3) if rest > 0 else (0.3, -0.4))
    pol, done = legs.log[0][3], legs.log[0][4]
    for q in (hi + 0.3 - 1e-9, lo - 0.3 + 1e-9, hi + 0.3, lo - 0.3):
        assert not done(0.0, q, 0.0), q  # up to 0.3 rad past a turn, inclusive, the leg goes on
    assert done(0.0, hi + 0.3 + 1e-9, 0.0) and done(0.0, lo - 0.3 - 1e-9, 0.0)
    assert pol(1.0, hi - 1e-9, creep) == pytest.approx(0.0)  # exactly the creep speed: held (at 0)
    assert pol(2.0, hi - 1e-9, 0.0) == pytest.approx(0.1)  # creeping: up
    assert pol(2.05, hi - 1e-9, 3 * creep) == pytest.approx(0.1 - 10 * 0.1 * 0.05)  # exactly 3x: back
    assert pol(3.0, hi, 0.0) == pytest.approx(0.05 + 0.095)  # at the turn angle exactly: still up ...
    assert pol(4.0, lo + 1e-9, 0.0) == pytest.approx(0.045)  # ... and turned there: down now
    assert pol(5.0, lo, 0.0) == pytest.approx(-0.055)  # at the lower turn angle exactly: turns again
    assert pol(6.0, lo, 0.0) == pytest.approx(0.045)  # up again
