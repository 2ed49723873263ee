"""Per-joint motors in a URDF chain through the config (`[emulator] models`, one true motor per ID from its
servo model: hil.config.emulator builds `plants`, sim_backend.build_bus hands them to the ChainPlant).

The OMX with joints 1-3 XM430-W350 and joint 4 an XL430-W250, driven in PWM mode through dynamixel-sdk:
each joint's motor torque against the datasheet written here (e-manual: XM430-W350 4.1 N m / 2.3 A stall
and 46 rpm no load at 12 V; XL430-W250 1.5 N m / 1.4 A and 61 rpm at 12 V): tau = T_stall (d - omega /
omega_no_load), i = I_stall (d - omega / omega_no_load); and the first millisecond's accelerations against
B(q) q'' = tau - g(q) with each joint's own reflected rotor (CRBA and the gravity vector, not the plant's
ABA). A chain that gave every joint the first joint's motor fails on joint 4 (2.7x its stall torque)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from dynamixel_sdk import PacketHandler

from hil.clock import VirtualClock
from hil.config.emulator import emulator_config
from sim_backend.transport import EmulatedPortHandler, build_bus

OMX = Path(__file__).resolve().parents[2] / "hil" / "data" / "omx.urdf"
RPM = 2.0 * math.pi / 60.0
# (stall torque [N m], stall current [A], no-load speed [rad/s], gear ratio) at 12 V, from the e-manual
XM430 = (4.1, 2.3, 46.0 * RPM, 353.5)
XL430 = (1.5, 1.4, 61.0 * RPM, 258.5)
ROTOR = 8.7e-8  # [kg m^2] the emulator's rotor guess for both (sim_backend.firmware_models)
IDS = (1, 2, 3, 4)
POSE = (0.2, -0.4, 0.6, 0.3)  # [rad], URDF angles (mount 0)
GOAL_PWM = (300, -200, 150, 400)  # of 885 = full duty


def _bus(clock: VirtualClock):
    cfg = emulator_config(
        {
            "ids": list(IDS),
            "baud": 3_000_000,
            "models": ["XM430-W350", "XM430-W350", "XM430-W350", "XL430-W250"],
            # the motors alone, on rigid gear trains (the XM430's datasheet play is a chain joint's default:
            # with it the back-EMF would follow the gear side, not the link speed this test reads)
            "plant": {"friction": {"coulomb": 0.0, "viscous": 0.0, "backlash": 0.0}},
            "chain": {"urdf": str(OMX), "theta0": list(POSE)},
        },
        "test.toml",
    )
    bus = build_bus(cfg, clock, wire_timing=False)
    port = EmulatedPortHandler(bus)
    assert port.openPort() and port.setBaudRate(3_000_000)
    return bus, port, PacketHandler(2.0)


def test_each_joint_of_a_chain_has_its_own_servo_model_s_motor() -> None:
    clock = VirtualClock()
    bus, port, ph = _bus(clock)
    for dxl, raw in zip(IDS, GOAL_PWM, strict=True):
        assert ph.write1ByteTxRx(port, dxl, 11, 16)[1] == 0  # Operating Mode: PWM
        assert ph.write1ByteTxRx(port, dxl, 64, 1)[1] == 0  # Torque Enable
        assert ph.write2ByteTxRx(port, dxl, 100, raw & 0xFFFF)[1] == 0  # Goal PWM
    rows = (XM430, XM430, XM430, XL430)
    omega0 = None
    for dt in (1e-6, 1e-4, 1e-3, 2e-2):  # from a partial first step (omega ~ 0) to joints turning
        clock.advance(dt)
        ph.ping(port, 1)  # a packet: the bus brings the plant to now
        states = [bus.servo(i).physics.state for i in IDS]
        for k, (s, raw, (t_stall, i_stall, w_nl, _)) in enumerate(zip(states, GOAL_PWM, rows, strict=True)):
            d = raw / 885
            assert bus.servo(IDS[k]).duty_applied == pytest.approx(d)
            assert s.voltage == pytest.approx(12.0)
            assert s.torque_motor == pytest.approx(t_stall * (d - s.omega / w_nl), rel=1e-9, abs=1e-12), k
            assert s.current == pytest.approx(i_stall * (d - s.omega / w_nl), rel=1e-9, abs=1e-12), k
        if omega0 is None:
            omega0 = np.array([s.omega for s in states]) / 1e-6
    assert max(abs(s.omega) for s in states) > 0.1  # the back-EMF term was exercised
    # the accelerations at rest: each joint's torque and its own reflected rotor (J_rotor N^2)
    model = pin.buildModelFromUrdf(str(OMX))
    model.gravity.linear = np.array([0.0, 0.0, -9.80665])
    data = model.createData()
    q = np.array(POSE)
    B = np.triu(pin.crba(model, data, q))
    B = B + np.triu(B, 1).T + np.diag([ROTOR * r[3] ** 2 for r in rows])
    tau = np.array([r[0] * raw / 885 for r, raw in zip(rows, GOAL_PWM, strict=True)])
    acc = np.linalg.solve(B, tau - pin.computeGeneralizedGravity(model, data, q))
    # omega after 1 us (a partial RK4 step) / 1 us: the back-EMF's damping changes it by ~4e-5 there
    np.testing.assert_allclose(omega0, acc, rtol=1e-3)
