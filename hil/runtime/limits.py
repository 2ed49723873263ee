"""Per-joint limits: each `[[joint]]`'s angle_window and speed_max over `[limits]` (the supervisor checks
every joint against its own; hil.runtime.supervisor)."""

from __future__ import annotations

from dataclasses import replace

from hil.config.app import AppConfig, LimitsConfig
from hil.errors import ConfigError


def joint_limits(cfg: AppConfig) -> tuple[LimitsConfig, ...]:
    """One LimitsConfig per joint: [limits] with the joint's own angle_window / speed_max where given."""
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
        out.append(lim)
    return tuple(out)
