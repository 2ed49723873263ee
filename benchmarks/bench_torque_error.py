"""Delivered joint torque: current mode against PWM + motor model, true motor constants off by +-10 %.

One emulated XM430-W350 (sim_backend) on a bare inertia, driven through the real driver at 1 kHz in
virtual time with a torque request tau*(t) = 0.6 sin(2 pi t) + 0.3 sin(7 t) N m for 2 s. The driver uses
the model's nominal constants (drivers/models: k_t, k_e, R from the e-manual stall point); the emulated
motor's k_t, k_e and R are each scaled by 0.9 or 1.1 (8 corners). The delivered torque is the true motor
torque at the joint, k_t,true * i (the emulator's winding current). Printed: the RMS and peak error of
delivered against requested torque, per corner and mode, and the worst corner.

    python benchmarks/bench_torque_error.py
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np

from drivers.dynamixel import Bus
from drivers.servo import DriverSettings, ServoSettings, TorqueServo
from hil.clock import VirtualClock
from sim_backend import EmulatedPortHandler, EmulatorConfig, build_bus
from sim_backend.firmware_models import firmware_model
from sim_backend.physics import FrictionParams, InertiaLoad, PhysicsParams

MODEL = "XM430-W350"
DT, T_END = 1e-3, 2.0


def tau_request(t: float) -> float:
    return 0.6 * math.sin(2 * math.pi * t) + 0.3 * math.sin(7.0 * t)


def run(actuation: str, kt: float, ke: float, r: float) -> tuple[float, float]:
    nominal = firmware_model(MODEL).motor
    true = dataclasses.replace(
        nominal, k_t=nominal.k_t * kt, k_e=nominal.k_e * ke, resistance=nominal.resistance * r
    )
    plant = PhysicsParams(
        motor=true, load=InertiaLoad(0.05), friction=FrictionParams(coulomb=0.0, viscous=0.0)
    )
    clock = VirtualClock()
    emu = build_bus(
        EmulatorConfig(ids=(1,), baud=3_000_000, model=MODEL, plant=plant), clock, wire_timing=False
    )
    bus = Bus.open(EmulatedPortHandler(emu), 3_000_000, 2)
    servo = TorqueServo(
        bus, [ServoSettings(id=1, actuation=actuation)], clock=clock, settings=DriverSettings()
    )
    servo.configure()
    servo.enable()
    errors = []
    t = 0.0
    while t < T_END:
        servo.read()
        want = tau_request(t)
        servo.write([want])
        clock.advance(DT / 2)  # mid-period: the command has acted, the next one not yet sent
        truth = emu.servo(1).true_state()
        errors.append(true.k_t * truth.current - want)
        clock.advance(DT / 2)
        t += DT
    servo.safe_stop()
    bus.close()
    e = np.asarray(errors)
    return float(np.sqrt(np.mean(e**2))), float(np.max(np.abs(e)))


def main() -> None:
    print(
        f"{MODEL}, tau* = 0.6 sin(2 pi t) + 0.3 sin(7 t) N m, 2 s at 1 kHz; error = k_t,true i - tau* [N m]"
    )
    print(f"{'k_t':>5} {'k_e':>5} {'R':>5}   {'current RMS':>11} {'peak':>6}   {'PWM RMS':>8} {'peak':>6}")
    worst = {"current": 0.0, "pwm": 0.0}
    for kt, ke, r in itertools.product((0.9, 1.1), repeat=3):
        cur = run("current", kt, ke, r)
        pwm = run("pwm", kt, ke, r)
        worst["current"] = max(worst["current"], cur[0])
        worst["pwm"] = max(worst["pwm"], pwm[0])
        print(f"{kt:>5} {ke:>5} {r:>5}   {cur[0]:>11.4f} {cur[1]:>6.3f}   {pwm[0]:>8.4f} {pwm[1]:>6.3f}")
    print(f"worst RMS: current mode {worst['current']:.4f} N m, PWM + motor model {worst['pwm']:.4f} N m")


if __name__ == "__main__":
    main()
