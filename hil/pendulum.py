"""The rotational pendulum of the paper's Sec. IV.B: the controller's model of the plant.

Angles here are *pendulum* angles: q = 0 hanging straight down, q = pi upright. The servo reports
its own shaft angle; `mount_angle` is the shaft angle at which the pendulum hangs, so
q = theta_servo - mount_angle. The paper's target theta_d = pi is the upright position.

Dynamics (one joint of paper (26)):

    J ddq + b dq + m g l sin(q) = tau,     J = m l^2 + J_rotor,   b = k l^2

The paper's damping constant k [kg/s] is a viscous drag force k * (l dq) acting at the bob; about the
joint that is the torque k l^2 dq, hence b = k l^2 [N m s/rad]. The emulator's physics uses the
same convention (sim_backend.physics), so a model that matches the true plant cancels it exactly.
J_rotor is the motor rotor inertia reflected through the 193:1 gearbox (n^2 J_motor; default
8.7e-8 kg m^2 * 193^2 = 3.24e-3 kg m^2, the emulator's motor, comparable to the bob's m l^2 = 4.4e-3).

Computed torque (paper (27) for one joint): tau = J v + b dq + m g l sin(q) turns the plant into the
double integrator ddq = v of paper (1) with e = [q - theta_d, dq], on which the TBG laws of
Theorems 3.2 / 3.3 compute v. Friction in the gearbox is the driver's business (its motor model
adds the friction compensation when it converts torque to PWM duty).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hil.schema import rng

G_STANDARD = 9.80665  # m/s^2


@dataclass(frozen=True, slots=True)
class PendulumParams:
    """The controller's model of the pendulum, in SI units. Defaults: the paper's Sec. IV.B rig."""

    mass: float = field(default=0.11, metadata=rng(lo=0.0, lo_open=True, hi=5.0, unit="kg"))
    length: float = field(default=0.20, metadata=rng(lo=0.0, lo_open=True, hi=2.0, unit="m"))
    damping: float = field(default=0.11, metadata=rng(lo=0.0, hi=100.0, unit="kg/s"))
    rotor_inertia: float = field(default=3.24e-3, metadata=rng(lo=0.0, hi=1.0, unit="kg m^2"))
    gravity: float = field(default=G_STANDARD, metadata=rng(lo=0.0, hi=20.0, unit="m/s^2"))
    mount_angle: float = field(default=0.0, metadata=rng(lo=-4 * math.pi, hi=4 * math.pi, unit="rad"))

    @property
    def inertia(self) -> float:
        """J = m l^2 + reflected rotor inertia [kg m^2]."""
        return self.mass * self.length**2 + self.rotor_inertia

    @property
    def viscous(self) -> float:
        """b = k l^2 [N m s/rad]: the paper's bob drag k [kg/s] as a joint torque coefficient."""
        return self.damping * self.length**2

    @property
    def gravity_torque(self) -> float:
        """m g l [N m]: the peak gravity torque (pendulum horizontal)."""
        return self.mass * self.gravity * self.length

    def pendulum_angle(self, theta_servo: ArrayLike) -> NDArray[np.float64] | float:
        """Servo shaft angle [rad] -> pendulum angle q [rad] (0 = hanging)."""
        return np.asarray(theta_servo, dtype=float) - self.mount_angle

    def servo_angle(self, q: ArrayLike) -> NDArray[np.float64] | float:
        """Pendulum angle q [rad] -> servo shaft angle [rad]."""
        return np.asarray(q, dtype=float) + self.mount_angle


def computed_torque(p: PendulumParams, q: ArrayLike, dq: ArrayLike, v: ArrayLike) -> NDArray[np.float64]:
    """Paper (27) for one joint: tau = J v + b dq + m g l sin(q) [N m], vectorized over arrays."""
    q_, dq_, v_ = (np.asarray(x, dtype=float) for x in (q, dq, v))
    return p.inertia * v_ + p.viscous * dq_ + p.gravity_torque * np.sin(q_)


def computed_torque_scalar(p: PendulumParams, q: float, dq: float, v: float) -> float:
    """The same as `computed_torque` for one sample, without numpy overhead (the 1 kHz path)."""
    return p.inertia * v + p.viscous * dq + p.gravity_torque * math.sin(q)


def acceleration(p: PendulumParams, q: ArrayLike, dq: ArrayLike, tau: ArrayLike) -> NDArray[np.float64]:
    """Forward dynamics: ddq = (tau - b dq - m g l sin q) / J [rad/s^2]."""
    q_, dq_, tau_ = (np.asarray(x, dtype=float) for x in (q, dq, tau))
    return (tau_ - p.viscous * dq_ - p.gravity_torque * np.sin(q_)) / p.inertia


def error_state(q: float, dq: float, theta_d: float) -> NDArray[np.float64]:
    """e = [q - theta_d, dq], the integrator-chain state of paper (1) for n = 2."""
    return np.array([q - theta_d, dq], dtype=float)
