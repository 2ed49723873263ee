"""Per-joint limits: each `[[joint]]`'s angle_window and speed_max over `[limits]`, and for a URDF arm
(`[arm] urdf`) the URDF's own position, velocity and effort limits (the supervisor checks every joint
against its own; hil.runtime.supervisor).

As ros2_control's joint_limits (`joint_limits_urdf.hpp` reads them from the URDF; the parameters may only
restrict them): a config may tighten the URDF's limits, never loosen them. A `[[joint]]` window or speed
beyond the URDF's is an error naming the key; the shared `[limits]` values (defaults for every joint) are
intersected with each joint's URDF limits. An effort limit caps the torque the driver may command (below
the servo's capability at its voltage, hil.wiring.experiment's torque limit).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from hil.config.app import AppConfig, JointConfig, LimitsConfig
from hil.errors import ConfigError


def urdf_joint_limits(cfg: AppConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """(lower, upper, velocity, effort) per joint from the `[arm]` URDF (inf where the URDF gives none, or
    gives 0), or None for a config without a URDF arm."""
    if not cfg.arm:
        return None
    from hil.config.chain import resolve_urdf
    from hil.models.rigid_body import RigidBodyModel

    path = resolve_urdf(str(cfg.arm.get("urdf", "arm2")), cfg.source, "arm.urdf")
    info = RigidBodyModel(path).joints
    if len(info.names) != len(cfg.joint_list()):
        return None  # hil.controllers.arm reports the mismatch, naming both
    vel = np.where(info.velocity_limit > 0, info.velocity_limit, np.inf)
    effort = np.where(info.effort_limit > 0, info.effort_limit, np.inf)
    return info.lower.copy(), info.upper.copy(), vel, effort


def effort_limits(cfg: AppConfig) -> np.ndarray | None:
    """Each joint's URDF effort limit [N m] (inf where none), or None without a URDF arm."""
    limits = urdf_joint_limits(cfg)
    return None if limits is None else limits[3]


def joint_limits(cfg: AppConfig) -> tuple[LimitsConfig, ...]:
    """One LimitsConfig per joint: [limits] with the joint's own angle_window / speed_max where given,
    within the URDF's position and velocity limits for a URDF arm (module docstring)."""
    urdf = urdf_joint_limits(cfg)
    out = []
    for i, j in enumerate(cfg.joint_list()):
        lim = cfg.limits
        if j.angle_window is not None:
            try:
                lim = replace(lim, angle_window=tuple(j.angle_window))
            except ValueError as exc:
                raise ConfigError(
                    cfg.source, f"joint[{i}].angle_window", list(j.angle_window), str(exc)
                ) from None
        if j.speed_max is not None:
            if not j.speed_max > 0:
                raise ConfigError(
                    cfg.source, f"joint[{i}].speed_max", j.speed_max, "give a speed > 0 [rad/s]"
                )
            lim = replace(lim, speed_max=j.speed_max)
        if urdf is not None:
            lim = _within_urdf(cfg, i, j, lim, *(a[i] for a in urdf[:3]))
        out.append(lim)
    return tuple(out)


def _within_urdf(
    cfg: AppConfig, i: int, j: JointConfig, lim: LimitsConfig, lower: float, upper: float, velocity: float
) -> LimitsConfig:
    """`lim` tightened to the URDF's [lower, upper] and velocity; a [[joint]] value beyond them is an
    error (a config may not loosen the URDF's limits)."""
    name = f"URDF joint {i + 1} ({j.name})"
    if j.angle_window is not None and (j.angle_window[0] < lower or j.angle_window[1] > upper):
        raise ConfigError(
            cfg.source, f"joint[{i}].angle_window", list(j.angle_window), f"{name} allows [{lower:.4g}, "
            f"{upper:.4g}] rad: a config may tighten the URDF's limits, not loosen them",
        )  # fmt: skip
    if j.speed_max is not None and j.speed_max > velocity:
        raise ConfigError(
            cfg.source, f"joint[{i}].speed_max", j.speed_max, f"{name} allows {velocity:.4g} rad/s: a "
            "config may tighten the URDF's limits, not loosen them",
        )  # fmt: skip
    lo, hi = max(lim.angle_window[0], lower), min(lim.angle_window[1], upper)
    if not lo < hi:
        raise ConfigError(
            cfg.source, "limits.angle_window", list(cfg.limits.angle_window), f"it leaves nothing of "
            f"{name}'s [{lower:.4g}, {upper:.4g}] rad: widen it or give the joint its own angle_window",
        )  # fmt: skip
    return replace(lim, angle_window=(lo, hi), speed_max=min(lim.speed_max, velocity))
