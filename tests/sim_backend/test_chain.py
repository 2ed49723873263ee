"""The N-joint URDF plant (sim_backend.chain) against independent computations.

- on arm2, the two-link closed form of sim_backend.coupled (Spong's B, C, g, not pinocchio) is the oracle:
  same duties, same RK4 grid, the trajectories agree to integration (round-off) tolerance, also with each
  joint's own motor and friction, and through dynamixel-sdk on a bus of two servos;
- on the OMX, friction off and bridges open, the total energy (kinetic from CRBA's B and the rotors,
  potential from the links' centres of mass, written here) is conserved over 10 s;
- mass_scale scales the link masses, checked on the gravity torque the plant's model holds."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from dynamixel_sdk import PacketHandler

from hil.clock import VirtualClock
from sim_backend.chain import ChainParams, ChainPlant, load_chain_model
from sim_backend.coupled import CoupledArm, TwoLinkParams
from sim_backend.plant import FrictionParams, InertiaLoad, MotorParams, PhysicsParams
from sim_backend.transport import EmulatedPortHandler, EmulatorConfig, build_bus

ROOT = Path(__file__).resolve().parents[2]
OMX = ROOT / "hil" / "data" / "omx.urdf"


def _urdf(p: TwoLinkParams, path: Path) -> Path:
    """A planar 2-link URDF (axes y, hanging along -z) of exactly these parameters."""
    link = '<link name="{n}"><inertial><origin xyz="0 0 {c}"/><mass value="{m}"/><inertia ixx="{i}" ixy="0" ixz="0" iyy="{i}" iyz="0" izz="{i}"/></inertial></link>'  # noqa: E501
    joint = '<joint name="{n}" type="revolute"><parent link="{p}"/><child link="{c}"/><origin xyz="0 0 {z}"/><axis xyz="0 1 0"/><limit lower="-9" upper="9" effort="9" velocity="9"/></joint>'  # noqa: E501
    path.write_text(
        '<robot name="t"><link name="base"/>'
        + joint.format(n="j1", p="base", c="l1", z=0)
        + link.format(n="l1", c=-p.com1, m=p.mass1, i=p.inertia1)
        + joint.format(n="j2", p="l1", c="l2", z=-p.length1)
        + link.format(n="l2", c=-p.com2, m=p.mass2, i=p.inertia2)
        + "</robot>"
    )
    return path


@pytest.mark.parametrize("duties", [(None, None), (0.4, -0.3), (-0.8, None)])
def test_chain_on_arm2_matches_the_two_link_closed_form(tmp_path: Path, duties: tuple) -> None:
    arm = TwoLinkParams()
    params = PhysicsParams(friction=FrictionParams(coulomb=0.03, viscous=0.005, stiction=0.05))
    oracle = CoupledArm(arm, params, 0.0, (1.2, -0.7))
    chain = ChainPlant(
        ChainParams(str(_urdf(arm, tmp_path / "a.urdf")), gravity=arm.gravity, theta0=(1.2, -0.7)),
        [params] * 2,
    )
    for plant in (oracle, chain):
        for j in (0, 1):
            plant.advance_to(0.0, j, duties[j])
    for k in range(1, 1001):  # 1 s, a ms at a time, advanced alternately by either joint, a split step too
        t = k * 1e-3 + (3.3e-5 if k == 500 else 0.0)
        for plant in (oracle, chain):
            plant.advance_to(t, k % 2, duties[k % 2])
    for j in (0, 1):
        a, b = oracle.state(j), chain.state(j)
        assert b.theta == pytest.approx(a.theta, abs=1e-9)
        assert b.omega == pytest.approx(a.omega, abs=1e-8)
        assert b.current == pytest.approx(a.current, abs=1e-9)
        assert b.temperature == pytest.approx(a.temperature, abs=1e-9)
    assert abs(oracle.state(0).theta - 1.2) > 0.3  # it moved


def test_each_joint_keeps_its_own_motor_and_friction(tmp_path: Path) -> None:
    """Joint 2 with another motor (XM430-W350-like) and friction than joint 1: against scipy on the closed
    form with each joint's terms written out here."""
    from scipy.integrate import solve_ivp

    arm = TwoLinkParams()
    p1 = PhysicsParams(friction=FrictionParams(coulomb=0.02, viscous=0.004))
    m2 = MotorParams(k_t=1.783, k_e=2.491, resistance=5.217, gear_ratio=353.5, rotor_inertia=8.7e-8)
    p2 = PhysicsParams(motor=m2, friction=FrictionParams(coulomb=0.05, viscous=0.01), load=InertiaLoad())
    chain = ChainPlant(ChainParams(str(_urdf(arm, tmp_path / "a.urdf")), gravity=arm.gravity), [p1, p2])
    duty = (0.3, -0.5)

    def rhs(_t: float, x: np.ndarray) -> np.ndarray:
        q1, q2, w1, w2 = x
        b11, b12, b22, c1, c2, g1, g2 = arm.terms(q1, q2, w1, w2)
        B = np.array([[b11, b12], [b12, b22]]) + np.diag([p.motor.reflected_inertia for p in (p1, p2)])
        tau = []
        for p, d, w in ((p1, duty[0], w1), (p2, duty[1], w2)):
            m, f = p.motor, p.friction
            i = (d * m.supply_voltage - m.k_e * w) / m.resistance
            tau.append(m.k_t * i - f.coulomb * math.tanh(w / f.smoothing_velocity) - f.viscous * w)
        acc = np.linalg.solve(B, np.array(tau) - [c1 + g1, c2 + g2])
        return np.array([w1, w2, *acc])

    ref = solve_ivp(rhs, (0.0, 0.5), [0.0, 0.0, 0.0, 0.0], rtol=1e-11, atol=1e-12)
    for j in (0, 1):
        chain.advance_to(0.0, j, duty[j])
    chain.advance_to(0.5, 0, duty[0])
    x = ref.y[:, -1]
    got = [chain.state(0).theta, chain.state(1).theta, chain.state(0).omega, chain.state(1).omega]
    np.testing.assert_allclose(got, x, atol=1e-7)
    assert abs(x[0]) > 0.2 and abs(x[1]) > 0.2  # both joints moved under their own motors


def _energy(model: pin.Model, data: pin.Data, jm: np.ndarray, q: np.ndarray, w: np.ndarray) -> float:
    """Kinetic 1/2 w^T (B(q) + diag(J_m)) w (B from CRBA's upper triangle) + sum_k m_k g z_k (centres of
    mass from the links' placements): written here, not by the integrator's ABA."""
    B = np.triu(pin.crba(model, data, q))
    B = B + np.triu(B, 1).T
    pin.forwardKinematics(model, data, q)
    g = -model.gravity.linear[2]
    potential = sum(
        model.inertias[k].mass * g * (data.oMi[k].act(model.inertias[k].lever))[2]
        for k in range(1, model.njoints)
    )
    return 0.5 * w @ (B + np.diag(jm)) @ w + potential


def test_omx_conserves_energy_with_friction_off_and_no_torque() -> None:
    """10 s of free swinging from an elevated pose; |E(t) - E(0)| < 1e-9 J, against ~1 J moving
    between kinetic and potential energy (RK4 at 0.1 ms drifts ~4e-14 J here)."""
    free = PhysicsParams(friction=FrictionParams(coulomb=0.0, viscous=0.0), load=InertiaLoad())
    plant = ChainPlant(ChainParams(str(OMX), theta0=(0.3, 0.6, -0.4, 0.8)), [free] * 4)
    model = load_chain_model(plant.chain)
    data = model.createData()
    jm = np.full(4, free.motor.reflected_inertia)
    q, w = plant.positions()
    e0 = _energy(model, data, jm, q, w)
    kinetic_peak, drift = 0.0, 0.0
    for k in range(1, 101):  # every 0.1 s
        plant.advance_to(0.1 * k, k % 4, None)  # bridges open: no motor torque, no back-EMF
        q, w = plant.positions()
        drift = max(drift, abs(_energy(model, data, jm, q, w) - e0))
        kinetic_peak = max(kinetic_peak, 0.5 * w @ (pin.crba(model, data, q) + np.diag(jm)) @ w)
    assert kinetic_peak > 0.05  # it really swung (the energy moved between its forms)
    assert drift < 1e-9, drift


def test_mass_scale_scales_the_gravity_the_plant_feels() -> None:
    q = np.array([0.2, 0.7, -0.3, 0.4])
    base = load_chain_model(ChainParams(str(OMX)))
    heavy = load_chain_model(ChainParams(str(OMX), mass_scale=(1.2,) * 4))
    g0 = pin.computeGeneralizedGravity(base, base.createData(), q)
    g1 = pin.computeGeneralizedGravity(heavy, heavy.createData(), q)
    np.testing.assert_allclose(g1, 1.2 * g0, rtol=1e-12)
    with pytest.raises(ValueError, match="mass_scale"):
        load_chain_model(ChainParams(str(OMX), mass_scale=(1.2, 1.0)))


def test_bus_of_a_chain_matches_the_closed_form_bus_through_dynamixel_sdk(tmp_path: Path) -> None:
    """Two buses, [emulator.arm] and [emulator.chain] on the same arm, the same Goal PWM packets: the
    servos' true angles agree; Present Position (the encoder quantization) is the same on both."""
    arm = TwoLinkParams()
    urdf = str(_urdf(arm, tmp_path / "a.urdf"))
    results = []
    for extra in ({"arm": arm}, {"chain": ChainParams(urdf, gravity=arm.gravity)}):
        clock = VirtualClock()
        bus = build_bus(
            EmulatorConfig(ids=(3, 7), baud=3_000_000, theta0=0.4, **extra), clock, wire_timing=False
        )
        port = EmulatedPortHandler(bus)
        assert port.openPort() and port.setBaudRate(3_000_000)
        ph = PacketHandler(2.0)
        for dxl in (3, 7):
            assert ph.write1ByteTxRx(port, dxl, 11, 16)[1] == 0  # Operating Mode: PWM
            assert ph.write1ByteTxRx(port, dxl, 64, 1)[1] == 0
        ticks = []
        for k in range(400):
            clock.advance(1e-3)
            ph.write2ByteTxRx(port, 3 if k % 2 else 7, 100, (150 if k % 2 else -300) & 0xFFFF)
            ticks.append(ph.read4ByteTxRx(port, 7 if k % 3 else 3, 132)[0])
        results.append(([bus.servo(i).true_state().theta for i in (3, 7)], ticks))
    (a, ta), (b, tb) = results
    np.testing.assert_allclose(b, a, atol=1e-9)
    assert ta == tb and max(ta) - min(ta) > 50
