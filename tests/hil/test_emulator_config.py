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
