"""`tbg-hil emulate --config configs/omx.toml` serves the same arm as the in-process emulator of `tbg-hil run
configs/omx.toml`: the same servo IDs, models, true motors and chain (URDF, mount, power-up pose, the rest
until armed), so a run over the pty meets the plant that the virtual-time runs were checked on (issue 27)."""

from __future__ import annotations

import argparse
import dataclasses
import math

import pytest

from hil.clock import RealClock
from hil.commands.emulate import load_config as emulate_config
from hil.config.app import load_config
from hil.wiring.group import emulator_bus
from sim_backend.transport import build_bus
from tests.e2e.conftest import ROOT

CONFIG = ROOT / "configs" / "omx.toml"
HOME = (0.0, -1.0, 1.0, 0.0)  # the home pose of the config's comments, in URDF angles


def _args() -> argparse.Namespace:
    return argparse.Namespace(
        config=CONFIG, ids=None, protocol=None, baud=None, latency_ms=None, no_wire_timing=False, model=None
    )


def test_emulate_config_builds_the_in_process_emulator_s_arm() -> None:
    served = emulate_config(_args())
    in_process = emulator_bus(load_config(CONFIG), RealClock())
    bus = build_bus(served, RealClock())
    assert [s.id for s in bus.servos] == [s.id for s in in_process.servos] == [11, 12, 13, 14]
    assert [s.model.name for s in bus.servos] == [s.model.name for s in in_process.servos]
    a, b = bus.servos[0].physics.plant, in_process.servos[0].physics.plant
    assert dataclasses.asdict(a.chain) == dataclasses.asdict(b.chain)
    assert a.params == b.params and a.chain.rest_until_armed
    for k, home in enumerate(HOME):  # each servo reports q + mount, mount pi (2048 ticks at q = 0)
        for plant in (a, b):
            assert plant.state(k).theta == pytest.approx(home + math.pi, abs=1e-7)
