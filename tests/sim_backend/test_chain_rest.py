"""`ChainParams.rest_until_armed`: an arm switched on in a pose that is not an equilibrium rests there (on
its stand) until a joint first drives, then moves as a free arm started from that pose at that instant.

Issue 27: `tbg-hil emulate --config configs/omx.toml` served an arm that fell at once with its bridges open,
so a client that armed it seconds later found joint 2 hanging at ~pi (3.151 rad) and tripped its limit."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sim_backend.chain import ChainParams, ChainPlant
from sim_backend.plant import FrictionParams, InertiaLoad, PhysicsParams

OMX = Path(__file__).resolve().parents[2] / "hil" / "data" / "omx.urdf"
HOME = (0.0, -1.0, 1.0, 0.0)  # the OMX home pose: gravity pulls joints 2-4 (0.35 N m on joint 3)
PARAMS = PhysicsParams(friction=FrictionParams(coulomb=0.03, viscous=0.005), load=InertiaLoad())


def _plant(rest: bool, t0: float = 0.0) -> ChainPlant:
    return ChainPlant(ChainParams(str(OMX), theta0=HOME, rest_until_armed=rest), [PARAMS] * 4, t0)


def test_without_the_rest_the_home_pose_falls_with_bridges_open() -> None:
    free = _plant(False)
    free.advance_to(2.0, 0, None)
    q, _ = free.positions()
    assert np.abs(q - HOME).max() > 0.5  # what the emulator did before: it fell


def test_the_arm_rests_until_a_joint_drives_then_moves_as_if_started_there() -> None:
    rest = _plant(True)
    for k in range(1, 2001):  # 2 s with every bridge open, advanced by each joint in turn
        rest.advance_to(k * 1e-3, k % 4, None)
    q, w = rest.positions()
    assert q.tolist() == list(HOME) and w.tolist() == [0.0] * 4
    assert all(rest.state(j).temperature == PARAMS.ambient_temperature for j in range(4))
    # joint 3 takes torque at t = 2 s (a small duty); the others stay open: from then on the arm is the
    # free arm started at 2 s from the home pose with the same duties
    ref = _plant(False, t0=2.0)
    duties = (None, None, 0.05, None)
    for plant in (rest, ref):
        for j in (0, 1, 3):
            plant.advance_to(2.0, j, None)
        plant.advance_to(2.0, 2, duties[2])
    for k in range(1, 501):
        for plant in (rest, ref):
            plant.advance_to(2.0 + k * 1e-3, k % 4, duties[k % 4])
    a, b = rest.positions(), ref.positions()
    np.testing.assert_allclose(a[0], b[0], atol=1e-12)
    np.testing.assert_allclose(a[1], b[1], atol=1e-12)
    assert np.abs(a[0] - HOME).max() > 0.05  # released: it moved
    # once released, a torque-off arm is not caught again (a real OMX falls when its torque goes off)
    for k in range(1, 201):
        rest.advance_to(2.5 + k * 1e-3, k % 4, None)
    assert np.abs(rest.positions()[1]).max() > 0.1


@pytest.mark.parametrize("rest", [True, False])
def test_rest_until_armed_is_read_from_the_emulator_chain_table(rest: bool) -> None:
    from hil.config.emulator import emulator_config

    cfg = emulator_config(
        {"ids": [1, 2, 3, 4], "chain": {"urdf": str(OMX), "rest_until_armed": rest}}, "test.toml"
    )
    assert cfg.chain is not None and cfg.chain.rest_until_armed is rest
