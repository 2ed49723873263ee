"""One exit-code rule (issue 26, item 2), through the CLI as a user meets it: an unconfirmed stop is 4
whatever fails afterwards (stdout closed by `| head`, the terminal gone), an output error never turns a
run's code into another, never a traceback; a servo never armed is never an unconfirmed stop; "refused
before torque on" only when torque never went on.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from hil.config.app import AppConfig, with_overrides
from hil.runtime.outcome import STOP_UNCONFIRMED_EXIT, ExitReason
from tests.e2e.conftest import virtual_experiment
from tests.e2e.test_realtime_pty import BAUD, ROOT, TBG_HIL, short_config
from tests.e2e.test_stop_pty import start_emulator, stop_emulator, wait_cycling

linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs Linux ptys")


def _run(pty: str, config: Path, record: Path, *extra: str, stdout: object = subprocess.PIPE):
    return subprocess.Popen(
        [*TBG_HIL, "run", str(config), "--port", pty, "--record", str(record), *extra],
        stdout=stdout, stderr=subprocess.PIPE, text=True, cwd=record.parent,
    )  # fmt: skip


@linux
@pytest.mark.parametrize("kill_emulator", [True, False])
def test_stdout_closed_by_head_keeps_the_runs_code(tmp_path: Path, kill_emulator: bool) -> None:
    """`tbg-hil run --port PTY | head -1`: head reads the banner and goes. Emulator killed mid-run: the
    stop cannot be confirmed, 4 (not the 2 of the lost output); a speed-limit run: 1 stays 1."""
    emu, pty = start_emulator(tmp_path)
    config = short_config(tmp_path, 3.0, 1.0)
    record = tmp_path / "run.parquet"
    extra = () if kill_emulator else ("limits.speed_max=0.3",)
    try:
        proc = _run(pty, config, record, *extra)
        assert proc.stdout is not None and proc.stderr is not None
        proc.stdout.readline()  # `head -1`
        proc.stdout.close()
        if kill_emulator:
            wait_cycling(proc, record)
            os.kill(emu.pid, signal.SIGKILL)
            emu.wait(10)
        err = proc.stderr.read()
        proc.wait(60)
    finally:
        if emu.poll() is None:
            stop_emulator(emu)
    assert "Traceback" not in err, err
    summary = json.loads(record.with_suffix(".json").read_text())
    if kill_emulator:
        assert summary["safe_stop"]["confirmed"] is False
        assert proc.returncode == STOP_UNCONFIRMED_EXIT, err
    else:
        assert summary["exit_reason"] == "limit", summary["detail"]
        assert proc.returncode == 1, err
    assert "the output was closed" in err


@linux
@pytest.mark.parametrize("kill_emulator", [False, True])
def test_a_closed_terminal_is_143_or_4_and_never_a_traceback(tmp_path: Path, kill_emulator: bool) -> None:
    """The output on a terminal that goes away (its master closed, SIGHUP sent as the kernel does): the
    summary cannot be printed (EIO); the exit code is the signal's, 4 if the stop was not confirmed."""
    emu, pty = start_emulator(tmp_path)
    config = short_config(tmp_path, 3.0, 1.0)
    record = tmp_path / "run.parquet"
    master, slave = os.openpty()
    try:
        proc = _run(pty, config, record, stdout=slave)
        os.close(slave)
        wait_cycling(proc, record)
        if kill_emulator:
            os.kill(emu.pid, signal.SIGKILL)
            emu.wait(10)
        os.close(master)  # the terminal is gone
        proc.send_signal(signal.SIGHUP)
        _out, err = proc.communicate(timeout=60)
    finally:
        if emu.poll() is None:
            stop_emulator(emu)
    assert "Traceback" not in err, err
    summary = json.loads(record.with_suffix(".json").read_text())
    if kill_emulator:
        assert proc.returncode == STOP_UNCONFIRMED_EXIT, (summary["exit_reason"], err)
    else:
        assert summary["exit_reason"] == "terminated", summary["detail"]
        assert proc.returncode == 143, err


@linux
def test_a_servo_never_found_is_not_an_unconfirmed_stop(tmp_path: Path) -> None:
    """An emulator serving ID 2 while the run expects ID 1: set-up error, exit 2 (the JSON says 2 too);
    no "NOT CONFIRMED", no "Bus Watchdog left armed" for a servo that never answered."""
    emu = subprocess.Popen(
        [*TBG_HIL, "emulate", "--ids", "2", "--baud", str(BAUD), "--config",
         str(ROOT / "configs" / "pendulum.toml")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
    )  # fmt: skip
    try:
        assert emu.stdout is not None
        pty = emu.stdout.readline().strip()
        proc = subprocess.run(
            [*TBG_HIL, "run", str(short_config(tmp_path, 3.0, 1.0)), "--port", pty, "--json"],
            capture_output=True, text=True, cwd=tmp_path, timeout=120,
        )  # fmt: skip
    finally:
        stop_emulator(emu)
    assert proc.returncode == 2, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["exit_reason"] == "setup_error" and summary["exit_code"] == 2
    stop = summary["safe_stop"]  # nothing armed: either nothing to stop (confirmed) or said so
    assert stop["confirmed"] or stop["torque_sent"] is False
    assert "NOT CONFIRMED" not in proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr


def test_torque_on_then_the_read_back_lost_is_not_refused_before_torque_on(
    base_cfg: AppConfig, tmp_path: Path
) -> None:
    """Torque Enable 1 reaches the servo, then the servo goes mute (its TX line broken): the enable's
    read-back times out. Torque went on, so this is not `setup_error` ("refused before torque on"), and
    since the stop cannot be confirmed either, the exit code is 4."""
    exp = virtual_experiment(with_overrides(base_cfg, experiment={"hold_s": 0.2}), tmp_path / "r.parquet")
    bus = exp.emulator  # the in-process emulated bus
    receive = bus.receive

    def mute_once_armed(data: bytes, baud: int, t: float | None = None) -> None:
        receive(data, baud, t)
        if bus.servos[0].register("Torque Enable") == 1:
            bus.faults.mute(bus.servos[0].id)

    bus.receive = mute_once_armed
    res = exp.execute()
    assert res.reason is not ExitReason.SETUP_ERROR, res.detail
    assert res.reason is ExitReason.COMM_LOST, res.detail
    assert res.torque_sent and res.exit_code == STOP_UNCONFIRMED_EXIT
    assert res.summary["exit_code"] == STOP_UNCONFIRMED_EXIT


def test_identify_with_its_final_stop_unconfirmed_exits_4(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """`tbg-hil identify`: the sequence completes, then the servo goes silent as the final safe stop reads
    Torque Enable back (an emulator killed there). The fit is still printed, but the exit code is 4 (it was
    0), the JSON says 4, and stderr says to check the servo."""
    import contextlib
    import io

    from hil.cli import main
    from hil.identify import session

    buses: list[object] = []
    connector, run_sequence = session._connector, session.run_sequence

    def keep_bus(*args: object) -> object:
        connect, bus = connector(*args)
        buses.append(bus)
        return connect, bus

    def then_mute(rig: object, spec: object) -> object:
        record = run_sequence(rig, spec)
        buses[0].faults.mute(1)  # type: ignore[attr-defined]
        return record

    monkeypatch.setattr(session, "_connector", keep_bus)
    monkeypatch.setattr(session, "run_sequence", then_mute)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["identify", "--virtual-time", "--json", "--out", str(tmp_path / "p.toml"),
                     "experiment.realtime=false"])  # fmt: skip
    assert code == STOP_UNCONFIRMED_EXIT, err.getvalue()
    summary = json.loads(out.getvalue())
    assert summary["exit_code"] == STOP_UNCONFIRMED_EXIT and summary["safe_stop"]["confirmed"] is False
    assert "NOT CONFIRMED" in err.getvalue()
