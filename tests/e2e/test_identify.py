"""`tbg-hil identify` end to end: the real driver and dynamixel_sdk against the in-process emulator, in
virtual time, with the emulator's TRUE plant set apart from the config's defaults."""

from __future__ import annotations

import contextlib
import io
import json
import signal
import tomllib
from pathlib import Path
from typing import Any

import pytest

from hil.cli import main
from hil.clock import VirtualClock
from hil.config.app import load_config
from hil.identify import session
from hil.identify.session import IdentifyOptions, identify
from hil.runtime.outcome import ExitReason

ROOT = Path(__file__).resolve().parents[2]
FIG4 = str(ROOT / "configs" / "paper_fig4.toml")
GEAR_RATIO = 193.0  # MX-28: 193:1 (facts/dynamixel-mx28.md)

# The emulator's true plant against the configs' defaults (0.11 kg, 0.11 kg/s, 8.7e-8 kg m^2, 0.03 N m,
# 2.08 V s/rad): mass +40 %, damping -30 %, rotor inertia +30 %, Coulomb +40 %, a stiction peak of
# 0.055 N m (none by default) and k_e +15 %.
TRUE = {
    "mass": 0.154,
    "damping": 0.077,
    "rotor_inertia": 1.131e-7,
    "coulomb": 0.042,
    "stiction": 0.055,
    "k_e": 2.392,
}
PLANT = [
    f"emulator.plant.pendulum.mass={TRUE['mass']}",
    f"emulator.plant.pendulum.damping={TRUE['damping']}",
    f"emulator.plant.motor.rotor_inertia={TRUE['rotor_inertia']}",
    f"emulator.plant.friction.coulomb={TRUE['coulomb']}",
    f"emulator.plant.friction.stiction={TRUE['stiction']}",
    f"emulator.plant.motor.k_e={TRUE['k_e']}",
    "experiment.realtime=false",
]


def _cli(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def identified(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """One `tbg-hil identify` of the set-apart plant: its JSON, its fragment and where they are."""
    d = tmp_path_factory.mktemp("identify")
    params = d / "params.toml"
    code, out, err = _cli(
        ["identify", FIG4, "--virtual-time", "--json", "--out", str(params), "--plot", str(d), *PLANT]
    )
    assert code == 0, err
    return {"json": json.loads(out), "params": params, "toml": tomllib.loads(params.read_text()), "dir": d}


def test_identify_recovers_the_true_plant(identified: dict[str, Any]) -> None:
    frag = identified["toml"]
    model, motor = frag["model"], frag["motor"]
    assert model["mass"] == pytest.approx(TRUE["mass"], rel=0.05)
    assert model["damping"] == pytest.approx(TRUE["damping"], rel=0.05)
    assert model["rotor_inertia"] == pytest.approx(TRUE["rotor_inertia"] * GEAR_RATIO**2, rel=0.05)
    assert motor["k_e"] == pytest.approx(TRUE["k_e"], rel=0.05)
    assert motor["friction_coulomb"] == pytest.approx(TRUE["coulomb"], rel=0.10)
    assert abs(model["mount_angle"]) < 0.01
    assert frag["controller"]["velocity_truncated"] is True  # the emulator truncates (physics.velocity_units)
    report = identified["json"]
    assert report["breakaway_torque"] == pytest.approx(TRUE["stiction"], rel=0.10)
    assert report["velocity"]["offset_lsb"] == pytest.approx(-0.5, abs=0.1)
    assert report["servo_time_s"] < 60.0
    assert report["warnings"] == []
    assert (identified["dir"] / "identify.png").stat().st_size > 10_000


def test_fragment_header_names_the_servo_and_the_supply(identified: dict[str, Any]) -> None:
    head = identified["params"].read_text().splitlines()[:3]
    assert head[0].startswith("# tbg-hil identify, 20")
    assert "servo ID 1, model MX-28(2.0) (30)" in head[1] and "supply 12.0 V" in head[1]


def _moves(argv: list[str]) -> tuple[int, dict[str, Any], list[dict[str, Any]]]:
    code, out, _err = _cli(["run", FIG4, "--virtual-time", "--json", "comparison.laws=[]", *argv, *PLANT])
    summary = json.loads(out.splitlines()[-1])
    return code, summary, [s for s in summary["segments"] if s["phase"] == "MOVE"]


def test_theorem_3_2_settles_within_tau_s_with_the_identified_parameters_not_the_defaults(
    identified: dict[str, Any],
) -> None:
    code, summary, defaults = _moves([])
    # the default model misses on this plant, and the run says so: a limit stop or a missed target
    assert code != 0 and summary["exit_reason"] in ("limit", "missed_target"), summary["detail"]
    assert not any(m["settled_within_tau_s"] for m in defaults)
    code, summary, tuned = _moves(["--params", str(identified["params"])])
    assert code == 0 and summary["exit_reason"] == "completed", summary["detail"]
    assert len(tuned) == 4  # configs/paper_fig4.toml's four starts
    assert all(m["settled_within_tau_s"] for m in tuned)
    assert all(m["settling_time"] <= m["tau_s"] for m in tuned)


def test_sigint_in_the_middle_of_identification_ends_in_a_safe_stop(monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = load_config(FIG4, PLANT)
    clock = VirtualClock()
    seen: list[Any] = []
    emulator: list[Any] = []

    def hook(n: int) -> None:
        if n < 25_000 or seen:  # from 25 s on, the first cycle driving the joint at over 0.3 rad/s
            return
        state = emulator[0].servo(1).true_state()
        if state.torque_enable and abs(state.omega) > 0.3:
            seen.append((clock.now(), state))
            signal.raise_signal(signal.SIGINT)

    connector = session._connector

    def spy(*args: Any) -> Any:  # the emulator, to read its true state at the signal
        connect, bus = connector(*args)
        emulator.append(bus)
        return connect, bus

    monkeypatch.setattr(session, "_connector", spy)
    result = identify(cfg, IdentifyOptions(virtual_time=True), clock=clock, on_cycle=hook)
    t_signal, before = seen[0]
    assert before.torque_enable and abs(before.omega) > 0.3  # driving when the signal came
    assert result.reason is ExitReason.INTERRUPTED and result.exit_code == 130
    assert result.stop is not None and result.stop.confirmed
    truth = result.emulator.servo(1).true_state()
    assert not truth.torque_enable and truth.bridge_open
    assert clock.now() - t_signal < 0.01  # stopped at the next cycle, not at the end of a leg
    assert result.model_fit is None


def test_the_speed_limit_is_checked_every_cycle_and_stops_safely() -> None:
    cfg = load_config(FIG4, [*PLANT, "limits.speed_max=2.5"])  # the free swings reach ~3.5 rad/s
    result = identify(cfg, IdentifyOptions(virtual_time=True), clock=VirtualClock())
    assert result.reason is ExitReason.LIMIT and result.exit_code == 1
    assert "speed limit" in result.detail
    assert result.stop is not None and result.stop.confirmed
    assert not result.emulator.servo(1).true_state().torque_enable


def test_bad_input_is_one_line_and_exit_2(tmp_path: Path) -> None:
    code, _out, err = _cli(["identify", FIG4, "--virtual-time", "--max-duty", "5"])
    assert code == 2 and "--max-duty 5" in err and len(err.strip().splitlines()) == 1
    code, _out, err = _cli(["run", FIG4, "--params", str(tmp_path / "none.toml")])
    assert code == 2 and "no such file" in err and len(err.strip().splitlines()) == 1
    code, _out, err = _cli(["identify", "--virtual-time", "emulator.ids=[1]", "experiment.servo_id=3"])
    assert code == 2 and "servo ID 3 not found" in err and "torque never on" in err
    bad = tmp_path / "bad.toml"
    bad.write_text("[limits]\nspeed_max = 100.0\n")
    code, _out, err = _cli(["run", FIG4, "--params", str(bad)])
    assert code == 2 and "[limits]" in err


def test_mass_anchor_recovers_the_resistance_when_the_stall_torque_is_off_the_datasheet(
    tmp_path: Path,
) -> None:
    """A servo whose k_t/R is 14 % below the datasheet's (R = 10 ohm, not 8.6): with the pendulum's mass
    weighed (--anchor mass) the torque scale comes from gravity and R is measured."""
    rrd = tmp_path / "identify.rrd"
    argv = ["identify", FIG4, "--virtual-time", "--json", "--anchor", "mass", "--rerun", f"save={rrd}"]
    code, out, err = _cli(
        [*argv, f"model.mass={TRUE['mass']}", "emulator.plant.motor.resistance=10.0", *PLANT]
    )
    assert code == 0, err
    got = {e["key"]: e for e in json.loads(out)["estimates"]}
    assert got["motor.R"]["value"] == pytest.approx(10.0, rel=0.05) and got["motor.R"]["source"] == "fit"
    assert got["model.mass"]["source"].startswith("fixed")
    assert got["model.rotor_inertia"]["value"] == pytest.approx(
        TRUE["rotor_inertia"] * GEAR_RATIO**2, rel=0.05
    )
    assert got["model.damping"]["value"] == pytest.approx(TRUE["damping"], rel=0.05)
    assert got["motor.k_e"]["value"] == pytest.approx(TRUE["k_e"], rel=0.05)
    assert rrd.stat().st_size > 10_000  # --rerun save: the fit against the data as time series


def test_a_plant_with_less_viscous_loss_than_the_config_writes_no_negative_drag_and_run_accepts_it(
    tmp_path: Path,
) -> None:
    """Issue 24's reproduction: the true joint's viscous term (k l^2 + b_f = 0.002 + 0.002 N m s/rad) is
    below the config's friction_viscous (0.005). Only the sum is observable: identify writes it whole as
    the gear's term with the drag at 0, and `run --params` accepts the file."""
    out = tmp_path / "a.toml"
    plant = [
        "emulator.plant.pendulum.mass=0.08",
        "emulator.plant.pendulum.damping=0.05",
        "emulator.plant.friction.coulomb=0.02",
        "emulator.plant.friction.viscous=0.002",
        # identify fits the rigid Coulomb-viscous model and b_true below is that model's term: the emulated
        # MX-28's default 0.33 deg play is pinned off (with it the fit gives 0.00489, not 0.004 +- 10 %)
        "emulator.plant.friction.backlash=0",
    ]
    pendulum = str(ROOT / "configs" / "pendulum.toml")
    argv = ["identify", pendulum, "--emulator", "--virtual-time", "--json", "--out", str(out), *plant]
    code, _, err = _cli(argv)
    assert code == 0, err
    frag = tomllib.loads(out.read_text())
    assert frag["model"]["damping"] == 0.0
    b_true = 0.05 * 0.2**2 + 0.002
    assert frag["motor"]["friction_viscous"] == pytest.approx(b_true, rel=0.1)
    assert all(v >= 0 for v in (frag["model"]["mass"], frag["model"]["rotor_inertia"], frag["motor"]["R"]))
    cfg = load_config(pendulum, [*session_params(out), *plant])  # what `run --params` does
    assert cfg.model.damping == 0.0


def session_params(path: Path) -> list[str]:
    from hil.identify.report import params_overrides

    return params_overrides(path)
