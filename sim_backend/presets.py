"""Named plants from published identifications of real Dynamixel servos: `emulator.plant.preset = "..."`.

Source: BAM ("Better Actuator Models", Rhoban/bam on GitHub, Apache-2.0), the parameter files
`bam/params/<servo>/m1.json` and `m6.json` at commit 1b5a1ce (2025), fitted on pendulum test benches by
Duclusaud, Passault et al., "Extended friction models for the physics simulation of servo actuators",
arXiv 2410.08650; facts/actuator-models.md. The numbers are copied at full precision; the equations they
feed are `sim_backend.friction` (M1 = Coulomb-viscous, M6 = Stribeck, directional load-dependent and
quadratic). BAM's parameters are joint-level: its `kt` is both our k_t and k_e (one constant for torque and
back-EMF), `armature` the reflected rotor inertia (our rotor_inertia * gear_ratio^2).

What we chose where the source is silent:
- gear ratios from the e-manuals (MX-64 200:1, MX-106 225:1, XL330-M288 288.35:1), only so that
  rotor_inertia is a motor-side figure; the plant uses the product;
- supply 15 V for the MX (BAM's `MXActuator` and its recordings), 5.0 V for the XL330 (its rated supply:
  the params file does not say what the fit was recorded at, BAM's `XL330Actuator` defaults to 7.5 V);
- BAM's XL330 `q_offset` (a bench calibration error) is not carried over; the load is the user's
  (`emulator.plant.pendulum` / `inertia`), as the preset describes the servo, not the bench;
- backlash 0: BAM's models have no gear-play term, so a preset is BAM's plant as published, without the
  servo model's datasheet play (`FirmwareModel.backlash`) on top; `friction.backlash` in the table adds it.
No MX-28 fit is published: the MX-28 default plant stays on datasheet constants (`sim_backend.plant`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from sim_backend.plant import FrictionParams, MotorParams, PendulumLoad, PhysicsParams

__all__ = ["PRESETS", "Preset", "preset_params", "with_preset"]

_SOURCE = "Rhoban/bam@1b5a1ce bam/params/{servo}/{model}.json (arXiv 2410.08650)"


@dataclass(frozen=True)
class Preset:
    """One published fit: the `[emulator.plant.motor]` and `[emulator.plant.friction]` keys it sets."""

    motor: Mapping[str, float]
    friction: Mapping[str, float]
    source: str


def _motor(kt: float, r: float, armature: float, ratio: float, volts: float) -> dict[str, float]:
    return {
        "k_t": kt,
        "k_e": kt,
        "resistance": r,
        "gear_ratio": ratio,
        "rotor_inertia": armature / ratio**2,
        "supply_voltage": volts,
    }


def _m6(base: float, stribeck: float, lm: float, le: float, lms: float, les: float, qm: float, qe: float,
        vs: float, alpha: float, visc: float) -> dict[str, float]:  # fmt: skip
    return {
        "coulomb": base,
        "stiction": base + stribeck,
        "load_motor": lm,
        "load_external": le,
        "load_motor_stribeck": lms,
        "load_external_stribeck": les,
        "quadratic_motor": qm,
        "quadratic_external": qe,
        "stribeck_velocity": vs,
        "stribeck_exponent": alpha,
        "viscous": visc,
        "backlash": 0.0,
    }


def _m1(coulomb: float, viscous: float) -> dict[str, float]:
    return {"coulomb": coulomb, "viscous": viscous, "backlash": 0.0}


PRESETS: dict[str, Preset] = {
    "bam-mx64-m1": Preset(
        _motor(1.6224667906987444, 3.949433673232461, 0.011951238325312509, 200.0, 15.0),
        _m1(0.09038677246291783, 0.011691602145974832),
        _SOURCE.format(servo="mx64", model="m1"),
    ),
    "bam-mx64-m6": Preset(
        _motor(1.6016832750318712, 2.3164043271967447, 0.012265893049213158, 200.0, 15.0),
        _m6(
            6.217919698787649e-07,
            0.12269525980968875,
            0.3114720375111298,
            2.0462014258729542e-08,
            0.18774381222411038,
            0.014065853481003015,
            0.006908512882777861,
            0.009999980627672081,
            2.575277366960116,
            0.8409018066017007,
            0.02533701181690149,
        ),
        _SOURCE.format(servo="mx64", model="m6"),
    ),
    "bam-mx106-m1": Preset(
        _motor(2.1913757006745245, 2.9649903987776804, 0.026609234235148084, 225.0, 15.0),
        _m1(0.10352026623606064, 0.03520238029013507),
        _SOURCE.format(servo="mx106", model="m1"),
    ),
    "bam-mx106-m6": Preset(
        _motor(2.209828156174588, 2.033661749312417, 0.026016184370993383, 225.0, 15.0),
        _m6(
            1.0232526438525893e-05,
            0.12195409579603411,
            0.19800553725822115,
            0.022215529897348624,
            0.19859970173941574,
            0.08710328264676681,
            0.009999930103371748,
            7.326919843140997e-05,
            1.7463251741328727,
            1.142827788004191,
            0.05071566473605552,
        ),
        _SOURCE.format(servo="mx106", model="m6"),
    ),
    "bam-xl330-m1": Preset(
        _motor(0.3866957639281311, 4.017129222290597, 0.0018141672784458866, 288.35, 5.0),
        _m1(0.01283272036582759, 0.003661672282824312),
        _SOURCE.format(servo="xl330", model="m1"),
    ),
    "bam-xl330-m6": Preset(
        _motor(0.36601349688984386, 2.8113923539223227, 0.0018077432831600838, 288.35, 5.0),
        _m6(
            0.004771183165566,
            0.004676345799486616,
            0.2667860954283698,
            8.515871897059342e-06,
            1.0722918395099123e-05,
            0.08077928978935671,
            0.009972471242139415,
            0.004902565732332559,
            2.890372094130307,
            8.683259907618984,
            0.005359668274599504,
        ),
        _SOURCE.format(servo="xl330", model="m6"),
    ),
}


def with_preset(table: Mapping[str, Any]) -> dict[str, Any]:
    """An `[emulator.plant]` table with its `preset` key resolved: the preset's motor and friction keys
    under the table's own (which win), `preset` removed. ValueError("preset: ...") for an unknown name."""
    out = dict(table)
    name = out.pop("preset", None)
    if name is None:
        return out
    preset = PRESETS.get(name) if isinstance(name, str) else None
    if preset is None:
        raise ValueError(f"preset: use one of {', '.join(map(repr, PRESETS))}")
    for key, values in (("motor", preset.motor), ("friction", preset.friction)):
        given = out.get(key, {})
        out[key] = {**values, **given} if isinstance(given, Mapping) else given
    return out


def preset_params(name: str, load: Any = None, **friction: float) -> PhysicsParams:
    """PhysicsParams of a preset (Python callers, tests), on `load` (default: the paper's pendulum), with
    optional friction overrides (e.g. backlash=...)."""
    table = with_preset({"preset": name})
    return PhysicsParams(
        motor=MotorParams(**table["motor"]),
        friction=FrictionParams(**{**table["friction"], **friction}),
        load=load if load is not None else PendulumLoad(),
    )
