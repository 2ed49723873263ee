"""The arm controller's delivered torque is computed torque (27) of the arm, joint by joint (issue 28).

Independent model: the planar elbow manipulator's closed form (Spong, Hutchinson and Vidyasagar, "Robot
Modeling and Control", Sec. 7.4.2), angles from the downward vertical, q2 relative to link 1, written here
from the numbers of hil/data/arm2.urdf (not from sim_backend.coupled nor pinocchio), plus the [arm]
armature on B's diagonal.

Bites (checked by hand, issue 28): with the Coriolis/centrifugal term dropped from
hil.models.rigid_body.RigidBodyModel.computed_torque (u = B v + g(q), i.e. `self.nonlinear(q, qd)`
replaced by `self.g(q)`), test_the_delivered_torque_is_b_v_plus_c_dq_plus_g_joint_by_joint fails at the
first moving state (shoulder 0.0534 N m delivered, 0.0553 N m expected); reverted.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from drivers.motor_model import MotorModel
from drivers.state import JointStates
from hil.config.app import load_config, with_overrides
from hil.controllers.arm import build_arm_controller
from hil.wiring.experiment import TBGCache, segments_for

ROOT = Path(__file__).resolve().parents[2]
# hil/data/arm2.urdf, read off the file by hand
M1, L1, LC1, I1 = 0.0963, 0.150, 0.1311, 1.707e-4
M2, LC2, I2 = 0.06944, 0.1032, 7.66e-5
G = 9.80665
ARMATURE = 3.24e-3  # configs/arm2.toml [arm] armature


def spong_terms(q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """B(q) (with armature), C(q, dq) dq and g(q) of the two-link arm hanging in gravity."""
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    d11 = M1 * LC1**2 + M2 * (L1**2 + LC2**2 + 2 * L1 * LC2 * c2) + I1 + I2 + ARMATURE
    d12 = M2 * (LC2**2 + L1 * LC2 * c2) + I2
    d22 = M2 * LC2**2 + I2 + ARMATURE
    h = -M2 * L1 * LC2 * s2
    # Christoffel symbols of the first kind: c121 = c211 = c221 = h, c112 = -h (Spong (7.87))
    cdq = np.array([2 * h * dq[0] * dq[1] + h * dq[1] ** 2, -h * dq[0] ** 2])
    # potential P = -(M1 LC1 + M2 L1) G cos q1 - M2 LC2 G cos(q1 + q2) (hanging at q = 0), g = dP/dq
    g1 = (M1 * LC1 + M2 * L1) * G * math.sin(q[0]) + M2 * LC2 * G * math.sin(q[0] + q[1])
    g2 = M2 * LC2 * G * math.sin(q[0] + q[1])
    return np.array([[d11, d12], [d12, d22]]), cdq, np.array([g1, g2])


def _states(t: float, q: np.ndarray, dq: np.ndarray) -> JointStates:
    two = np.ones(2)
    return JointStates(t, q, dq, 0 * two, 0 * two, 12 * two, 30 * two, np.zeros(2, dtype=int))


def _controller():  # type: ignore[no-untyped-def]
    cfg = load_config(ROOT / "configs" / "arm2.toml")
    # no friction feed-forward: the torque is (27) alone; v is the law's own output (telemetry)
    cfg = with_overrides(cfg, controller={"friction_compensation": "off"})
    return build_arm_controller(cfg, [MotorModel()] * 2, TBGCache(cfg), segments_for(cfg), None)


def test_the_delivered_torque_is_b_v_plus_c_dq_plus_g_joint_by_joint() -> None:
    ctrl = _controller()
    start = _states(0.0, np.array([0.05, -0.02]), np.zeros(2))
    ctrl.on_activate(start)
    rng = np.random.default_rng(28)
    states = [(np.array([0.05, -0.02]), np.zeros(2))]
    states += [(rng.uniform(-1.5, 1.5, 2), rng.uniform(-4.0, 4.0, 2)) for _ in range(8)]
    coriolis_seen = 0.0
    for k, (q, dq) in enumerate(states):
        t = 0.05 * k
        cmd = ctrl.update(t, _states(t, q, dq))
        v = np.asarray(cmd.telemetry["v"])
        B, cdq, g = spong_terms(q, dq)
        expected = B @ v + cdq + g
        np.testing.assert_allclose(cmd.q, q, atol=1e-12)
        for j in (0, 1):  # joint by joint
            assert math.isclose(cmd.tau[j], expected[j], rel_tol=1e-9, abs_tol=1e-12), (k, j)
        coriolis_seen = max(coriolis_seen, float(np.abs(cdq).max()))
    assert coriolis_seen > 5e-3  # the states exercise the velocity terms, well above the 1e-12 tolerance
