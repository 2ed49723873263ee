"""Outcomes that tell the truth (issue 11): a run that misses its target never ends "completed" with
exit 0, a diverging run is stopped, and the feasibility check's smallest tau_s is the real one."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hil.commands.gains import design_for
from hil.config.app import AppConfig, LimitsConfig, load_config, with_overrides
from hil.controllers.base import Command
from hil.laws.control import TBGSuperTwisting
from hil.laws.tbg import tbg_poly
from hil.runtime.outcome import ExitReason
from hil.runtime.supervisor import Supervisor
from hil.telemetry.schema import Phase

from .conftest import ROOT, virtual_experiment


def _true_mass(cfg: AppConfig, factor: float) -> AppConfig:
    """The true bob `factor` times the model's, under the linear law of Theorem 3.2, which has no
    robustness term (the shipped super-twisting gains reject even a doubled mass: such a run completes)."""
    mass = cfg.raw["emulator"]["plant"]["pendulum"]["mass"] * factor
    return with_overrides(cfg, emulator={"plant": {"pendulum": {"mass": mass}}}, controller={"law": "linear"})


def test_a_plant_twice_as_heavy_as_the_model_is_not_reported_as_completed(base_cfg: AppConfig) -> None:
    res = virtual_experiment(_true_mass(base_cfg, 2.0)).execute()
    assert res.exit_code != 0
    assert res.reason in (ExitReason.LIMIT, ExitReason.MISSED_TARGET)
    assert "tracking error" in res.detail or "tau_s" in res.detail or "off target" in res.detail
    assert res.summary["settled_within_tau_s"] is not True


def test_the_super_twisting_law_settles_a_plant_twice_as_heavy_within_tau_s(base_cfg: AppConfig) -> None:
    """Theorem 3.3's robustness, with the shipped gains: the same doubled bob, on top of the e2e motor
    mismatch, settles by t_i + tau_s."""
    mass = base_cfg.raw["emulator"]["plant"]["pendulum"]["mass"] * 2.0
    res = virtual_experiment(
        with_overrides(base_cfg, emulator={"plant": {"pendulum": {"mass": mass}}})
    ).execute()
    assert res.reason is ExitReason.COMPLETED, res.detail
    assert res.summary["settled_within_tau_s"] is True
    assert res.summary["final_error"]["angle"] < 0.01


def test_without_the_tracking_limit_the_miss_is_its_own_reason(base_cfg: AppConfig) -> None:
    cfg = with_overrides(_true_mass(base_cfg, 2.0), limits={"tracking_error_max": 100.0})
    res = virtual_experiment(cfg).execute()
    assert res.reason is ExitReason.MISSED_TARGET and res.exit_code == 3
    assert "move 0" in res.detail and "tau_s 3 s" in res.detail


def test_the_tracking_limit_stops_a_diverging_run(base_cfg: AppConfig) -> None:
    cfg = with_overrides(_true_mass(base_cfg, 2.0), limits={"tracking_error_max": 0.05})
    res = virtual_experiment(cfg).execute()
    assert res.reason is ExitReason.LIMIT and "tracking error" in res.detail
    # it stopped during the move, long before the plan's end
    assert res.rows.shape[0] < 0.5 * (base_cfg.experiment.tau_s + 1.0) * base_cfg.experiment.rate_hz


def test_forcing_a_plan_below_the_smallest_tau_s_is_not_a_success(base_cfg: AppConfig) -> None:
    cfg = with_overrides(base_cfg, experiment={"tau_s": 0.5})
    refused = virtual_experiment(cfg).execute()
    assert refused.reason is ExitReason.INFEASIBLE and refused.exit_code == 2
    forced = virtual_experiment(cfg, force=True).execute()
    assert forced.exit_code != 0 and forced.reason is not ExitReason.COMPLETED


def _at_min_tau_s(cfg: AppConfig) -> None:
    first = virtual_experiment(cfg).execute()
    assert first.reason is ExitReason.COMPLETED
    feas = first.summary["feasibility"][0]
    min_tau = feas["min_tau_s"]
    assert feas["feasible"] and 0.3 < min_tau < cfg.experiment.tau_s - 1.0  # about 1.2 s
    fast = with_overrides(cfg, experiment={"tau_s": min_tau})
    # the shipped k1, k2 are designed for tau_s = 3 s (M = 32); the faster move has its own bound (M ~ 136),
    # and the procedure's gains for it (docs/gains.md: `tbg-hil gains CONFIG experiment.tau_s=...`)
    g = design_for(fast)
    fast = with_overrides(fast, controller={"k1": math.ceil(g["k1"] * 10) / 10, "k2": math.ceil(g["k2"])})
    at_min = virtual_experiment(fast).execute()
    assert at_min.reason is ExitReason.COMPLETED, at_min.detail
    assert at_min.summary["settled_within_tau_s"] is True
    assert at_min.summary["feasibility"][0]["peak_duty"] <= feas["margin"]
    below = virtual_experiment(with_overrides(cfg, experiment={"tau_s": round(min_tau - 0.01, 2)}))
    assert below.execute().reason is ExitReason.INFEASIBLE  # the minimum is tight, not merely safe


def test_the_smallest_feasible_tau_s_is_below_tau_s_and_a_run_at_it_completes() -> None:
    """The default run (configs/pendulum.toml: the emulated plant is the controller's model) reports a
    min_tau_s well below tau_s, and a run at exactly that tau_s completes within it."""
    _at_min_tau_s(
        with_overrides(
            load_config(ROOT / "configs" / "pendulum.toml"), experiment={"hold_s": 1.0, "realtime": False}
        )
    )


def test_at_min_tau_s_with_the_motor_off_the_model(base_cfg: AppConfig) -> None:
    _at_min_tau_s(base_cfg)


def _command(tau: float) -> Command:
    return Command(np.array([tau]), np.array([1.0]), np.array([0.0]), Phase.MOVE)


def test_pwm_saturation_counts_toward_the_clamp_trip() -> None:
    period = 1e-3
    sup = Supervisor(LimitsConfig(torque_clamp_trip_s=0.05), period, 1)
    sup.set_clamp(np.array([10.0]))  # the torque clamp itself never acts here
    sup.armed = True
    stop = None
    k = 0
    for k in range(200):
        verdict = sup.check(k * period, _command(0.5))
        if verdict.stop is not None:
            stop = verdict.stop
            break
        sup.written(np.array([True]))  # the driver clipped the duty at the PWM limit
    assert stop is not None and stop[0] is ExitReason.LIMIT and "torque clamp duration" in stop[1]
    assert k == pytest.approx(0.05 / period + 1, abs=1)
    sup2 = Supervisor(LimitsConfig(torque_clamp_trip_s=0.05), period, 1)
    sup2.set_clamp(np.array([10.0]))
    sup2.armed = True
    for k in range(200):
        assert sup2.check(k * period, _command(0.5)).stop is None
        sup2.written(np.array([k % 2 == 0]))  # never saturated two cycles in a row: no trip


def test_super_twisting_integral_does_not_wind_up_while_saturated() -> None:
    tbg = tbg_poly(2, 1.0)
    e_i = np.array([1.0, 0.0])
    law = TBGSuperTwisting(tbg, 5.0, 10.0, [6.0], e_i)
    free = TBGSuperTwisting(tbg, 5.0, 10.0, [6.0], e_i)
    e = np.array([0.5, 0.0])  # behind the reference H e_i = (1, 0): s = K_fr eps_1 < 0, so v' = +k2
    for k in range(100):
        law.windup = 1.0  # saturated upward: v may not grow further
        law.step(k * 1e-3, e)
        free.step(k * 1e-3, e)
    assert law.v == 0.0
    assert free.v == pytest.approx(10.0 * 99e-3)
    law.windup = -1.0  # saturated the other way: growing v unwinds it, allowed
    law.step(0.1, e)
    assert law.v == pytest.approx(10.0 * 1e-3)


@pytest.mark.parametrize(("watchdog_s", "register"), [(0.01, 1), (0.02, 1), (0.021, 2), (0.3, 15), (0.0, 0)])
def test_the_watchdog_rounds_up_never_down_to_off(watchdog_s: float, register: int) -> None:
    from drivers.settings import watchdog_register

    assert watchdog_register(watchdog_s) == register
    assert register == (0 if watchdog_s == 0 else math.ceil(watchdog_s / 0.02 - 1e-9))


def test_a_watchdog_switched_off_is_warned_at_arm_time(base_cfg: AppConfig) -> None:
    cfg = with_overrides(base_cfg, experiment={"watchdog_s": 0.0, "hold_s": 0.2})
    res = virtual_experiment(cfg).execute()
    events = res.summary["events"]
    armed = next(i for i, e in enumerate(events) if e["text"].startswith("armed"))
    warned = next(i for i, e in enumerate(events) if "Bus Watchdog OFF" in e["text"])
    assert warned == armed + 1 and events[warned]["level"] == "warn"
    quiet = virtual_experiment(with_overrides(base_cfg, experiment={"hold_s": 0.2})).execute()
    assert not any("Bus Watchdog OFF" in e["text"] for e in quiet.summary["events"])
