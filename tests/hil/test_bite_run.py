"""hil.runtime.run's pieces on a built (real) run of the shipped pendulum, each against the rule written
here (issue 28, round 6): the recording's size from the horizon, the supply-sag note at its threshold,
the stall note's threshold, wording and blame, the driver's guess found down an exception chain, the
exit code of an unconfirmed stop, a recording that failed at the final flush; and one short run in
virtual time for the arm sequence's events and the result it returns.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from drivers.errors import WatchdogTripped
from hil.clock import VirtualClock
from hil.config.app import load_config, with_overrides
from hil.runtime.outcome import STOP_UNCONFIRMED_EXIT, ExitReason, StopRun
from hil.runtime.run import Run, RunResult, _driver_guess
from hil.telemetry.schema import Phase
from hil.wiring.experiment import RunOptions, build_experiment

ROOT = Path(__file__).resolve().parents[2]


def _run(duration: float | None = None, **experiment: object) -> Run:
    cfg = load_config(ROOT / "configs" / "pendulum.toml")
    cfg = with_overrides(cfg, experiment={"realtime": False, **experiment})
    return build_experiment(cfg, RunOptions(virtual_time=True, duration=duration), clock=VirtualClock()).run


@pytest.mark.parametrize(("duration", "rows"), [(None, 65 * 1000 + 16), (2.0, 7 * 1000 + 16), (100.0, 65016)])
def test_the_recording_holds_the_horizon_plus_5_s(duration: float | None, rows: int) -> None:
    run = _run(duration)  # max_run_s = 60 s in the shipped [limits]
    assert run.cycles.max_rows == rows and run.timing.capacity == rows
    assert run.period == 1e-3 and run.supervisor.duration == duration


def _voltages(run: Run, volts: list[float]) -> None:
    for k, v in enumerate(volts):
        run.cycles.append(k * 1e-3, Phase.MOVE, {"voltage": np.array([v])}, (0.0, 0.0, 0.0))


@pytest.mark.parametrize(
    ("volts", "note"),
    [
        ([12.0, 11.0, 10.2, 11.5], None),  # 15 % exactly: not more than 15 %
        ([12.0, 11.0, 10.19, 11.5], "supply sagged to 10.2 V from 12.0 V at the start (more than 15%)"),
        ([math.nan, 0.0, 11.0, 9.3], "supply sagged to 9.3 V from 11.0 V"),  # from the first valid reading
        ([12.0, math.nan, 0.0], None),  # one valid reading: nothing to compare
        ([12.0, 0.5], "supply sagged to 0.5 V from 12.0 V"),  # a brown-out's 0.5 V is a reading, 0 V none
    ],
)
def test_a_supply_that_sagged_more_than_15_percent_is_noted(volts: list[float], note: str | None) -> None:
    run = _run()
    _voltages(run, volts)
    run._supply_sag()
    if note is None:
        assert run.notes == [] and run.events == []
    else:
        assert len(run.notes) == 1 and run.notes[0].startswith(note)
        assert run.notes[0].endswith("assumed; check the power supply and its leads")
        assert run.events[-1][1:] == (run.notes[0], "warn")


def _timed(
    run: Run, starts: list[float], io: tuple[float, float] = (0.0, 0.0), t_end: float | None = None
) -> None:
    for t in starts:
        run.timing.record(t, io[0], 0.0, io[1], 0.0)
    run.timing.t_end = t_end


def test_a_stall_of_20_ms_is_noted_and_19_ms_is_not() -> None:
    run = _run()
    _timed(run, [0.0, 0.001, 0.020, 0.021])
    assert run._stall(ExitReason.COMPLETED, "done") == "done" and run.notes == []
    run = _run()
    _timed(run, [0.0, 0.001, 0.026, 0.027], io=(0.001, 0.001))
    assert run._stall(ExitReason.COMPLETED, "done") == "done"  # a run that survived: noted, not blamed
    assert run.notes == [
        "the loop did not run for 25 ms from t = 0.001 s (on the clock, 24 deadlines missed): the process "
        "was stalled (SIGSTOP, a VM pause, swapping, an overloaded machine), not the bus"
    ]


def test_a_stall_inside_a_bus_transfer_says_either_and_names_the_end_of_a_faulted_run() -> None:
    run = _run()
    trip = WatchdogTripped(1, 0.05, 0.1)
    assert trip.guess
    run.ended_by = StopRun(ExitReason.WATCHDOG, "tripped")
    run.ended_by.__cause__ = trip
    _timed(run, [0.0, 0.001, 0.041], io=(0.015, 0.010), t_end=0.0415)  # 40 ms, 25 of it in read + write
    detail = run._stall(ExitReason.WATCHDOG, "servo ID 1 bus watchdog tripped" + trip.guess + ": stopped")
    text = (
        "the loop did not run for 40 ms from t = 0.001 s (on the clock, 39 deadlines missed): 25 ms of it "
        "inside one bus read or write: a stalled USB adapter (or the in-process emulator's catch-up), or "
        "the process was stalled during it"
    )
    assert run.notes == [text]
    assert detail == f"servo ID 1 bus watchdog tripped: stopped; {text}"  # the guess replaced by the clock's
    after = [0.0, 0.001, 0.041, *np.arange(0.042, 0.2905, 0.001)]  # the loop ran on to 0.29 s
    far = _run()
    _timed(far, after, t_end=0.2920)  # ended 0.251 s after the stall: not its cause
    assert far._stall(ExitReason.WATCHDOG, "tripped") == "tripped" and len(far.notes) == 1
    near = _run()
    _timed(near, after, t_end=0.2909)
    assert near._stall(ExitReason.WATCHDOG, "tripped").startswith("tripped; the loop did not run for 40 ms")
    assert near._stall(ExitReason.COMPLETED, "done") == "done"  # a fault's detail only


def test_the_drivers_guess_is_found_down_a_short_chain() -> None:
    trip = WatchdogTripped(1, 0.05, 0.1)
    assert _driver_guess(trip) == trip.guess != ""
    chain: BaseException = trip
    for k in range(7):
        outer = StopRun(ExitReason.WATCHDOG, str(k))
        if k % 2:
            outer.__cause__ = chain
        else:
            outer.__context__ = chain
        chain = outer
    assert _driver_guess(chain) == trip.guess  # 7 links up
    top = StopRun(ExitReason.WATCHDOG, "8")
    top.__cause__ = chain
    assert _driver_guess(top) == ""  # more than 8 links: not looked for
    assert _driver_guess(None) == "" and _driver_guess(StopRun(ExitReason.LIMIT, "x")) == ""


@pytest.mark.parametrize(("reason", "code"), [(ExitReason.COMPLETED, 0), (ExitReason.INTERRUPTED, 130)])
def test_an_unconfirmed_stop_exits_4_whatever_the_reason(reason: ExitReason, code: int) -> None:
    run = _run()
    confirmed = RunResult(reason, "", np.zeros((0, 1)), run._stats())
    assert confirmed.exit_code == code and confirmed.stop_confirmed and not confirmed.torque_sent
    unconfirmed = RunResult(reason, "", np.zeros((0, 1)), run._stats(), stop_confirmed=False)
    assert unconfirmed.exit_code == STOP_UNCONFIRMED_EXIT == 4
    assert run._confirmed()  # nothing stopped yet: not this run's concern


@pytest.mark.parametrize("confirmed", [True, False])
def test_a_recording_that_failed_at_the_last_flush_ends_the_run_recording_error(confirmed: bool) -> None:
    run = _run()
    summary = {"exit_reason": "completed", "detail": "x", "exit_code": 0, "events": [{"t": 0.0}]}
    reason, detail = run._recording_failed(summary, "disk full", confirmed)
    assert (reason, detail) == (ExitReason.RECORDING_ERROR, "disk full")
    t = run.events[-1][0]
    assert run.events[-1][1:] == ("recording_error: disk full", "error")
    assert summary == {
        "exit_reason": "recording_error",
        "detail": "disk full",
        "exit_code": ExitReason.RECORDING_ERROR.exit_code if confirmed else 4,
        "events": [{"t": 0.0}, {"t": t, "text": "recording_error: disk full", "level": "error"}],
    }


def test_a_short_run_arms_at_goal_pwm_0_and_returns_what_it_did() -> None:
    run = _run(duration=0.05)
    run.spec = dataclasses.replace(run.spec, arm_warnings=("w1",))
    res = run.execute()
    assert res.reason is ExitReason.DURATION and res.exit_code == 0 and res.stop_confirmed and res.torque_sent
    texts = [(text, level) for _t, text, level in run.events]
    clamp = next(i for i, (x, _l) in enumerate(texts) if x.startswith("torque clamp "))
    armed = texts.index(("armed: torque on at Goal PWM 0", "info"))
    assert clamp < armed and texts[armed + 1] == ("w1", "warn")
    assert texts[clamp][0].endswith(" N m at 12.0 V")
    assert float(texts[clamp][0].split()[2].rstrip(",")) == pytest.approx(run.supervisor.tau_max[0], abs=5e-4)
    assert texts[-1][0].startswith("safe stop: duration: ")
    # the first row is the first valid read, in the joint's coordinates, then the loop's cycles
    state = res.columns.index("state")
    assert res.rows[0, state] == float(Phase.FIRST_READ) and np.all(
        res.rows[1:, state] != float(Phase.FIRST_READ)
    )
    assert res.summary["exit_code"] == 0 and res.summary["exit_reason"] == "duration"
    assert res.stats.cycles == run.timing.n and res.rows.shape[0] == run.cycles.n
    assert run.record().t_arm == run.supervisor.t_arm and run.record().torque_sent


def test_a_stall_of_exactly_20_ms_is_noted_and_a_long_one_counted_in_ms() -> None:
    run = _run()
    _timed(run, [0.0, 0.02, 0.021])  # 0.02 - 0.0 is exactly 20 ms in binary
    run._stall(ExitReason.COMPLETED, "done")
    assert run.notes == [
        "the loop did not run for 20 ms from t = 0.000 s (on the clock, 19 deadlines missed): the process "
        "was stalled (SIGSTOP, a VM pause, swapping, an overloaded machine), not the bus"
    ]
    run = _run()
    _timed(run, [0.0, 1.0, 1.001], io=(0.6, 0.39))  # 990 ms of the 1000 inside the read and write
    run._stall(ExitReason.COMPLETED, "done")
    assert run.notes[0].startswith(
        "the loop did not run for 1000 ms from t = 0.000 s (on the clock, 999 deadlines missed): 990 ms of "
        "it inside one bus read or write"
    )


def test_a_stall_that_reaches_within_250_ms_of_a_faults_end_is_named() -> None:
    run = _run()
    _timed(run, [0.0, 0.25], t_end=0.5)  # it ended at 0.25 s, exactly 250 ms before the end
    assert run._stall(ExitReason.WATCHDOG, "tripped").startswith("tripped; the loop did not run for 250 ms")
    run = _run()
    _timed(run, [0.0, 0.03])  # the loop's end not set: the clock's now (0 s here) stands for it
    assert run._stall(ExitReason.WATCHDOG, "tripped").startswith("tripped; the loop did not run for 30 ms")
