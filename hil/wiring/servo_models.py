"""Each joint's servo model (drivers/models) in the run's wiring: its default motor constants, its
actuation, the driver settings, and the torque capability the feasibility check and the clamp use.

- The motor model: the servo model's own constants (the MX-28's are drivers/motor_model.py's defaults),
  overridden key by key by `[motor]`.
- The actuation: `[[joint]] actuation` / `[experiment] actuation`; "auto" is current mode where the model
  senses current (MX-64/106(2.0), XM430, XL330, XC330), else PWM + the motor model (MX-28, XL430).
- The capability (hil.controllers.feasibility.TorqueModel): in PWM mode the motor model itself (the duty,
  as before); in current mode Current Limit and the supply bound (drivers.actuation.CurrentCapability).
"""

from __future__ import annotations

import dataclasses
from typing import Any

from drivers.actuation import for_model
from drivers.models import ServoModel, model_by_name
from drivers.motor_model import MotorModel
from drivers.settings import ServoSettings
from hil.config.app import AppConfig, JointConfig
from hil.config.schema import from_mapping
from hil.models.gear_friction import RICH_KEYS, GearFriction


def joint_servo(joint: JointConfig) -> ServoModel:
    """The joint's servo model (its `servo` key, validated at load)."""
    model = model_by_name(joint.servo or "MX-28")
    assert model is not None  # hil.config.app checked the name
    return model


def run_servo(cfg: AppConfig) -> ServoModel:
    """The servo model of the run's first joint: the controller and feasibility use its constants (a bus
    of mixed models takes each joint's own in the driver)."""
    return joint_servo(cfg.joint_list()[0])


def motor_for(cfg: AppConfig, model: ServoModel) -> MotorModel:
    """`model`'s default motor model with `[motor]`'s keys on top (the richer friction keys,
    hil.models.gear_friction.RICH_KEYS, are the controller's, not the driver's: `gear_friction`)."""
    base = dataclasses.asdict(model.motor_model())
    own = {k: v for k, v in (cfg.motor or {}).items() if k not in RICH_KEYS}
    return from_mapping(MotorModel, {**base, **own}, cfg.source, prefix="motor.")


def gear_friction(cfg: AppConfig, motor: MotorModel) -> GearFriction:
    """The controller's friction budget: `[motor]` friction_coulomb with the richer terms (RICH_KEYS; all
    absent: Coulomb only), validated like the rest of [motor]."""
    rich = {RICH_KEYS[k]: v for k, v in (cfg.motor or {}).items() if k in RICH_KEYS}
    # each field is its [motor] key without "friction_": errors name the key as written
    return from_mapping(
        GearFriction, {"coulomb": motor.friction_coulomb, **rich}, cfg.source, "motor.friction_"
    )


def is_current_mode(cfg: AppConfig, joint: JointConfig | None = None) -> bool:
    """Whether the joint (default: the first) is driven in current mode."""
    joint = joint or cfg.joint_list()[0]
    model = joint_servo(joint)
    mode = joint.actuation or "auto"
    return mode == "current" or (mode == "auto" and model.has_current_mode)


def capability(cfg: AppConfig, motor: MotorModel) -> Any:
    """The first joint's torque capability (module docstring) for `motor`."""
    joint = cfg.joint_list()[0]
    return for_model(joint_servo(joint), joint.actuation or "auto", motor, 1.0).capability()


def servo_settings(cfg: AppConfig, motor: MotorModel) -> list[ServoSettings]:
    """The driver's settings per joint: ID, the model it must be, its actuation, the motor model (`motor`
    where the joint has the run's model, else that joint's model's own constants under `[motor]`)."""
    first = run_servo(cfg)
    out = []
    for j in cfg.joint_list():
        model = joint_servo(j)
        m = motor if model is first else motor_for(cfg, model)
        out.append(ServoSettings(id=j.id, motor=m, model=model.name, actuation=j.actuation or "auto"))
    return out
