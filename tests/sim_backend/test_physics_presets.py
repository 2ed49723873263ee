"""`emulator.plant.preset`: the published BAM fits by name, as the config reader sees them."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from hil.config.emulator import plant_params
from hil.errors import ConfigError
from sim_backend.presets import PRESETS

NAMES = ("bam-mx64-m1", "bam-mx64-m6", "bam-mx106-m1", "bam-mx106-m6", "bam-xl330-m1", "bam-xl330-m6")

# The published numbers, copied by hand from Rhoban/bam@1b5a1ce bam/params/mx64/m6.json (facts page table).
MX64_M6 = {
    "kt": 1.6016832750318712, "R": 2.3164043271967447, "armature": 0.012265893049213158,
    "friction_base": 6.217919698787649e-07, "friction_stribeck": 0.12269525980968875,
    "load_friction_motor": 0.3114720375111298, "load_friction_external": 2.0462014258729542e-08,
    "load_friction_motor_stribeck": 0.18774381222411038,
    "load_friction_external_stribeck": 0.014065853481003015,
    "load_friction_motor_quad": 0.006908512882777861, "load_friction_external_quad": 0.009999980627672081,
    "dtheta_stribeck": 2.575277366960116, "alpha": 0.8409018066017007,
    "friction_viscous": 0.02533701181690149,
}  # fmt: skip


def test_the_six_published_fits_are_there_with_their_source() -> None:
    assert set(PRESETS) == set(NAMES)
    for name, preset in PRESETS.items():
        servo, model = name.split("-")[1:]
        assert f"bam/params/{servo}/{model}.json" in preset.source and "2410.08650" in preset.source


def test_a_preset_reads_as_the_published_numbers() -> None:
    p = plant_params({"preset": "bam-mx64-m6"}, "cfg.toml")
    m, f, src = p.motor, p.friction, MX64_M6
    assert (m.k_t, m.k_e, m.resistance, m.supply_voltage) == (src["kt"], src["kt"], src["R"], 15.0)
    assert m.reflected_inertia == pytest.approx(src["armature"], rel=1e-14)
    assert f.coulomb == src["friction_base"]
    assert f.stiction - f.coulomb == pytest.approx(src["friction_stribeck"], rel=1e-12)
    assert (f.load_motor, f.load_external) == (src["load_friction_motor"], src["load_friction_external"])
    assert (f.load_motor_stribeck, f.load_external_stribeck) == (
        src["load_friction_motor_stribeck"],
        src["load_friction_external_stribeck"],
    )
    assert (f.quadratic_motor, f.quadratic_external) == (
        src["load_friction_motor_quad"],
        src["load_friction_external_quad"],
    )
    assert (f.stribeck_velocity, f.stribeck_exponent) == (src["dtheta_stribeck"], src["alpha"])
    assert f.viscous == src["friction_viscous"]


def test_the_tables_own_keys_win_over_the_preset() -> None:
    p = plant_params(
        {"preset": "bam-mx64-m1", "friction": {"backlash": 0.00576}, "motor": {"supply_voltage": 12.0}}, "c"
    )
    assert p.friction.backlash == 0.00576 and p.friction.coulomb == PRESETS["bam-mx64-m1"].friction["coulomb"]
    assert p.motor.supply_voltage == 12.0 and p.motor.k_t == PRESETS["bam-mx64-m1"].motor["k_t"]


def test_an_unknown_preset_names_the_key_and_the_choices() -> None:
    with pytest.raises(ConfigError) as err:
        plant_params({"preset": "bam-mx28-m6"}, "cfg.toml")
    text = str(err.value)
    assert "emulator.plant.preset" in text and "bam-mx28-m6" in text and "'bam-mx64-m6'" in text


@pytest.mark.skipif(
    not Path("/work/.mirror/Rhoban+bam/repo").exists(), reason="needs a local copy of Rhoban/bam"
)
@pytest.mark.parametrize("name", NAMES)
def test_every_preset_is_its_params_file(name: str) -> None:
    """Against the source's own files, where a copy of the repository is at hand."""
    servo, model = name.split("-")[1:]
    raw = subprocess.run(
        ["git", "-C", "/work/.mirror/Rhoban+bam/repo", "show", f"1b5a1ce:bam/params/{servo}/{model}.json"],
        capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    src = json.loads(raw)
    p = plant_params({"preset": name}, "c")
    assert p.motor.k_t == src["kt"] and p.motor.resistance == src["R"]
    assert p.motor.reflected_inertia == pytest.approx(src["armature"], rel=1e-14)
    assert p.friction.coulomb == src["friction_base"] and p.friction.viscous == src["friction_viscous"]
    if model == "m6":
        assert p.friction.load_motor == src["load_friction_motor"]
        assert p.friction.quadratic_external == src["load_friction_external_quad"]
        assert p.friction.stribeck_exponent == src["alpha"]
