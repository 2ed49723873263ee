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
Theorems 3.2 / 3.3 compute v. Gearbox friction tau_f(w) = c sign(w) + b_f w (Coulomb + viscous, the
config's [motor] friction) is compensated by one of (`FrictionCompensation`, `[controller]
friction_compensation`):

- "reference" (default): feed-forward from the DESIRED velocity, tau += tau_f(dq_ref), the usual
  computed-torque remedy (the reference is noise-free, so the Coulomb term can switch with the exact sign
  of dq_ref and does not fade out during the TBG's slow final approach), and the driver's back-EMF
  compensation corrected for the quantization of the velocity reading (`FrictionCompensation`).
  Where there is no reference velocity (t >= t_f, where H(t) e_i = 0 by (19), or a regulation law such
  as Polyakov's), `FrictionCompensation.torque` compensates from the measured velocity while moving and,
  at rest, pushes with c in the direction of the feedback demand v while |e1| exceeds a deadband; inside
  the deadband nothing, so the static friction itself holds the target and no limit cycle can start.
- "measured": the driver's motor model compensates tau_f from the measured velocity (faded to zero below
  0.05 rad/s against velocity noise): at rest nothing breaks the stiction.
- "off": no compensation.

In "reference" and "off" modes the driver's motor model gets zero friction, so nothing is counted twice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hil.models.gear_friction import GearFriction

G_STANDARD = 9.80665  # m/s^2


@dataclass(frozen=True, slots=True)
class PendulumParams:
    """The controller's model of the pendulum, in SI units. Defaults: the paper's Sec. IV.B rig."""

    mass: float = field(default=0.11, metadata={"lo": 0.0, "lo_open": True, "hi": 5.0, "unit": "kg"})
    length: float = field(default=0.20, metadata={"lo": 0.0, "lo_open": True, "hi": 2.0, "unit": "m"})
    damping: float = field(default=0.11, metadata={"lo": 0.0, "hi": 100.0, "unit": "kg/s"})
    rotor_inertia: float = field(default=3.24e-3, metadata={"lo": 0.0, "hi": 1.0, "unit": "kg m^2"})
    gravity: float = field(default=G_STANDARD, metadata={"lo": 0.0, "hi": 20.0, "unit": "m/s^2"})
    mount_angle: float = field(default=0.0, metadata={"lo": -4 * math.pi, "hi": 4 * math.pi, "unit": "rad"})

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


FRICTION_MODES = ("reference", "measured", "off")


@dataclass(frozen=True, slots=True)
class FrictionCompensation:
    """The loop's velocity-dependent feed-forward in mode "reference" (see the module docstring).

    coulomb [N m] and viscous [N m s/rad]: the identified gearbox friction (the config's [motor]).
    back_emf [N m s/rad] = k_t k_e / R, the back-EMF the driver compensates from the MEASURED velocity, and
    velocity_lsb [rad/s], the resolution of that reading (Present Velocity, 0.229 rpm): the firmware's
    integer conversion truncates toward zero (sim_backend.physics.velocity_units), so a reading r says the
    speed lies in [r, r + lsb) away from zero and the driver's compensation is short by up to one LSB
    times back_emf, ~0.01 N m: a third of the Coulomb friction, and enough to leave Theorem 3.2's soft
    K_f = [11, 1.1] 0.05 rad behind at t_f. The missing back_emf (estimate - reading) is added, the
    estimate being the reference velocity clipped into that interval (or its middle in regulation).
    deadband [rad]: in regulation no compensation once |e1| is below it; rest_speed [rad/s]: below this
    reading the joint counts as at rest (two LSBs). gear: the richer friction budget (Stribeck, directional
    load-dependent: hil.models.gear_friction, its K_c = coulomb), None for Coulomb-viscous: the Coulomb
    term c sign(w) becomes the push that budget needs at the motor torque it implies (`GearFriction.push`),
    which needs the computed torque tau_ct and the load's torque tau_e of `torque`."""

    coulomb: float = 0.0
    viscous: float = 0.0
    deadband: float = 0.003
    back_emf: float = 0.0
    velocity_lsb: float = 0.0
    rest_speed: float = 0.05
    gear: GearFriction | None = None

    def speed_interval(self, dq: float) -> tuple[float, float]:
        """Where the true speed lies given the reading dq: [dq, dq + lsb] (mirrored for dq < 0), the
        firmware truncating toward zero; (-lsb, lsb) for a zero reading."""
        lsb = self.velocity_lsb
        if dq > 0.0:
            return dq, dq + lsb
        if dq < 0.0:
            return dq - lsb, dq
        return -lsb, lsb

    def friction(self, w: float, sigma: float, tau_ct: float = 0.0, tau_e: float = 0.0) -> float:
        """tau_f for motion in direction sigma at speed w: c sigma + b_f w (Coulomb-viscous), or the
        richer budget's push at tau_ct + b_f w and tau_e (`gear`) + b_f w."""
        visc = self.viscous * w
        if self.gear is None:
            return math.copysign(self.coulomb, sigma) + visc
        return self.gear.push(math.copysign(1.0, sigma), tau_ct + visc, tau_e, w) + visc

    def torque(
        self, dq_ref: float, e1: float, dq: float, v: float, tau_ct: float = 0.0, tau_e: float = 0.0
    ) -> float:
        """The torque to add to the computed torque (27) [N m].

        Tracking (dq_ref != 0): tau_f(dq_ref) = c sign(dq_ref) + b dq_ref, plus back_emf times (speed
        estimate - reading), the estimate being dq_ref clipped into `speed_interval(dq)`. Regulation
        (dq_ref == 0: t >= t_f, where H(t) e_i = 0 by (19), or a law without a reference): |e1| <
        deadband: 0, the static friction holds the target (no limit cycle); moving (|dq| >= rest_speed):
        tau_f(dq) and the back-EMF correction to the middle of the interval, both opposing real losses;
        at rest: c sign(v), breaking the stiction in the direction the feedback asks for. With `gear`, each
        c sign(.) is the richer budget's push (`friction`) at the computed torque tau_ct (27) and the load's
        torque tau_e = -(b dq + m g l sin q)."""
        if dq_ref != 0.0:
            lo, hi = self.speed_interval(dq)
            speed = lo if dq_ref < lo else (hi if dq_ref > hi else dq_ref)
            return self.friction(dq_ref, dq_ref, tau_ct, tau_e) + self.back_emf * (speed - dq)
        if abs(e1) < self.deadband:
            return 0.0
        if abs(dq) >= self.rest_speed:
            half = math.copysign(0.5 * self.velocity_lsb, dq)
            return self.friction(dq, dq, tau_ct, tau_e) + self.back_emf * half
        return self.friction(0.0, v, tau_ct, tau_e) if v != 0.0 else 0.0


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
