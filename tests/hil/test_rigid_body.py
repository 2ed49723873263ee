"""hil.models.rigid_body against computations that do not use pinocchio: the kinetic and potential
energy of the URDF's links from our own forward kinematics (tests/hil/urdf_chain.py), the
Euler-Lagrange equations by finite differences of that Lagrangian, and the textbook closed form of a
planar two-link arm (Spong, Hutchinson, Vidyasagar, Robot Modeling and Control, Sec. 7.4)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hil.errors import UserError
from hil.models.rigid_body import RigidBodyModel
from hil.models.robots import PA10_URDF
from tests.hil.urdf_chain import Chain

G = 9.81


@pytest.fixture(scope="module")
def pa10() -> RigidBodyModel:
    return RigidBodyModel(PA10_URDF, gravity=G)


@pytest.fixture(scope="module")
def chain() -> Chain:
    return Chain(PA10_URDF)


def _states(model: RigidBodyModel, count: int, seed: int = 7):
    rng = np.random.default_rng(seed)
    lo, hi = np.maximum(model.joints.lower, -3.0), np.minimum(model.joints.upper, 3.0)
    for _ in range(count):
        yield rng.uniform(lo, hi), rng.uniform(-2.0, 2.0, model.n)


def test_pa10_has_the_seven_joints_of_an_srs_arm(pa10: RigidBodyModel, chain: Chain) -> None:
    assert pa10.n == chain.n == 7
    assert pa10.joints.names == ("S1", "S2", "S3", "E1", "E2", "W1", "W2")
    axes = [tuple(j.axis) for j in chain.joints if j.kind == "revolute"]
    assert axes == [(0, 0, 1), (1, 0, 0)] * 3 + [(0, 0, 1)]  # yaw, then pitch/roll alternating


def test_inertia_matrix_is_symmetric_positive_definite(pa10: RigidBodyModel) -> None:
    for q, _ in _states(pa10, 20):
        B = pa10.B(q)
        assert np.array_equal(B, B.T)
        assert np.linalg.eigvalsh(B).min() > 1e-6


def test_kinetic_energy_matches_the_sum_over_links(pa10: RigidBodyModel, chain: Chain) -> None:
    """1/2 q'^T B q' against sum of 1/2 m |v_c|^2 + 1/2 w^T I w from our own forward kinematics."""
    for q, qd in _states(pa10, 20):
        T_ours = chain.kinetic_energy(q, qd)
        assert 0.5 * qd @ pa10.B(q) @ qd == pytest.approx(T_ours, rel=1e-11, abs=1e-13)
        np.testing.assert_allclose(pa10.B(q), chain.inertia_matrix(q), atol=1e-12)


def test_forward_kinematics_matches_our_own(pa10: RigidBodyModel, chain: Chain) -> None:
    for q, _ in _states(pa10, 5):
        np.testing.assert_allclose(pa10.positions(q), chain.joint_origins(q), atol=1e-12)


def _lagrange_terms(chain: Chain, q: np.ndarray, qd: np.ndarray, g: float = G, h: float = 1e-5):
    """(d/dt dT/dq' - dT/dq at q'' = 0, dV/dq) by central differences of our own T and V.

    T is quadratic in q', so its central difference in q' is exact for any step (0.1 here); the time
    derivative at q'' = 0 is the derivative along q' in q."""
    n = q.size
    E = np.eye(n)

    def p(qq: np.ndarray) -> np.ndarray:  # dT/dq'
        return np.array(
            [
                (chain.kinetic_energy(qq, qd + 0.1 * e) - chain.kinetic_energy(qq, qd - 0.1 * e)) / 0.2
                for e in E
            ]
        )

    pdot = (p(q + h * qd) - p(q - h * qd)) / (2 * h)
    dT = np.array(
        [(chain.kinetic_energy(q + h * e, qd) - chain.kinetic_energy(q - h * e, qd)) / (2 * h) for e in E]
    )
    dV = np.array(
        [(chain.potential_energy(q + h * e, g) - chain.potential_energy(q - h * e, g)) / (2 * h) for e in E]
    )
    return pdot - dT, dV


def test_coriolis_and_gravity_match_the_euler_lagrange_equations(pa10: RigidBodyModel, chain: Chain) -> None:
    for q, qd in _states(pa10, 6, seed=11):
        coriolis, gravity = _lagrange_terms(chain, q, qd)
        np.testing.assert_allclose(pa10.C(q, qd), coriolis, atol=2e-7 * max(1.0, np.abs(coriolis).max()))
        np.testing.assert_allclose(pa10.g(q), gravity, atol=2e-7 * np.abs(gravity).max())
        np.testing.assert_allclose(pa10.nonlinear(q, qd), coriolis + gravity, atol=1e-5)


def test_coriolis_term_is_quadratic_in_velocity(pa10: RigidBodyModel) -> None:
    """C(q, q') q' holds no gravity and scales with the square of q'."""
    for q, qd in _states(pa10, 5, seed=3):
        np.testing.assert_allclose(pa10.C(q, np.zeros(7)), 0.0, atol=1e-12)
        np.testing.assert_allclose(pa10.C(q, 3.0 * qd), 9.0 * pa10.C(q, qd), rtol=1e-10, atol=1e-10)


def test_computed_torque_and_forward_dynamics(pa10: RigidBodyModel, chain: Chain) -> None:
    """(27) is B v + C q' + g (checked with our own B), and ABA inverts it: q'' = v."""
    rng = np.random.default_rng(5)
    for q, qd in _states(pa10, 5, seed=5):
        v = rng.uniform(-3, 3, 7)
        u = pa10.computed_torque(q, qd, v)
        np.testing.assert_allclose(u, chain.inertia_matrix(q) @ v + pa10.C(q, qd) + pa10.g(q), atol=1e-10)
        np.testing.assert_allclose(pa10.forward_dynamics(q, qd, u), v, atol=1e-9)


PLANAR = """<?xml version="1.0"?>
<robot name="planar2">
  <link name="base"/>
  <link name="l1">
    <inertial><origin xyz="{lc1} 0 0"/><mass value="{m1}"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="{I1}" iyz="0" izz="0.002"/></inertial>
  </link>
  <link name="l2">
    <inertial><origin xyz="{lc2} 0 0"/><mass value="{m2}"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="{I2}" iyz="0" izz="0.002"/></inertial>
  </link>
  <link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0"/><axis xyz="0 -1 0"/><limit lower="-3.14" upper="3.14" effort="5" velocity="5"/>
  </joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="{l1} 0 0"/><axis xyz="0 -1 0"/><limit lower="-3.14" upper="3.14" effort="5" velocity="5"/>
  </joint>
  <joint name="j2_tip" type="fixed"><parent link="l2"/><child link="tip"/><origin xyz="{l2} 0 0"/></joint>
</robot>
"""


def test_two_link_planar_arm_matches_the_closed_form(tmp_path: Path) -> None:
    """A vertical two-link arm (angles from the horizontal x axis towards z, up): Spong's B, C q', g."""
    p = {"m1": 0.8, "m2": 0.5, "l1": 0.3, "l2": 0.25, "lc1": 0.14, "lc2": 0.11, "I1": 0.004, "I2": 0.0025}
    path = tmp_path / "planar2.urdf"
    path.write_text(PLANAR.format(**p))
    model = RigidBodyModel(path, gravity=G)
    assert model.n == 2 and model.frame_names == ("universe", "j1", "j2", "tip")
    m1, m2, l1, l2, lc1, lc2, I1, I2 = (p[k] for k in ("m1", "m2", "l1", "l2", "lc1", "lc2", "I1", "I2"))
    rng = np.random.default_rng(2)
    for _ in range(10):
        q, qd = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2)
        c2, s2 = np.cos(q[1]), np.sin(q[1])
        b11 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + I1 + I2
        b12 = m2 * (lc2**2 + l1 * lc2 * c2) + I2
        B = np.array([[b11, b12], [b12, m2 * lc2**2 + I2]])
        h = -m2 * l1 * lc2 * s2
        Cqd = np.array([h * (2 * qd[0] * qd[1] + qd[1] ** 2), -h * qd[0] ** 2])
        g = G * np.array(
            [(m1 * lc1 + m2 * l1) * np.cos(q[0]) + m2 * lc2 * np.cos(q.sum()), m2 * lc2 * np.cos(q.sum())]
        )
        np.testing.assert_allclose(model.B(q), B, atol=1e-12)
        np.testing.assert_allclose(model.C(q, qd), Cqd, atol=1e-12)
        np.testing.assert_allclose(model.g(q), g, atol=1e-12)
        tip = np.array(
            [l1 * np.cos(q[0]) + l2 * np.cos(q.sum()), 0, l1 * np.sin(q[0]) + l2 * np.sin(q.sum())]
        )
        np.testing.assert_allclose(model.positions(q)[-1], tip, atol=1e-12)


def test_gravity_scales_with_its_magnitude(tmp_path: Path) -> None:
    q = np.array([0, np.pi / 3, -np.pi / 4, np.pi / 3, np.pi / 4, np.pi / 2, np.pi / 4])
    np.testing.assert_allclose(RigidBodyModel(PA10_URDF, gravity=0.0).g(q), 0.0, atol=1e-12)
    np.testing.assert_allclose(
        RigidBodyModel(PA10_URDF, gravity=2 * G).g(q), 2 * RigidBodyModel(PA10_URDF).g(q), rtol=1e-12
    )


def test_bad_urdf_is_a_user_error(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="no such URDF"):
        RigidBodyModel(tmp_path / "missing.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'/><joint name='j' type='revolute'></robot>")
    with pytest.raises(UserError, match="not a loadable URDF"):
        RigidBodyModel(bad)
    with pytest.raises(UserError, match="no frame 'nope'"):
        RigidBodyModel(PA10_URDF, frames=("nope",))
