"""Two servos on one bus, each driving its own pendulum (the emulator holds two independent plants), in
virtual time through the real driver and dynamixel-sdk: the controller runs per joint, both settle by
t_i + tau_s, and one control cycle costs exactly one SYNC READ and one SYNC WRITE on the wire."""

from __future__ import annotations

import math

import numpy as np
import pyarrow.parquet as pq

from hil.config.app import AppConfig, with_overrides
from hil.runtime.outcome import ExitReason
from hil.telemetry.schema import PER_JOINT_COLUMNS

from .conftest import CycleHook, virtual_experiment

JOINTS = [{"name": "left", "id": 1}, {"name": "right", "id": 2, "theta_d": 2.0}]


class EveryRow(CycleHook):
    """A sink calling `action(experiment)` at every recorded row (the action looks at `n`)."""

    def __init__(self, action) -> None:
        super().__init__(0, action)

    def append(self, row: np.ndarray) -> None:
        self.n += 1
        if self.experiment is not None:
            self.action(self.experiment)


def _two(base_cfg: AppConfig) -> AppConfig:
    return with_overrides(base_cfg, joint=JOINTS)


def test_two_pendulums_settle_by_t_i_plus_tau_s(base_cfg: AppConfig, tmp_path) -> None:
    cfg = _two(base_cfg)
    record = tmp_path / "two.parquet"
    counts: dict[str, int] = {}
    before: dict[str, int] = {}

    def at_row(exp):
        n = hook.n
        if n == 1:  # different starts: joint 2 released from 0.5 rad, moving
            exp.emulator.servo(2).physics.set_state(0.5, -0.3)
        elif n == 1000:  # the wire cost of the cycles between rows 1000 and 2000
            before.update(exp.emulator.counters.received)
        elif n == 2000:
            counts.update({k: v - before.get(k, 0) for k, v in exp.emulator.counters.received.items()})

    hook = EveryRow(at_row)
    exp = virtual_experiment(cfg, record=record, hook=hook)  # type: ignore[arg-type]
    res = exp.execute()
    assert res.reason is ExitReason.COMPLETED, res.detail
    # 1000 cycles, each exactly one SYNC READ and one SYNC WRITE, nothing else on the bus
    assert counts.get("SYNC_READ") == 1000 and counts.get("SYNC_WRITE") == 1000
    assert sum(v for k, v in counts.items() if k not in ("SYNC_READ", "SYNC_WRITE")) == 0

    joints = {j["name"]: j for j in res.summary["joints"]}
    assert set(joints) == {"left", "right"}
    for name, target in (("left", math.pi), ("right", 2.0)):
        j = joints[name]
        assert j["settled_within_tau_s"] is True, (name, j["settling_time"])
        assert j["final_error"]["angle"] < 0.01 and j["final_error"]["speed"] < 0.05
        seg = j["segments"][0]
        assert seg["target"] == target
    # the controller ran per joint: joint 2 started where its own pendulum was, not where joint 1's was
    e_i = res.summary["segments"][0]["e_i_joints"]
    assert e_i[0][0] != e_i[1][0]

    table = pq.read_table(record)
    for q in PER_JOINT_COLUMNS:
        assert f"{q}.left" in table.column_names and f"{q}.right" in table.column_names
    t = table.column("t").to_numpy()
    for name, target in (("left", math.pi), ("right", 2.0)):
        q = table.column(f"theta.{name}").to_numpy()
        t_i = joints[name]["segments"][0]["t_i"]
        after = (t >= t_i + base_cfg.experiment.tau_s + 0.0015) & np.isfinite(q)
        assert np.max(np.abs(q[after] - target)) < 0.01


def test_sigint_mid_move_leaves_both_servos_torque_off(base_cfg: AppConfig) -> None:
    import signal

    hook = CycleHook(1500, lambda e: signal.raise_signal(signal.SIGINT))
    exp = virtual_experiment(_two(base_cfg), hook=hook)
    res = exp.execute()
    assert res.reason is ExitReason.INTERRUPTED and res.exit_code == 130
    for sid in (1, 2):
        truth = exp.emulator.servo(sid).true_state()
        assert not truth.torque_enable and truth.goal_pwm == 0
    assert res.summary["safe_stop"]["confirmed"] is True
