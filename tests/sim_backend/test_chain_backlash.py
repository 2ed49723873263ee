"""Backlash in the URDF chain (sim_backend.chain, sim_backend.chain_backlash), each property against an
independent computation written here:

- play 0 on every joint is the rigid chain: an RK4 of pinocchio's ABA with the rotors as armature, the
  motor and the tanh-smoothed Coulomb friction written out here, to 1e-12;
- a one-joint chain (a point-mass pendulum URDF) with play is the single joint's two-inertia model
  (sim_backend.physics.ServoPhysics, its own closed-form pendulum and exactly-sticking stepper);
- in the play the link feels no motor torque: RNEA on the link bodies alone (no rotor) over the
  trajectory's finite-difference accelerations gives zero joint torque in the gap, the gear side there
  moves by its own motor and friction (J_m gear'' written here), and in contact the torque has the sign
  of the penetration (a contact never pulls);
- friction and contact damping off, bridges open: the energy (links by CRBA, rotors, gravity, the contact
  springs, written here) is conserved over 10 s for the OMX;
- through dynamixel-sdk: Present Position and Present Velocity are the link's, Present Current follows
  the gear side's speed.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from dynamixel_sdk import PacketHandler

from hil.clock import VirtualClock
from hil.config.emulator import emulator_config
from sim_backend.chain import ChainParams, ChainPlant, load_chain_model
from sim_backend.physics import ServoPhysics
from sim_backend.plant import FrictionParams, InertiaLoad, MotorParams, PendulumLoad, PhysicsParams
from sim_backend.transport import EmulatedPortHandler, build_bus

ROOT = Path(__file__).resolve().parents[2]
OMX, ARM2 = ROOT / "hil" / "data" / "omx.urdf", ROOT / "hil" / "data" / "arm2.urdf"
XM430 = MotorParams(k_t=1.783, k_e=2.491, resistance=5.217, gear_ratio=353.5, rotor_inertia=8.7e-8)
M, L, G = 0.11, 0.20, 9.81  # the paper's pendulum: bob [kg], rod [m], gravity [m/s^2]


# -- (a) play 0 is the rigid chain ---------------------------------------------------------------------
def test_play_zero_is_the_rigid_chain_to_1e_12() -> None:
    p = PhysicsParams(motor=XM430, friction=FrictionParams(coulomb=0.03, viscous=0.005), load=InertiaLoad())
    theta0, duties = (0.0, -1.0, 1.0, 0.0), (0.05, 0.12, -0.08, None)
    plant = ChainPlant(ChainParams(str(OMX), theta0=theta0, backlash=(0.0,) * 4), [p] * 4)
    for j in range(4):
        plant.advance_to(0.0, j, duties[j])
    for k in range(1, 201):  # 0.2 s, a ms at a time
        plant.advance_to(k * 1e-3, k % 4, duties[k % 4])
    m, f = p.motor, p.friction
    model = pin.buildModelFromUrdf(str(OMX))
    model.gravity.linear = np.array([0.0, 0.0, -9.80665])
    model.armature = np.full(4, m.rotor_inertia * m.gear_ratio**2)
    data = model.createData()
    kb = m.k_t * m.k_e / m.resistance

    def acc(q: np.ndarray, w: np.ndarray) -> np.ndarray:
        tau = np.zeros(4)
        for j, d in enumerate(duties):
            drive = 0.0 if d is None else m.k_t * (d * m.supply_voltage - m.k_e * w[j]) / m.resistance
            tau[j] = drive - f.viscous * w[j] - f.coulomb * math.tanh(w[j] / f.smoothing_velocity)
        return pin.aba(model, data, q, w, tau)

    q, w, h = np.array(theta0), np.zeros(4), p.step
    for _ in range(2000):  # classical RK4 on (q, w), the duties held
        v1, a1 = w, acc(q, w)
        v2 = w + 0.5 * h * a1
        a2 = acc(q + 0.5 * h * v1, v2)
        v3 = w + 0.5 * h * a2
        a3 = acc(q + 0.5 * h * v2, v3)
        v4 = w + h * a3
        a4 = acc(q + h * v3, v4)
        q, w = q + h / 6 * (v1 + 2 * v2 + 2 * v3 + v4), w + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
    got_q, got_w = plant.positions()
    np.testing.assert_allclose(got_q, q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got_w, w, rtol=0, atol=1e-12)
    for j, d in enumerate(duties):
        i = 0.0 if d is None else (d * m.supply_voltage - m.k_e * w[j]) / m.resistance
        assert plant.state(j).current == pytest.approx(i, abs=1e-12)
    assert kb > 0 and np.abs(q - theta0).max() > 0.05  # it moved, with back-EMF damping
    assert plant.gears()[0].tolist() == got_q.tolist()  # a rigid gear is its link


# -- (b) one joint: the single joint's two-inertia model -----------------------------------------------
def _pendulum_urdf(path: Path) -> Path:
    """A point mass M at L below a y-axis joint: J = M L^2 and gravity M G L sin(q), the PendulumLoad."""
    path.write_text(
        '<robot name="p"><link name="base"/><joint name="j" type="revolute"><parent link="base"/>'
        '<child link="l"/><axis xyz="0 1 0"/><limit lower="-9" upper="9" effort="9" velocity="9"/>'
        f'</joint><link name="l"><inertial><origin xyz="0 0 {-L}"/><mass value="{M}"/><inertia ixx="0" '
        'ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link></robot>'
    )
    return path


@pytest.mark.parametrize(
    ("coulomb", "duty", "omega0", "tol"),
    [
        (0.0, 0.1, 0.0, 1e-9),  # from rest to its equilibrium through the play, frictionless gear
        (0.03, 0.8, 3.0, 1e-9),  # over the top: the link runs ahead downhill, meets the other flank
        # from rest with Coulomb friction: the single joint sticks exactly, the chain's Coulomb is smooth
        # (tanh over smoothing_velocity = 5 mrad/s), which changes the break-away of the first few us
        (0.03, 0.1, 0.0, 1e-5),
    ],
)
def test_a_one_joint_chain_is_the_single_joint_with_backlash(
    tmp_path: Path, coulomb: float, duty: float, omega0: float, tol: float
) -> None:
    play = math.radians(0.33)
    pend = PendulumLoad(mass=M, length=L, damping=0.0, gravity=G)  # a URDF has no joint damping
    p = PhysicsParams(friction=FrictionParams(coulomb=coulomb, viscous=0.005, backlash=play), load=pend)
    single = ServoPhysics(p, theta0=0.3)
    chain = ChainPlant(ChainParams(str(_pendulum_urdf(tmp_path / "p.urdf")), gravity=G, theta0=(0.3,)), [p])
    rigid = ServoPhysics(PhysicsParams(friction=FrictionParams(coulomb=coulomb, viscous=0.005), load=pend))
    for plant in (single, rigid, chain.joint(0)):
        plant.set_state(0.3, omega0)
    worst, off_rigid, flanks = 0.0, 0.0, set()
    for k in range(1, 1001):  # 1 s of the held duty, a ms at a time
        t = k * 1e-3
        a, r, b = single.advance_to(t, duty), rigid.advance_to(t, duty), chain.joint(0).advance_to(t, duty)
        gap = chain.joint(0).gear_angle - b.theta
        worst = max(worst, abs(a.theta - b.theta), abs(single.gear_angle - chain.joint(0).gear_angle))
        worst = max(worst, abs(a.omega - b.omega) * 1e-2, abs(a.current - b.current) * 1e-2)
        off_rigid = max(off_rigid, abs(r.theta - b.theta))
        if abs(gap) > play / 2:
            flanks.add(gap > 0)
    assert worst < tol, worst
    assert off_rigid > 100 * tol  # the play matters at this tolerance: a rigid joint is far off
    assert True in flanks  # the gear drove the link through the play
    if omega0:
        assert flanks == {True, False}  # and the link, running ahead, met the other flank


# -- (c) in the play no motor torque reaches the link; a contact never pulls ----------------------------
def test_in_the_play_the_link_feels_no_motor_torque_and_a_contact_never_pulls() -> None:
    play, h = 0.02, 1e-4  # a wide play, crossed many times by duties that reverse
    p = PhysicsParams(friction=FrictionParams(coulomb=0.03, viscous=0.005), load=InertiaLoad(), step=h)
    chain = ChainParams(str(ARM2), theta0=(0.3, -0.2), backlash=(play, play))
    plant = ChainPlant(chain, [p, p])
    links = load_chain_model(chain)  # the link bodies alone: no rotor
    data = links.createData()
    rows = []
    for k in range(6001):  # 0.6 s at every step
        t = k * h
        duty = [0.5 if (t // 0.05) % 2 == 0 else -0.5, -0.4 if (t // 0.07) % 2 == 0 else 0.4]
        for j in (0, 1):
            plant.advance_to(t, j, duty[j])
        (q, w), (tg, wg) = plant.positions(), plant.gears()
        rows.append((q, w, tg - q, wg, duty))
    m, f = p.motor, p.friction
    jm, kb = m.rotor_inertia * m.gear_ratio**2, m.k_t * m.k_e / m.resistance
    hb, n_gap, n_gear, n_push = play / 2, 0, 0, 0
    for k in range(1, len(rows) - 1):
        q, w, delta, wg, duty = rows[k]
        if rows[k - 1][4] != duty or rows[k + 1][4] != duty:
            continue  # a duty switch inside the difference
        tau = pin.rnea(links, data, q, w, (rows[k + 1][1] - rows[k - 1][1]) / (2 * h))
        gear_acc = (rows[k + 1][3] - rows[k - 1][3]) / (2 * h)
        for j in (0, 1):
            side = {int(np.sign(rows[i][2][j])) if abs(rows[i][2][j]) > hb else 0 for i in (k - 1, k, k + 1)}
            if side == {0}:  # in the gap: the link by gravity and coupling only; the gear by its motor
                n_gap += 1
                assert abs(tau[j]) < 1e-3, (k, j, tau[j])
                if abs(wg[j]) < 10 * f.smoothing_velocity:
                    continue  # the Coulomb tanh's knee: too sharp for a central difference over 0.2 ms
                n_gear += 1
                motor = m.k_t * duty[j] * m.supply_voltage / m.resistance - kb * wg[j]
                fric = f.viscous * wg[j] + f.coulomb * math.tanh(wg[j] / f.smoothing_velocity)
                assert jm * gear_acc[j] == pytest.approx(motor - fric, abs=1e-3), (k, j)
            elif len(side) == 1:  # in contact on one flank: it pushes, never pulls
                n_push += 1
                assert tau[j] * side.pop() > -1e-3, (k, j, tau[j], delta[j])
    assert n_gap > 1000 and n_gear > 1000 and n_push > 1000  # both regimes, on both joints, many times


# -- (d) energy --------------------------------------------------------------------------------------
def test_omx_with_play_conserves_energy_with_friction_off_and_no_torque() -> None:
    """10 s of free swinging with the XM430's 0.25 deg play on every joint, friction, viscous and contact
    damping off, bridges open. E = 1/2 w^T B w (links, CRBA) + 1/2 J_m gear'^2 (rotors) + gravity +
    1/2 k (|gear - q| - b/2)^2 in contact. |E(t) - E(0)| < 5e-5 J against ~0.5 J of kinetic energy: RK4
    through the non-smooth contact onsets drifts 9e-6 J here at the 0.1 ms step and 1.3e-6 J at 0.05 ms
    (the rigid chain's 1e-9 J has no contacts); a contact that kept the rotor in the links' mass matrix,
    or lost the springs' energy, is off by far more."""
    play = math.radians(0.25)
    fr = FrictionParams(coulomb=0.0, viscous=0.0, gear_damping=0.0)
    p = PhysicsParams(motor=XM430, friction=fr, load=InertiaLoad())
    chain = ChainParams(str(OMX), theta0=(0.3, 0.6, -0.4, 0.8), backlash=(play,) * 4)
    plant = ChainPlant(chain, [p] * 4)
    model = load_chain_model(chain)
    data = model.createData()
    jm = XM430.rotor_inertia * XM430.gear_ratio**2

    def energy() -> tuple[float, float, int]:
        (q, w), (tg, wg) = plant.positions(), plant.gears()
        B = np.triu(pin.crba(model, data, q))
        B = B + np.triu(B, 1).T
        pin.forwardKinematics(model, data, q)
        g = -model.gravity.linear[2]
        potential = sum(
            model.inertias[k].mass * g * (data.oMi[k].act(model.inertias[k].lever))[2]
            for k in range(1, model.njoints)
        )
        pen = np.maximum(np.abs(tg - q) - play / 2, 0.0)
        kinetic = 0.5 * w @ B @ w + 0.5 * jm * wg @ wg
        return kinetic + potential + 0.5 * fr.gear_stiffness * pen @ pen, kinetic, int((pen > 0).sum())

    e0, _, _ = energy()
    drift, kinetic_peak, contacts = 0.0, 0.0, 0
    for k in range(1, 101):  # every 0.1 s
        plant.advance_to(0.1 * k, k % 4, None)
        e, kinetic, n = energy()
        drift, kinetic_peak, contacts = max(drift, abs(e - e0)), max(kinetic_peak, kinetic), contacts + n
    assert kinetic_peak > 0.05 and contacts > 20  # it swung, through contacts
    assert drift < 5e-5, drift


# -- encoder semantics through the bus --------------------------------------------------------------
def _omx_xm430() -> tuple[Any, VirtualClock, Any, EmulatedPortHandler]:
    """The OMX of XM430-W350s (their datasheet play by default) at its home pose, joints resting until
    armed, on a lock-step bus opened through dynamixel-sdk's port interface."""
    cfg = emulator_config(
        {
            "ids": [1, 2, 3, 4],
            "baud": 3_000_000,
            "model": "XM430-W350",
            "chain": {"urdf": str(OMX), "theta0": [0.0, -1.0, 1.0, 0.0], "rest_until_armed": True},
        },
        "test.toml",
    )
    clock = VirtualClock()
    bus = build_bus(cfg, clock, wire_timing=False)
    port = EmulatedPortHandler(bus)
    assert port.openPort() and port.setBaudRate(3_000_000)
    return cfg, clock, bus, port


def test_present_position_and_velocity_are_the_link_s_and_current_follows_the_gear() -> None:
    """The OMX of XM430-W350s with their datasheet play (the chain default), driven at a Goal PWM from the
    home pose (the other joints on their rest): within the play the link falls under gravity while the gear
    spins up the other way; the registers read
    through dynamixel-sdk against the ticks, velocity units and current written here."""
    cfg, clock, bus, port = _omx_xm430()
    assert cfg.chain is not None and cfg.chain.backlash == (math.radians(0.25),) * 4  # the datasheet play
    ph = PacketHandler(2.0)
    assert ph.write1ByteTxRx(port, 3, 11, 16)[1] == 0  # Operating Mode: PWM
    assert ph.write1ByteTxRx(port, 3, 64, 1)[1] == 0
    assert ph.write2ByteTxRx(port, 3, 100, -400 & 0xFFFF)[1] == 0  # Goal PWM -400 / 885: against gravity
    clock.advance(2e-3)

    def s32(v: int) -> int:
        return v - (1 << 32) if v >= 1 << 31 else v

    pos, vel = s32(ph.read4ByteTxRx(port, 3, 132)[0]), s32(ph.read4ByteTxRx(port, 3, 128)[0])
    amps = ph.read2ByteTxRx(port, 3, 126)[0]
    amps = (amps - (1 << 16) if amps >= 1 << 15 else amps) * 2.69e-3
    plant = bus.servo(3).physics.plant
    (q, w), (tg, wg) = plant.positions(), plant.gears()
    assert abs(wg[2] - w[2]) > 0.3 and abs(tg[2] - q[2]) < math.radians(0.25) / 2  # in the play, apart
    assert pos == round(q[2] / (2 * math.pi / 4096))
    assert vel == int(w[2] / (0.229 * 2 * math.pi / 60))
    d = -400 / 885
    i_gear = (d * 12.0 - 12.0 / (46 * 2 * math.pi / 60) * wg[2]) / (12.0 / 2.3)  # XM430: 12 V / 2.3 A stall
    i_link = (d * 12.0 - 12.0 / (46 * 2 * math.pi / 60) * w[2]) / (12.0 / 2.3)
    assert amps == pytest.approx(i_gear, abs=2.69e-3)
    assert abs(i_gear - i_link) > 5 * 2.69e-3  # the link's speed would read otherwise


def test_in_current_mode_a_chain_joint_s_current_loop_holds_goal_current_inside_the_play() -> None:
    """Current mode on the OMX's joint 3 with its play: the emulated current loop sets the duty from the
    winding's speed, the gear side's, so the winding current is Goal Current while the gear spins up inside
    the play and the link does not (had the loop used the link's speed, the back-EMF of the gear's
    speed would go uncompensated). The duty that does it is written here: (R I* + k_e w_gear) / V."""
    _cfg, clock, bus, port = _omx_xm430()
    ph = PacketHandler(2.0)
    assert ph.write1ByteTxRx(port, 3, 11, 0)[1] == 0  # Operating Mode: current
    assert ph.write1ByteTxRx(port, 3, 64, 1)[1] == 0
    i_goal = -150  # units of 2.69 mA: against gravity, as the PWM case above
    assert ph.write2ByteTxRx(port, 3, 102, i_goal & 0xFFFF)[1] == 0
    clock.advance(2e-3)
    amps = ph.read2ByteTxRx(port, 3, 126)[0]
    amps = amps - (1 << 16) if amps >= 1 << 15 else amps
    plant = bus.servo(3).physics.plant
    (q, w), (tg, wg) = plant.positions(), plant.gears()
    assert abs(wg[2] - w[2]) > 0.2 and abs(tg[2] - q[2]) < math.radians(0.25) / 2  # in the play, apart
    assert amps == pytest.approx(i_goal, abs=1)  # Present Current: the goal, to the unit
    k_e, r = 12.0 / (46 * 2 * math.pi / 60), 12.0 / 2.3
    # the link's speed in the loop would leave this much current unexplained
    assert abs(k_e * (wg[2] - w[2]) / r) > 3 * 2.69e-3


@pytest.mark.parametrize(
    ("extra", "chain_extra", "expected"),
    [
        ({}, {}, (math.radians(0.25),) * 4),  # the XM430-W350 row's datasheet play on every joint
        ({"models": ["XM430-W350"] * 3 + ["XL430-W250"]}, {}, (math.radians(0.25),) * 3 + (0.0,)),  # N/A
        ({"plant": {"friction": {"backlash": 0.0}}}, {}, ()),  # the friction table's play: every joint's
        ({"plant": {"preset": "bam-mx64-m1"}}, {}, ()),  # a published fit as published: no play
        ({}, {"backlash": [0.01, 0.0, 0.0, 0.02]}, (0.01, 0.0, 0.0, 0.02)),  # per joint
    ],
)
def test_a_chain_joint_s_play_defaults_to_its_servo_model_s_datasheet(
    extra: dict, chain_extra: dict, expected: tuple
) -> None:
    table = {"ids": [1, 2, 3, 4], "model": "XM430-W350", "chain": {"urdf": str(OMX), **chain_extra}, **extra}
    cfg = emulator_config(table, "test.toml")
    assert cfg.chain is not None and cfg.chain.backlash == pytest.approx(expected, abs=1e-15)


def test_a_chain_with_the_wrong_number_of_ids_says_so_not_backlash() -> None:
    cfg = emulator_config({"ids": [1, 2], "model": "XM430-W350", "chain": {"urdf": str(OMX)}}, "test.toml")
    with pytest.raises(ValueError, match="give 4 servo IDs"):
        build_bus(cfg, VirtualClock(), wire_timing=False)
