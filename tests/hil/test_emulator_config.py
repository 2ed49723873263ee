"""The [emulator] table -> sim_backend.EmulatorConfig: every part built, bad values named by file and key."""

from __future__ import annotations

import pytest

from hil.clock import VirtualClock
from hil.config.emulator import emulator_config, plant_params
from hil.errors import ConfigError
from sim_backend.plant import FrictionParams, InertiaLoad, MotorParams, PendulumLoad, PhysicsParams
from sim_backend.supply import SupplyConfig
from sim_backend.transport import build_bus


def test_full_emulator_table() -> None:
    cfg = emulator_config(
        {
            "ids": [1, 2],
            "protocol": 2,
            "baud": 1_000_000,
            "latency_ms": 0.5,
            "wire_timing": False,
            "faults": {"seed": 3, "drop_reply": 0.1, "drop_instruction": 0.2, "late_replies": "next_request"},
            "plant": {"pendulum": {"mass": 0.2}, "motor": {"supply_voltage": 11.1}},
            "supply": {"sag_to_v": 10.5, "sag_time_s": 2.0, "brown_out_v": 6.0},
        },
        "rig.toml",
    )
    assert cfg.ids == (1, 2) and cfg.baud == 1_000_000 and cfg.faults.drop_reply == 0.1
    assert isinstance(cfg.plant.load, PendulumLoad) and cfg.plant.load.mass == 0.2
    assert cfg.faults.drop_instruction == 0.2 and cfg.faults.late_replies == "next_request"
    assert cfg.plant.motor.supply_voltage == 11.1
    assert cfg.supply == SupplyConfig(sag_to_v=10.5, sag_time_s=2.0, brown_out_v=6.0)
    bus = build_bus(cfg, VirtualClock())
    assert [s.id for s in bus.servos] == [1, 2] and bus.servo(2).baud == 1_000_000


@pytest.mark.parametrize(
    ("table", "key"),
    [
        ({"idz": [1]}, "emulator.idz"),
        ({"baud": 12345}, "emulator.baud"),
        ({"protocol": 3}, "emulator.protocol"),
        ({"ids": [1, 1]}, "emulator.ids"),
        ({"ids": [253]}, "emulator.ids"),
        ({"faults": {"drop_reply": 1.5}}, "emulator.faults.drop_reply"),
        ({"plant": {"pendulum": {"mass": -1.0}}}, "emulator.plant.pendulum.mass"),
        ({"faults": {"late_replies": "later"}}, "emulator.faults.late_replies"),
        ({"faults": {"corrupt_instruction": -0.1}}, "emulator.faults.corrupt_instruction"),
        ({"supply": {"sag_to_v": -1.0}}, "emulator.supply.sag_to_v"),
        ({"supply": {"sag_time_s": 1.0}}, "emulator.supply"),  # a sag time without the voltage it ends at
        ({"supply": {"brown_out": 6.0}}, "emulator.supply.brown_out"),
    ],
)
def test_bad_values_name_file_and_key(table: dict, key: str) -> None:
    with pytest.raises(ConfigError) as exc:
        emulator_config(table, "rig.toml")
    assert exc.value.where == "rig.toml" and exc.value.key == key


def test_from_mapping_builds_every_part():
    p = plant_params(
        {
            "motor": {"supply_voltage": 11.1, "rotor_inertia": 1e-7},
            "friction": {"coulomb": 0.05, "viscous": 0.02, "stiction": 0.08},
            "pendulum": {"mass": 0.2, "length": 0.15, "mount_angle": 1.0},
            "step": 5e-5,
            "thermal_time_constant": 100.0,
        },
        "plant.toml",
    )
    assert p.motor == MotorParams(supply_voltage=11.1, rotor_inertia=1e-7)
    assert p.friction == FrictionParams(coulomb=0.05, viscous=0.02, stiction=0.08)
    assert p.load == PendulumLoad(mass=0.2, length=0.15, mount_angle=1.0)
    assert p.step == 5e-5 and p.thermal_time_constant == 100.0
    assert plant_params({}, "x.toml") == PhysicsParams()
    assert plant_params({"inertia": {"inertia": 0.01}}, "x.toml").load == InertiaLoad(0.01)
    assert plant_params({"inertia": 0.01}, "x.toml").load == InertiaLoad(0.01)


@pytest.mark.parametrize(
    ("section", "key"),
    [
        ({"motor": {"kt": 1.8}}, "emulator.plant.motor.kt"),
        ({"pendulum": {"mass": -0.11}}, "emulator.plant.pendulum.mass"),
        ({"pendulm": {}}, "emulator.plant.pendulm"),
        ({"step": 1e-3}, "emulator.plant.step"),
        ({"inertia": {"inertia": -1.0}}, "emulator.plant.inertia.inertia"),
        ({"inertia": 1e-3, "pendulum": {}}, "emulator.plant.inertia"),
        ({"motor": {"resistance": "8.6"}}, "emulator.plant.motor.resistance"),
        ({"friction": {"coulomb": 0.05, "stiction": 0.01}}, "emulator.plant.friction"),
        ({"friction": {"smoothing_velocity": 1e-7}}, "emulator.plant"),
        ({"friction": {"backlash": 0.005}, "inertia": 0.0}, "emulator.plant"),
        ({"friction": {"backlash": -0.005}}, "emulator.plant.friction.backlash"),
    ],
)
def test_from_mapping_errors_name_the_key(section, key):
    with pytest.raises(ConfigError) as info:
        plant_params(section, "configs/pendulum.toml", prefix="emulator.plant.")
    assert info.value.key == key
    assert "configs/pendulum.toml" in str(info.value) and key in str(info.value)


# The e-manual's "Backlash" rows (ROBOTIS-GIT/emanual _data/dxl_mx_info.yml, dxl_x_info.yml), in degrees;
# None where it says "N/A".
DATASHEET_PLAY_DEG = {
    "MX-28(2.0)": 0.33,
    "MX-64(2.0)": 0.33,
    "MX-106(2.0)": 0.33,
    "XM430-W350": 0.25,
    "XL430-W250": None,
    "XL330-M288": None,
    "XC330-M288": None,
}


@pytest.mark.parametrize(("model", "deg"), DATASHEET_PLAY_DEG.items())
def test_a_single_joint_has_its_models_datasheet_backlash_by_default(model: str, deg: float | None) -> None:
    play = emulator_config({"model": model}, "rig.toml").plant.friction.backlash
    assert play == (0.0 if deg is None else pytest.approx(deg * 3.141592653589793 / 180.0, rel=1e-12))


def test_the_default_emulator_is_the_mx28_with_its_play_and_the_play_acts() -> None:
    """No [emulator] keys at all (the README's `tbg-hil run`, `tbg-hil emulate`): the MX-28 with 0.33 deg,
    and its servo's physics is a dead band: a small duty from rest turns the gear, not the pendulum."""
    cfg = emulator_config({}, "rig.toml")
    assert cfg.model == "MX-28(2.0)"
    assert cfg.plant.friction.backlash == pytest.approx(0.33 * 3.141592653589793 / 180.0, rel=1e-12)
    physics = build_bus(cfg, VirtualClock()).servos[0].physics
    s = physics.advance_to(2e-3, 0.3)
    assert s.theta == 0.0 and 0.0 < physics.gear_angle < cfg.plant.friction.backlash / 2


@pytest.mark.parametrize(
    ("table", "why"),
    [
        ({"plant": {"friction": {"backlash": 0.0}}}, "the table's own key wins"),
        ({"plant": {"friction": {"backlash": 0.001}}}, "the table's own key wins"),
        ({"plant": {"preset": "bam-mx64-m6"}}, "a published BAM fit has no gear play"),
        ({"plant": {"inertia": 0.0}}, "a bare rotor has no load side for the play"),
        ({"plant": {"motor": {"rotor_inertia": 0.0}}}, "no gear side"),
        ({"ids": [1, 2], "arm": {}}, "the coupled arm refuses backlash"),
        ({"ids": [1, 2], "chain": {"urdf": "arm2"}}, "the URDF chain refuses backlash"),
    ],
)
def test_where_the_datasheet_play_is_not_the_default(table: dict, why: str) -> None:
    want = table.get("plant", {}).get("friction", {}).get("backlash", 0.0)
    assert emulator_config(table, "rig.toml").plant.friction.backlash == want, why


def test_a_preset_takes_the_play_from_the_table() -> None:
    cfg = emulator_config({"plant": {"preset": "bam-mx64-m1", "friction": {"backlash": 0.002}}}, "rig.toml")
    assert cfg.plant.friction.backlash == 0.002


def test_a_plant_the_default_play_does_not_fit_names_the_backlash_key() -> None:
    """A load so light that the two-inertia contact is too stiff for the 0.1 ms step: the error says the
    default play is the cause and how to turn it off; a plant unfit without it keeps its own message."""
    with pytest.raises(ConfigError) as info:
        emulator_config({"plant": {"inertia": 1e-7}}, "rig.toml")
    assert info.value.key == "emulator.plant.friction.backlash" and "backlash = 0" in str(info.value)
    assert emulator_config({"plant": {"inertia": 1e-7, "friction": {"backlash": 0}}}, "r").plant
    with pytest.raises(ConfigError) as info:
        emulator_config({"plant": {"friction": {"smoothing_velocity": 1e-7}}}, "rig.toml")
    assert info.value.key == "emulator.plant"


def test_the_users_paths_meet_the_play() -> None:
    """`tbg-hil emulate` without arguments and the in-process emulator of `tbg-hil run` / `identify` on the
    packaged default config both build the MX-28 with 0.33 deg; `emulate --model XL330-M288` none."""
    import argparse

    from hil.commands.emulate import load_config as emulate_config
    from hil.config.app import load_config
    from hil.wiring.group import emulator_bus

    play = pytest.approx(0.33 * 3.141592653589793 / 180.0, rel=1e-12)
    flags = dict(config=None, ids=None, protocol=None, baud=None, latency_ms=None, no_wire_timing=False)
    assert emulate_config(argparse.Namespace(**flags, model=None)).plant.friction.backlash == play
    assert emulate_config(argparse.Namespace(**flags, model="XL330-M288")).plant.friction.backlash == 0.0
    bus = emulator_bus(load_config(None), VirtualClock())
    assert bus.servos[0].physics.params.friction.backlash == play
