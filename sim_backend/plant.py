"""The emulated plant's parameters: motor, gear friction, load, integration step and thermal node.

The model these feed is described in `sim_backend.physics`. SI units throughout. Each field's metadata is a
plain dict (lo, hi, lo_open, hi_open, choices, unit) that the config reader in `hil.config.emulator`
checks; cross-field checks are `__post_init__` ValueErrors, which that reader turns into config errors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

# Half of RK4's real-axis stability limit (2.785): past it the friction tanh would ring step to step.
_MAX_STEP_STIFFNESS = 1.4


@dataclass(frozen=True)
class MotorParams:
    """Joint-side DC motor model behind the gearbox (facts/dynamixel-mx28.md, derived at 12 V).

    rotor_inertia is motor side; the joint sees rotor_inertia * gear_ratio**2. ROBOTIS does not publish it.
    The MX-28 uses a maxon coreless motor (e-manual MX-28 specifications); maxon's 17 mm coreless (RE-max 17
    class) datasheets list rotor inertias of about 0.8-0.9 g cm^2, so we take 0.87 g cm^2 = 8.7e-8 kg m^2,
    which reflects to 3.2e-3 kg m^2 at 193:1: comparable to the paper's pendulum m l^2 = 4.4e-3 kg m^2, so
    a controller that omits it underestimates the joint inertia by about 40 %. Identify it on the real servo.
    """

    supply_voltage: float = field(default=12.0, metadata={"lo": 0.0, "lo_open": True, "unit": "V"})
    k_t: float = field(default=1.79, metadata={"lo": 0.0, "lo_open": True, "unit": "N m/A"})
    k_e: float = field(default=2.08, metadata={"lo": 0.0, "lo_open": True, "unit": "V s/rad"})
    resistance: float = field(default=8.6, metadata={"lo": 0.0, "lo_open": True, "unit": "ohm"})
    gear_ratio: float = field(default=193.0, metadata={"lo": 0.0, "lo_open": True})
    rotor_inertia: float = field(default=8.7e-8, metadata={"lo": 0.0, "unit": "kg m^2"})

    @property
    def reflected_inertia(self) -> float:
        """Rotor inertia seen at the joint [kg m^2]."""
        return self.rotor_inertia * self.gear_ratio**2

    @property
    def back_emf_damping(self) -> float:
        """k_t k_e / R [N m s/rad]: the braking slope of a driven (or shorted) bridge, 0.434 by default."""
        return self.k_t * self.k_e / self.resistance


# The MX-28's gear play (e-manual: 20 arcmin, 0.33 deg). The emulated MX-28's default: its row in
# `sim_backend.firmware_models` carries it, and the config reader puts it under the single joint's friction
# (`hil.config.emulator`); FrictionParams itself defaults to the rigid gear train.
MX28_BACKLASH = math.radians(0.33)

_LOAD = {"lo": 0.0, "hi": 1.0}  # a fraction of the torque carried through the gearbox
_QUAD = {"lo": 0.0, "unit": "1/(N m)"}


@dataclass(frozen=True)
class FrictionParams:
    """Gear friction referred to the joint: the budget of `sim_backend.friction` (BAM's M1-M6), viscous
    friction, and the backlash of the gear train.

    coulomb (K_c) and viscous (K_v) are rough guesses for an MX-28 gear train (not published); they lower
    the default no-load speed by about 2.5 % below the ideal V / k_e. stiction (K_c + K_cs; > coulomb to take
    effect, 0 = off) is the budget at rest, falling to coulomb over stribeck_velocity (omega_s) with the
    exponent stribeck_exponent (alpha; 2 is a Gaussian). load_motor / load_external (K_lm / K_le) add
    |K_le tau_e - K_lm tau_m| (load-dependent friction, M3 with both equal; directional, M5, when they
    differ),
    load_motor_stribeck / load_external_stribeck (K_lms / K_les) the same times the Stribeck factor, and
    quadratic_motor / quadratic_external (K_qm / K_qe) M6's quadratic terms.
    backlash [rad] is the total play of the gear train; 0 (this class's default) keeps the rigid model. The
    emulated servo's default is its model's datasheet play (`FirmwareModel.backlash`: the MX-28's 0.33 deg =
    5.76e-3 rad, MX28_BACKLASH), set by the config reader for a single joint. With backlash, gear_stiffness
    [N m/rad] and gear_damping [N m s/rad] describe the contact once the play is taken up (guesses: 100 N m/
    rad deflects 1.4 deg at the 2.5 N m stall torque).
    smoothing_velocity is the tanh width of the coupled arm's Coulomb friction (`sim_backend.coupled`, which
    does not stick exactly and takes only coulomb, viscous and stiction); the single joint sticks exactly.
    """

    coulomb: float = field(default=0.03, metadata={"lo": 0.0, "unit": "N m"})
    viscous: float = field(default=0.005, metadata={"lo": 0.0, "unit": "N m s/rad"})
    stiction: float = field(default=0.0, metadata={"lo": 0.0, "unit": "N m"})
    backlash: float = field(default=0.0, metadata={"lo": 0.0, "unit": "rad"})
    smoothing_velocity: float = field(default=5e-3, metadata={"lo": 0.0, "lo_open": True, "unit": "rad/s"})
    stribeck_velocity: float = field(default=0.05, metadata={"lo": 0.0, "lo_open": True, "unit": "rad/s"})
    gear_stiffness: float = field(default=100.0, metadata={"lo": 0.0, "lo_open": True, "unit": "N m/rad"})
    gear_damping: float = field(default=0.05, metadata={"lo": 0.0, "unit": "N m s/rad"})
    stribeck_exponent: float = field(default=2.0, metadata={"lo": 0.0, "lo_open": True, "hi": 20.0})
    load_motor: float = field(default=0.0, metadata=_LOAD)
    load_external: float = field(default=0.0, metadata=_LOAD)
    load_motor_stribeck: float = field(default=0.0, metadata=_LOAD)
    load_external_stribeck: float = field(default=0.0, metadata=_LOAD)
    quadratic_motor: float = field(default=0.0, metadata=_QUAD)
    quadratic_external: float = field(default=0.0, metadata=_QUAD)

    def __post_init__(self) -> None:
        if self.stiction and self.stiction < self.coulomb:
            raise ValueError(
                f"stiction = {self.stiction} is below coulomb = {self.coulomb}: use stiction >= coulomb, "
                "or 0 to turn it off"
            )

    @property
    def peak(self) -> float:
        """Largest friction torque at low speed without load [N m]: the stiction if used, else coulomb."""
        return max(self.coulomb, self.stiction)

    @property
    def coulomb_viscous_only(self) -> bool:
        """Whether the budget is the constant coulomb (+ stiction): none of the load or quadratic terms."""
        return not (
            self.load_motor
            or self.load_external
            or self.load_motor_stribeck
            or self.load_external_stribeck
            or self.quadratic_motor
            or self.quadratic_external
            or self.stribeck_exponent != 2.0
        )


@dataclass(frozen=True)
class PendulumLoad:
    """The paper's rotational pendulum (Sec. IV.B): l = 0.20 m, m = 0.11 kg, k = 0.11 kg/s.

    A point mass at the rod's end: inertia m l^2. The damping k [kg/s] is a viscous drag k * (l * omega) on
    the bob, so the joint torque is k l^2 omega (the controller uses the same convention). mount_angle is
    the servo angle [rad] at which the pendulum hangs straight down; gravity torque m g l sin(theta - mount).
    """

    mass: float = field(default=0.11, metadata={"lo": 0.0, "unit": "kg"})
    length: float = field(default=0.20, metadata={"lo": 0.0, "unit": "m"})
    damping: float = field(default=0.11, metadata={"lo": 0.0, "unit": "kg/s"})
    gravity: float = field(default=9.81, metadata={"lo": 0.0, "unit": "m/s^2"})
    mount_angle: float = field(default=0.0, metadata={"unit": "rad"})
    rod_mass: float = field(default=0.0, metadata={"lo": 0.0, "unit": "kg"})

    @property
    def inertia(self) -> float:
        """(m + rod_mass / 3) l^2: the bob, plus a uniform rod from the axis to it (0 in the paper's rig;
        BAM's bench arms weigh 0.02 kg)."""
        return (self.mass + self.rod_mass / 3.0) * self.length**2

    @property
    def joint_damping(self) -> float:
        """k l^2 [N m s/rad]."""
        return self.damping * self.length**2

    @property
    def gravity_torque_max(self) -> float:
        """(m + rod_mass / 2) g l [N m]."""
        return (self.mass + self.rod_mass / 2.0) * self.gravity * self.length


@dataclass(frozen=True)
class InertiaLoad:
    """A bare inertia on the horn [kg m^2]; 0 leaves only the reflected rotor."""

    inertia: float = field(default=0.0, metadata={"lo": 0.0, "unit": "kg m^2"})


@dataclass(frozen=True)
class PhysicsParams:
    """Everything the emulated plant needs; read from `[emulator.plant]` by hil.config.emulator.

    step: the fixed RK4 step [s], at most 0.1 ms. The thermal node (thermal_resistance winding-to-ambient
    [K/W], thermal_time_constant [s]) is lumped: at the 1.4 A stall (17 W) it passes the 80 deg C limit in
    about 20 s, while a 0.3 A holding current settles near 45 deg C. Rough, for the overheating error.
    """

    motor: MotorParams = field(default_factory=MotorParams)
    friction: FrictionParams = field(default_factory=FrictionParams)
    load: PendulumLoad | InertiaLoad = field(default_factory=PendulumLoad)
    step: float = field(default=1e-4, metadata={"lo": 0.0, "hi": 1e-4, "lo_open": True, "unit": "s"})
    ambient_temperature: float = field(default=25.0, metadata={"lo": -50.0, "hi": 100.0, "unit": "deg C"})
    thermal_resistance: float = field(default=30.0, metadata={"lo": 0.0, "lo_open": True, "unit": "K/W"})
    thermal_time_constant: float = field(default=200.0, metadata={"lo": 0.0, "lo_open": True, "unit": "s"})

    def __post_init__(self) -> None:
        if not 0.0 < self.step <= 1e-4:
            raise ValueError(f"step = {self.step} s: use 0 < step <= 1e-4")
        if self.total_inertia <= 0.0:
            raise ValueError("the joint has no inertia: give motor.rotor_inertia > 0 or a load with inertia")
        stiffness = self.step * self.max_slope / self.total_inertia
        if self.friction.backlash > 0.0:
            jm, jl = self.motor.reflected_inertia, self.load.inertia
            if jm <= 0.0 or jl <= 0.0:
                raise ValueError(
                    "backlash splits the joint into a gear side (motor.rotor_inertia) and a load side (the "
                    "load's inertia): both must be > 0"
                )
            mu = jm * jl / (jm + jl)
            f = self.friction
            gear_side = self.motor.back_emf_damping + f.viscous + f.peak / f.smoothing_velocity
            contact = f.gear_damping / mu + math.sqrt(f.gear_stiffness / mu)
            stiffness = self.step * max(gear_side / jm, contact, self.max_slope / jl)
        if stiffness > _MAX_STEP_STIFFNESS:
            raise ValueError(
                f"step * (largest torque slope) / inertia = {stiffness:.2f} is too stiff for RK4 (max "
                f"{_MAX_STEP_STIFFNESS}): raise friction.smoothing_velocity, lower step or "
                "friction.gear_stiffness, or add inertia"
            )

    @property
    def total_inertia(self) -> float:
        """Joint inertia [kg m^2]: reflected rotor plus load."""
        return self.motor.reflected_inertia + self.load.inertia

    @property
    def max_slope(self) -> float:
        """Upper bound of |d torque / d omega| [N m s/rad] over the model (tanh slope at 0 dominates)."""
        load_damping = self.load.joint_damping if isinstance(self.load, PendulumLoad) else 0.0
        return (
            self.motor.back_emf_damping
            + self.friction.viscous
            + load_damping
            + self.friction.peak / self.friction.smoothing_velocity
        )
