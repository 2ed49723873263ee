"""identify's 95 % intervals cover the truth (issue 24, item 3): `tbg-hil identify` through the real driver
and dynamixel-sdk against the in-process emulator, in virtual time, on four emulated truths inside the
model's family (Coulomb + viscous friction, no Stribeck peak, backlash pinned to 0), each drawn once from
numpy's default_rng(seed) over the ranges of tools/identify_coverage.py (seeds 100-103, not the study's
0-23) and written out here. The truth is mapped to the reported keys in this file, not by
hil.identify.report. The full study over 24 truths is tools/identify_coverage.py (docs/identify_coverage.md).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
from pathlib import Path
from typing import Any

import pytest

from hil.cli import main

# four identifications: about 40 s on an idle machine, several minutes on a loaded one
pytestmark = pytest.mark.timeout(1500)

ROOT = Path(__file__).resolve().parents[2]
PENDULUM = str(ROOT / "configs" / "pendulum.toml")
GEAR_RATIO = 193.0  # MX-28 (facts/dynamixel-mx28.md)
G_PLANT, G_MODEL = 9.81, 9.80665  # the emulator's gravity (set below) and the config's [model] gravity
FV_CONFIG = 0.005  # configs/pendulum.toml [motor] friction_viscous, which identify keeps

TRUTHS = [  # default_rng(seed).uniform over tools/identify_coverage.py's TRUTH_RANGES, seeds 100-103
    {"mass": 0.1602, "length": 0.2037, "damping": 0.072, "coulomb": 0.01215, "viscous": 0.009763,
     "k_e": 2.148, "k_t": 1.916, "R": 9.594, "rotor_inertia": 1.013e-07, "mount": -0.031},
    {"mass": 0.1732, "length": 0.1823, "damping": 0.1613, "coulomb": 0.03956, "viscous": 0.003649,
     "k_e": 2.311, "k_t": 1.948, "R": 8.338, "rotor_inertia": 1.184e-07, "mount": -0.02755},
    {"mass": 0.0792, "length": 0.2027, "damping": 0.1683, "coulomb": 0.02486, "viscous": 0.007164,
     "k_e": 2.082, "k_t": 1.957, "R": 8.799, "rotor_inertia": 1.196e-07, "mount": -0.02575},
    {"mass": 0.09752, "length": 0.1702, "damping": 0.05276, "coulomb": 0.05301, "viscous": 0.008718,
     "k_e": 1.902, "k_t": 1.716, "R": 9.022, "rotor_inertia": 1.021e-07, "mount": -0.006132},
]  # fmt: skip
CHECKED = (
    "motor.k_e",
    "motor.friction_coulomb",
    "motor.friction_viscous",
    "model.mass",
    "model.damping",
    "model.rotor_inertia",
    "model.mount_angle",
)


def _overrides(t: dict[str, float]) -> list[str]:
    """The true plant for the emulator; the link length and the anchor k_t, R given as measured."""
    plant = "emulator.plant."
    return [
        f"{plant}pendulum.mass={t['mass']}",
        f"{plant}pendulum.length={t['length']}",
        f"{plant}pendulum.damping={t['damping']}",
        f"{plant}pendulum.gravity={G_PLANT}",
        f"{plant}pendulum.mount_angle={t['mount']}",
        f"emulator.theta0={t['mount']}",
        f"{plant}friction.coulomb={t['coulomb']}",
        f"{plant}friction.viscous={t['viscous']}",
        f"{plant}friction.stiction=0",
        f"{plant}friction.backlash=0",
        f"{plant}motor.k_e={t['k_e']}",
        f"{plant}motor.k_t={t['k_t']}",
        f"{plant}motor.resistance={t['R']}",
        f"{plant}motor.rotor_inertia={t['rotor_inertia']}",
        f"model.length={t['length']}",
        f"motor.k_t={t['k_t']}",
        f"motor.R={t['R']}",
        "experiment.realtime=false",
    ]


def _truth(t: dict[str, float], drag_free: bool) -> dict[str, float]:
    """The plant in the reported keys: the joint's inertia and viscous term, the gravity torque in the
    model's g, the gear's viscous share kept at the config's (or the whole term, with no drag)."""
    l = t["length"]
    j = t["rotor_inertia"] * GEAR_RATIO**2 + t["mass"] * l**2
    b = t["viscous"] + t["damping"] * l**2
    mass = t["mass"] * G_PLANT / G_MODEL
    return {
        "motor.k_e": t["k_e"],
        "motor.friction_coulomb": t["coulomb"],
        "motor.friction_viscous": b if drag_free else FV_CONFIG,
        "model.mass": mass,
        "model.damping": 0.0 if drag_free else (b - FV_CONFIG) / l**2,
        "model.rotor_inertia": j - mass * l**2,
        "model.mount_angle": t["mount"],
    }


def _identify(t: dict[str, float]) -> dict[str, Any]:
    out, err = io.StringIO(), io.StringIO()
    argv = ["identify", PENDULUM, "--emulator", "--virtual-time", "--json", *_overrides(t)]
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    assert code == 0, err.getvalue()
    return json.loads(out.getvalue())


@pytest.fixture(scope="module")
def errors() -> list[tuple[int, str, float]]:
    """(truth, key, error in 95 % half-widths) for every estimated key of every truth."""
    rows = []
    for i, t in enumerate(TRUTHS):
        got = {e["key"]: e for e in _identify(t)["estimates"]}
        drag_free = got["model.damping"]["source"].startswith("constrained")
        want = _truth(t, drag_free)
        for key in CHECKED:
            e = got[key]
            if e["source"].startswith(("fixed", "constrained")):
                continue
            diff = e["value"] - want[key]
            diff = math.remainder(diff, 2 * math.pi) if key == "model.mount_angle" else diff
            rows.append((i, key, diff / e["half_width"]))
    return rows


def test_no_estimate_lies_two_half_widths_or_more_off_the_truth(errors: list[tuple[int, str, float]]) -> None:
    """For a true 95 % interval that is a 3.9-sigma event (1 in 11 000 per interval). The old covariance
    s^2 (J^T J)^-1 had truth 2's Coulomb friction 6.2 and its drag 4.5 half-widths off. Not a guarantee
    for every truth: in the 24-truth study none of 144 lies past 2 (the worst 1.38 with the segment
    jackknife; with the fit's old tanh friction 2 did, 2.12 and 2.05)."""
    assert len(errors) == 6 * len(TRUTHS)  # one of friction_viscous / damping is estimated per truth
    worst = max(errors, key=lambda e: abs(e[2]))
    assert abs(worst[2]) < 2.0, worst
    # and not by intervals blown up: the typical truth lies well inside (about 0.34 half-widths at 95 %)
    median = sorted(abs(z) for _, _, z in errors)[len(errors) // 2]
    assert median > 0.15, median


def test_about_95_percent_of_the_intervals_hold_the_truth(errors: list[tuple[int, str, float]]) -> None:
    """The issue's bar: at most 3 of 24 miss (at a true 95 %, binomial probability 0.97). A strict xfail
    until the segment jackknife replaced the sandwich (4 of 24 missed then, all within 1.31 half-widths;
    docs/identify_coverage.md)."""
    misses = [(i, k, round(z, 2)) for i, k, z in errors if abs(z) > 1.0]
    assert len(misses) <= 3, misses
