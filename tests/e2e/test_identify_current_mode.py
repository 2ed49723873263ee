"""`tbg-hil identify` on servos that run in current mode (issue 22): the XM430-W350, MX-64(2.0) and
XL330-M288 configs (actuation "current"). identify drives the joint by duty, so it switches the servo to
PWM mode (Operating Mode 16) for its experiments and writes the Operating Mode it found back once torque
is off (drivers/operating_mode.py). The real driver and dynamixel_sdk against the in-process emulator,
in virtual time, with the emulator's TRUE plant set apart from the configs' defaults."""

from __future__ import annotations

import contextlib
import io
import json
import tomllib
from pathlib import Path
from typing import Any

import pytest

from hil.cli import main
from hil.identify import session
from sim_backend.firmware_models import firmware_model

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = {"XM430-W350": "xm430.toml", "MX-64(2.0)": "mx64.toml", "XL330-M288": "xl330.toml"}
CURRENT_MODE, PWM_MODE = 0, 16  # Operating Mode (11), X series / MX(2.0) e-manual


def _truth(name: str) -> dict[str, float]:
    """The set-apart plant (against the configs' 0.11 kg, 0.11 kg/s, 0.03 N m and the model's own motor):
    mass +40 %, damping -30 %, Coulomb +40 %, k_e +15 %, rotor inertia +30 %; the rotor inertia the
    fragment reports is the joint's, J_rotor N^2."""
    m = firmware_model(name).motor
    return {
        "mass": 0.154,
        "damping": 0.077,
        "coulomb": 0.042,
        "k_e": 1.15 * m.k_e,
        "rotor": 1.3 * m.rotor_inertia,
        "rotor_joint": 1.3 * m.rotor_inertia * m.gear_ratio**2,
    }


def _plant(name: str) -> list[str]:
    t = _truth(name)
    return [
        f"emulator.plant.pendulum.mass={t['mass']}",
        f"emulator.plant.pendulum.damping={t['damping']}",
        f"emulator.plant.friction.coulomb={t['coulomb']}",
        f"emulator.plant.motor.k_e={t['k_e']}",
        f"emulator.plant.motor.rotor_inertia={t['rotor']}",
        # identify's model has no gear play (as tests/e2e/test_identify.py's rig): with the XM430's and
        # MX-64's datasheet play, the configs' default since issue 22, it warns of unmodelled dynamics
        # (residual 72-200 x the quantization's) and its Coulomb friction is 7-13 % low; that warning is
        # test_identify_on_a_servo_with_play_warns_of_unmodelled_dynamics's
        "emulator.plant.friction.backlash=0",
        "experiment.realtime=false",
    ]


def _cli(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module", params=sorted(CONFIGS))
def identified(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """One `tbg-hil identify CONFIG --emulator --virtual-time` per model, on a servo left in current mode
    (Operating Mode 0, as a `run` leaves it); the modes seen at set-up and at the end."""
    name = request.param
    mp = pytest.MonkeyPatch()
    seen: dict[str, Any] = {}
    connector = session._connector

    def spy(*args: Any) -> Any:
        connect, bus = connector(*args)
        bus.servo(1).poke("Operating Mode", CURRENT_MODE)
        seen["bus"] = bus

        def connect_and_look() -> Any:
            group = connect()
            enable = group.enable

            def enable_and_look() -> None:  # each experiment's torque-on, after configure
                enable()
                seen.setdefault("during", set()).add(bus.servo(1).register("Operating Mode"))

            group.enable = enable_and_look
            return group

        return connect_and_look, bus

    mp.setattr(session, "_connector", spy)
    params = tmp_path_factory.mktemp("identify") / "params.toml"
    config = str(ROOT / "configs" / CONFIGS[name])
    argv = ["identify", config, "--emulator", "--virtual-time", "--json", "--out", str(params)]
    try:
        code, out, err = _cli([*argv, *_plant(name)])
    finally:
        mp.undo()
    assert code == 0, err
    servo = seen["bus"].servo(1)
    return {
        "name": name,
        "config": config,
        "json": json.loads(out),
        "params": params,
        "toml": tomllib.loads(params.read_text()),
        "during": seen["during"],
        "after": servo.register("Operating Mode"),
        "torque_after": servo.true_state().torque_enable,
    }


def test_identify_switches_to_pwm_mode_and_restores_current_mode(identified: dict[str, Any]) -> None:
    assert identified["during"] == {PWM_MODE}
    assert identified["after"] == CURRENT_MODE and not identified["torque_after"]
    assert identified["json"]["safe_stop"]["confirmed"] is True


def test_identify_recovers_the_true_plant_of_a_current_mode_servo(identified: dict[str, Any]) -> None:
    """Each estimate within 5 % of the truth (tests/e2e/test_identify.py's bound for the MX-28), or within
    its own stated 95 % interval where that is wider (the XL330's damping: a 0.2 N m servo barely swings
    the pendulum, so the drag is poorly seen)."""
    t = _truth(identified["name"])
    got = {e["key"]: e for e in identified["json"]["estimates"]}
    want = {
        "model.mass": t["mass"],
        "model.damping": t["damping"],
        "model.rotor_inertia": t["rotor_joint"],
        "motor.k_e": t["k_e"],
        "motor.friction_coulomb": t["coulomb"],
    }
    for key, truth in want.items():
        e = got[key]
        assert e["source"].startswith("fit"), key
        assert abs(e["value"] - truth) <= max(0.05 * truth, e["half_width"]), (key, e["value"], truth)
    assert abs(got["model.mount_angle"]["value"]) < 0.01
    head = identified["params"].read_text().splitlines()[1]
    assert f"model {identified['name']} (" in head


def test_run_with_the_identified_params_completes_in_current_mode(identified: dict[str, Any]) -> None:
    if identified["name"] != "XM430-W350":
        pytest.skip("one run --params is enough: the fragment's keys are the same for every model")
    argv = ["run", identified["config"], "--virtual-time", "--json", "--params", str(identified["params"])]
    code, out, err = _cli([*argv, *_plant(identified["name"])])
    summary = json.loads(out.splitlines()[-1])
    assert code == 0 and summary["exit_reason"] == "completed", (summary["detail"], err)
    assert summary["settled_within_tau_s"] and summary["settling_time"] <= summary["tau_s"]


def test_identify_on_a_servo_with_play_warns_of_unmodelled_dynamics() -> None:
    """The XM430 config's own plant, its datasheet 0.25 deg play on: identify's rigid model cannot explain
    the gear's free travel, and the report says so rather than passing its numbers off as a fit."""
    config = str(ROOT / "configs" / "xm430.toml")
    code, out, err = _cli(
        ["identify", config, "--emulator", "--virtual-time", "--json", "experiment.realtime=false"]
    )
    assert code == 0, err
    warnings = json.loads(out)["warnings"]
    assert any("unmodelled dynamics" in w for w in warnings), warnings
