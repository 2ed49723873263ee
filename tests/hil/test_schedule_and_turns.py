"""The segment schedule's boundaries (hil.controllers.schedule) and the pendulum controller's planning: the
turn chosen at activation and the first segment's initial error (issue 28), against hand computations.

Times are on a 1/1024 s grid with dyadic tau_s and hold_s, so every boundary falls exactly on a cycle and
the expected sequence below is exact: a segment is in its move phase for t - t_i < tau_s, in its hold for
tau_s <= t - t_i < tau_s + hold_s, and the next segment starts (t_i = that cycle's t) at the first cycle
with t - t_i >= tau_s + hold_s; after the last one the schedule is finished.

Bites (checked by hand, issue 28): `<=` for `<` in Schedule.advance (every segment a cycle too
long) and in Schedule.phase (every move a cycle too long) each fail both schedule tests; in turn_offsets,
`round((q_raw - first) / 2 pi)` for `floor((q_raw - first + pi) / 2 pi)` (a start exactly pi past the
target taken the other way) and the mount ignored in on_activate (`states.theta` for
`states.theta - self.mount`) each fail the turn test; reverted.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from drivers.motor_model import MotorModel
from drivers.state import JointStates
from hil.config.app import load_config, with_overrides
from hil.controllers.schedule import Schedule, Segment, joint_targets, segment_entry
from hil.telemetry.schema import Phase
from hil.wiring.experiment import build_controller

ROOT = Path(__file__).resolve().parents[2]
DT = 1.0 / 1024


def _expected(k: int) -> tuple[int, Phase] | None:
    """Hand schedule of REACH (tau 0.25 s, hold 0.125 s) then MOVE (tau 0.5 s, hold 0.25 s) at 1024 Hz:
    segment 0 over cycles [0, 384) (move [0, 256)), segment 1 over [384, 1152) (move [384, 896))."""
    if k < 256:
        return 0, Phase.REACH
    if k < 384:
        return 0, Phase.HOLD
    if k < 896:
        return 1, Phase.MOVE
    if k < 1152:
        return 1, Phase.HOLD
    return None


def test_segment_boundaries_fall_where_tau_s_and_hold_s_end() -> None:
    segs = (Segment((0.0,), 0.25, 0.125, Phase.REACH, Phase.HOLD), Segment((1.0,), 0.5, 0.25))
    sched = Schedule(segs)
    starts = []
    for k in range(1200):
        t = k * DT
        idx = sched.advance(t)
        if idx is not None:
            starts.append((k, idx))
        exp = _expected(k)
        if exp is None:
            assert sched.finished, k
            continue
        assert not sched.finished and sched.index == exp[0], k
        assert sched.phase(t) is exp[1], k
    assert starts == [(0, 0), (384, 1)]


def test_a_late_cycle_starts_the_next_segment_at_its_own_time() -> None:
    sched = Schedule((Segment((0.0,), 0.25, 0.125), Segment((1.0,), 0.5, 0.25)))
    assert sched.advance(10.0) == 0
    assert sched.advance(10.0 + 383 * DT) is None
    assert sched.advance(10.0 + 400 * DT) == 1  # 16 cycles late: t_i is this cycle
    assert sched.t0 == 10.0 + 400 * DT
    assert sched.phase(10.0 + 400 * DT + 0.5 - DT) is Phase.MOVE
    assert sched.phase(10.0 + 400 * DT + 0.5) is Phase.HOLD
    assert sched.advance(10.0 + 400 * DT + 0.75 - DT) is None and not sched.finished
    assert sched.advance(10.0 + 400 * DT + 0.75) is None and sched.finished


def _hand_turn(q_raw: float, target: float) -> float:
    """The whole turn 2 pi n putting q_raw - 2 pi n in [target - pi, target + pi), by search over n."""
    for n in range(-6, 7):
        q = q_raw - 2 * math.pi * n
        if target - math.pi <= q < target + math.pi:
            return 2 * math.pi * n
    raise AssertionError("no turn in range")


@pytest.mark.parametrize(
    "theta",
    # 0.5 + 2 pi: the start exactly pi past the target (q_raw = 2 pi, exact in binary): taken as target - pi
    [0.0, 3.0, 3.0 + 2 * math.pi, -2.5, -9.0, 12.0, 0.5 + 2 * math.pi, 0.5 + 4 * math.pi, 0.5 - 3 * math.pi],
)
def test_the_turn_puts_the_start_within_pi_of_the_target(theta: float) -> None:
    mount = 0.5  # the servo angle at which the pendulum hangs
    cfg = load_config(ROOT / "configs" / "pendulum.toml")
    cfg = with_overrides(cfg, model={"mount_angle": mount})
    controller, _ = build_controller(cfg, [MotorModel()])
    target = cfg.experiment.theta_d  # pi, upright
    z = np.zeros(1)
    states = JointStates(0.0, np.array([theta]), z, z, z, 12 + z, 30 + z, np.zeros(1, dtype=int))
    controller.on_activate(states)
    turn = _hand_turn(theta - mount, target)
    assert controller.turn[0] == pytest.approx(turn, abs=1e-12)
    cmd = controller.update(0.0, states)
    q = theta - mount - turn
    assert cmd.q[0] == pytest.approx(q, abs=1e-12)
    e_i = controller.segment_log[0]["e_i"]
    assert e_i == pytest.approx([q - target, 0.0], abs=1e-12)  # the planned move: the short way round


def test_three_segments_follow_one_another_and_an_empty_schedule_is_refused() -> None:
    sched = Schedule(tuple(Segment((float(i),), 0.25, 0.25) for i in range(3)))
    seen = [sched.advance(k * DT) for k in range(0, 1537, 512)]  # every 0.5 s: one segment each
    assert seen == [0, 1, 2, None] and sched.finished and sched.index == 2
    with pytest.raises(ValueError, match=r"^a schedule needs at least one segment$"):
        Schedule(())


def test_joint_targets_broadcast_one_value_or_take_one_per_joint() -> None:
    one = joint_targets(Segment((1,), 1.0, 1.0), 3)  # an integer written in the config
    assert one.dtype == np.float64 and one.tolist() == [1.0, 1.0, 1.0]
    each = joint_targets(Segment((0.5, -0.25), 1.0, 1.0), 2)
    assert each.dtype == np.float64 and each.tolist() == [0.5, -0.25]


def test_the_segment_entry_is_what_the_summary_reads() -> None:
    seg = Segment((0.5, -0.25), 1.5, 2.0, Phase.REACH, Phase.HOLD)
    got = segment_entry(
        3, 7.25, seg, np.array([0.5, -0.25]), np.array([[-0.5, 0.125], [0.25, 0.0]]), "linear"
    )
    assert got == {
        "index": 3, "t_i": 7.25, "target": 0.5, "targets": [0.5, -0.25], "tau_s": 1.5, "hold_s": 2.0,
        "e_i": [-0.5, 0.125], "e_i_joints": [[-0.5, 0.125], [0.25, 0.0]], "phase": "REACH", "law": "linear",
    }  # fmt: skip
    assert all(type(x) is float for x in got["targets"] + got["e_i"])  # plain floats for the JSON summary
