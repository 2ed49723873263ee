"""`ChainParams.rest_until_armed`: an arm switched on in a pose that is not an equilibrium rests there (on
its stand), each joint until its own servo first drives; then the arm moves as a free arm.

Issue 27: `tbg-hil emulate --config configs/omx.toml` served an arm that fell at once with its bridges open,
so a client that armed it seconds later found joint 2 hanging at ~pi (3.151 rad) and tripped its limit."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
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


def test_each_joint_rests_until_its_own_servo_drives() -> None:
    from scipy.integrate import solve_ivp

    rest = _plant(True)
    for k in range(1, 2001):  # 2 s with every bridge open, advanced by each joint in turn
        rest.advance_to(k * 1e-3, k % 4, None)
    q, w = rest.positions()
    assert q.tolist() == list(HOME) and w.tolist() == [0.0] * 4
    assert all(rest.state(j).temperature == PARAMS.ambient_temperature for j in range(4))
    # joint 3 alone takes torque at t = 2 s (duty 0.05): joints 1, 2, 4 stay on their rest, joint 3 moves
    # by its own row of the equations of motion with the others still: B_33 q_3'' = tau_3 - g_3(q) (C's
    # row vanishes with the others' speeds 0 and B_33 const in q_3), B and g from CRBA and the gravity
    # vector, friction and the motor written out here
    duties = [None, None, 0.05, None]
    for j in range(4):
        rest.advance_to(2.0, j, duties[j])
    for k in range(1, 301):
        rest.advance_to(2.0 + k * 1e-3, k % 4, duties[k % 4])
    q, w = rest.positions()
    assert [q[j] for j in (0, 1, 3)] == [HOME[j] for j in (0, 1, 3)] and w[[0, 1, 3]].tolist() == [0.0] * 3
    model = rest.model
    data = model.createData()
    m, f = PARAMS.motor, PARAMS.friction

    def rhs(_t: float, x: np.ndarray) -> list[float]:
        qq = np.array(HOME)
        qq[2] = x[0]
        b33 = pin.crba(model, data, qq)[2, 2]
        g3 = pin.computeGeneralizedGravity(model, data, qq)[2]
        i = (0.05 * m.supply_voltage - m.k_e * x[1]) / m.resistance
        tau = m.k_t * i - f.coulomb * np.tanh(x[1] / f.smoothing_velocity) - f.viscous * x[1]
        return [x[1], (tau - g3) / b33]

    ref = solve_ivp(rhs, (0.0, 0.3), [HOME[2], 0.0], rtol=1e-11, atol=1e-12)
    assert q[2] == pytest.approx(ref.y[0, -1], abs=1e-8) and w[2] == pytest.approx(ref.y[1, -1], abs=1e-7)
    assert abs(q[2] - HOME[2]) > 0.01  # it moved
    # every joint drives from 2.3 s: from then on the arm is the free arm started in that state
    free = _plant(False, t0=2.3)
    free.set_state(2, q[2], w[2])
    duties = [0.0, 0.1, 0.05, -0.05]
    for plant in (rest, free):
        for j in range(4):
            plant.advance_to(2.3, j, duties[j])
        for k in range(1, 301):
            plant.advance_to(2.3 + k * 1e-3, k % 4, duties[k % 4])
    a, b = rest.positions(), free.positions()
    np.testing.assert_allclose(a[0], b[0], atol=1e-12)
    np.testing.assert_allclose(a[1], b[1], atol=1e-12)
    assert np.abs(a[0] - HOME).max() > 0.05 and abs(a[0][1] - HOME[1]) > 1e-3  # released: joint 2 moved
    # once released, a torque-off arm is not caught again (a real OMX falls when its torque goes off)
    for k in range(1, 201):
        rest.advance_to(2.6 + k * 1e-3, k % 4, None)
    assert np.abs(rest.positions()[1]).max() > 0.1


@pytest.mark.parametrize("rest", [True, False])
def test_rest_until_armed_is_read_from_the_emulator_chain_table(rest: bool) -> None:
    from hil.config.emulator import emulator_config

    cfg = emulator_config(
        {"ids": [1, 2, 3, 4], "chain": {"urdf": str(OMX), "rest_until_armed": rest}}, "test.toml"
    )
    assert cfg.chain is not None and cfg.chain.rest_until_armed is rest
