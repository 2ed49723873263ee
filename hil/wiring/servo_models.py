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
from collections.abc import Sequence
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


def one_joint(cfg: AppConfig, joint: JointConfig | None) -> JointConfig:
    """`joint`, or without one the run's joint when every joint has the same servo model and actuation
    (what a caller asking for "the" motor may assume); a bus of mixed models must name the joint."""
    if joint is not None:
        return joint
    joints = cfg.joint_list()
    kinds = {(joint_servo(j).name, j.actuation or "auto") for j in joints}
    if len(kinds) > 1:
        raise ValueError(f"{cfg.source}: the joints' servo models or actuations differ: name the joint")
    return joints[0]


def joint_motor(cfg: AppConfig, joint: JointConfig) -> MotorModel:
    """The joint's motor model: its own servo model's constants under `[motor]`."""
    return motor_for(cfg, joint_servo(joint))


def is_current_mode(cfg: AppConfig, joint: JointConfig) -> bool:
    """Whether the joint is driven in current mode."""
    model = joint_servo(joint)
    mode = joint.actuation or "auto"
    return mode == "current" or (mode == "auto" and model.has_current_mode)


def capability(joint: JointConfig, motor: MotorModel) -> Any:
    """The joint's torque capability (module docstring) for `motor` (that joint's motor model)."""
    return for_model(joint_servo(joint), joint.actuation or "auto", motor, 1.0).capability()


def servo_settings(cfg: AppConfig, motors: Sequence[MotorModel]) -> list[ServoSettings]:
    """The driver's settings per joint: ID, the model it must be, its actuation and its motor model
    (`motors`, one per joint: each joint's own servo model's, hil.wiring.experiment.driver_motor_models)."""
    joints = cfg.joint_list()
    if len(motors) != len(joints):
        raise ValueError(f"{len(joints)} joints but {len(motors)} motor models")
    return [
        ServoSettings(id=j.id, motor=m, model=joint_servo(j).name, actuation=j.actuation or "auto")
        for j, m in zip(joints, motors, strict=True)
    ]
