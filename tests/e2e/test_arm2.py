"""configs/arm2.toml end to end in virtual time: two MX-28T on one bus driving one coupled two-link arm,
through the real driver and dynamixel-sdk against the in-process emulator.

The claims are checked against the emulator's physical truth (bus.servo(i).true_state(), not the driver's
readings) and its wire counters (bus.counters, what the servos executed)."""

from __future__ import annotations

import signal

import numpy as np
import pytest

from hil.config.app import load_config, with_overrides
from hil.runtime.outcome import ExitReason
from hil.wiring.experiment import Experiment
from tests.e2e.conftest import ROOT, CycleHook, virtual_experiment

CONFIG = ROOT / "configs" / "arm2.toml"
TRUE_LINKS = {"mass1": 0.0963, "inertia1": 1.707e-4, "mass2": 0.06944, "inertia2": 7.66e-5}


def _cfg(mass_factor: float = 1.0, **sections):
    cfg = load_config(CONFIG)
    links = {k: v * mass_factor for k, v in TRUE_LINKS.items()}  # the links' density scaled: m and I
    sections.setdefault("experiment", {})
    sections["experiment"] = {"realtime": False, "hold_s": 1.0, **sections["experiment"]}
    return with_overrides(cfg, emulator={"arm": links}, **sections)


def _column(result, name: str) -> np.ndarray:
    return result.rows[:, result.columns.index(name)]


def test_both_joints_hold_their_targets_from_tau_s_with_masses_20_percent_off() -> None:
    cfg = _cfg(1.2)
    targets = np.array([j.theta_d for j in cfg.joint_list()])
    truth: list[tuple[float, np.ndarray]] = []

    class Truth(CycleHook):
        def append(self, row: np.ndarray) -> None:
            t = bus.clock.now()
            truth.append((t, np.array([bus.servo(i).true_state().theta for i in (1, 2)])))

    exp = virtual_experiment(cfg, hook=Truth(0, lambda e: None))
    bus = exp.emulator
    assert bus.servos[0].physics.plant.arm.mass1 == pytest.approx(1.2 * 0.0963)  # the plant is off
    result = exp.execute()
    assert result.reason is ExitReason.COMPLETED
    t_arm, tau_s = result.summary["t_arm"], cfg.experiment.tau_s
    t = np.array([a for a, _ in truth])
    q = np.array([b for _, b in truth])
    after = t >= t_arm + tau_s
    assert after.sum() >= 900  # the whole hold is checked (1 s at 1 kHz)
    err = np.abs(q[after] - targets)
    assert err.max() < 0.01, err.max(axis=0)
    moved = np.abs(q[t < t_arm + 0.5 * tau_s] - q[0]).max(axis=0)
    assert np.all(moved > 0.2)  # both joints really moved through the coupled dynamics
    # the driver's readings agree with the truth to the encoder's resolution
    theta = np.stack([_column(result, "theta.shoulder"), _column(result, "theta.elbow")], axis=1)
    assert np.abs(theta[-1] - q[-1]).max() < 2 * 2 * np.pi / 4096


def test_one_sync_read_and_one_sync_write_per_cycle() -> None:
    snaps: list[dict[str, int]] = []

    def snap(e: Experiment) -> None:
        snaps.append(dict(e.emulator.counters.received))

    class TwoSnaps(CycleHook):
        def append(self, row: np.ndarray) -> None:
            self.n += 1
            if self.n in (100, 1100) and self.experiment is not None:
                snap(self.experiment)

    exp = virtual_experiment(_cfg(), hook=TwoSnaps(0, snap))
    result = exp.execute()
    assert result.reason is ExitReason.COMPLETED and len(snaps) == 2
    diff = {k: snaps[1].get(k, 0) - snaps[0].get(k, 0) for k in set(snaps[0]) | set(snaps[1])}
    diff = {k: v for k, v in diff.items() if v}
    assert diff == {"SYNC_READ": 1000, "SYNC_WRITE": 1000}  # 1000 cycles: nothing else on the wire


def test_sigint_mid_move_leaves_both_servos_with_torque_off() -> None:
    seen: dict[str, object] = {}

    def interrupt(e: Experiment) -> None:
        states = [e.emulator.servo(i).true_state() for i in (1, 2)]
        seen["torque"] = [s.torque_enable for s in states]
        seen["speed"] = [abs(s.omega) for s in states]
        signal.raise_signal(signal.SIGINT)

    exp = virtual_experiment(_cfg(), hook=CycleHook(800, interrupt))  # 0.8 s into the 2 s move
    result = exp.execute()
    assert result.reason is ExitReason.INTERRUPTED and result.exit_code == 130
    assert seen["torque"] == [True, True] and min(seen["speed"]) > 0.05  # armed and moving when hit
    after = [exp.emulator.servo(i).true_state() for i in (1, 2)]
    assert [s.torque_enable for s in after] == [False, False]
    assert all(s.bridge_open for s in after)
    assert result.summary["safe_stop"]["confirmed"] is True


def test_a_move_too_fast_for_the_coupled_demand_is_refused_with_the_smallest_tau_s(capsys) -> None:
    cfg = _cfg(experiment={"tau_s": 0.3})
    exp = virtual_experiment(cfg)
    result = exp.execute()
    assert result.reason is ExitReason.INFEASIBLE and result.exit_code == 2
    assert not any(exp.emulator.servo(i).true_state().torque_enable for i in (1, 2))
    checks = result.summary["feasibility"]
    assert [c["joint"] for c in checks] == ["shoulder", "elbow"]
    shoulder = checks[0]
    assert shoulder["peak_duty"] > 0.8 and not shoulder["feasible"]
    assert "joint shoulder" in result.detail and "smallest feasible tau_s" in result.detail
    min_tau = shoulder["min_tau_s"]
    assert 0.3 < min_tau < 2.0
    ok = virtual_experiment(_cfg(experiment={"tau_s": min_tau, "hold_s": 0.0}), duration=0.01).execute()
    assert ok.reason is not ExitReason.INFEASIBLE and all(c["feasible"] for c in ok.summary["feasibility"])


def test_the_elbow_stops_the_run_at_its_own_angle_window() -> None:
    """[[joint]] limits are per joint: the elbow's window [-1.6, 0.5] is crossed on the way to 0.785 rad
    while the shoulder's is not."""
    cfg = load_config(CONFIG)
    raw = cfg.raw["joint"]
    joints = [dict(raw[0]), {**raw[1], "angle_window": [-1.6, 0.5]}]
    cfg = with_overrides(cfg, experiment={"realtime": False}, joint=joints)
    result = virtual_experiment(cfg).execute()
    assert result.reason is ExitReason.LIMIT
    assert result.detail.startswith("joint 2: ") and "angle" in result.detail


def test_cli_run_of_arm2_completes_and_prints_per_joint_clamps(capsys) -> None:
    from hil.cli import main

    argv = ["run", str(CONFIG), "--virtual-time", "--rerun", "off", "experiment.hold_s=0.2"]
    assert main([*argv, "experiment.realtime=false"]) == 0
    out = capsys.readouterr().out
    assert "exit: completed" in out and "(clamp [2.50, 2.50] N m)" in out
