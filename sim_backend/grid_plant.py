"""The time-grid protocol shared by the coupled plants (sim_backend.coupled's two links, sim_backend.chain's
URDF chain): several joints, each behind its own servo ID, integrated together on one grid of `step`.

Each plant supplies its dynamics (`_run`: n steps with the duties held, `_split_decay`: the thermal factor of
a partial step, `_joint_state`: one joint's PhysicsState from the plant state) and `joint_params(k)`; this
class keeps the bookkeeping, as ServoPhysics.advance_to does for one joint: a duty acts from the last time
advanced to, splitting that grid step when a joint's duty is not the one already held over it.
"""

from __future__ import annotations

import math
from typing import Any

from sim_backend.physics import DutySource, PhysicsParams, PhysicsState, clip_duty

_GRID_SNAP = 1e-9  # a target within this fraction of a step of a grid point is that grid point


class GridPlant:
    """N joints on one integration grid (module docstring); `joint(k)` is servo k's physics."""

    n: int
    joints: tuple[PlantJoint, ...]

    def _init_grid(self, n: int, step: float, decay: float) -> None:
        self.n, self._h, self._decay = n, step, decay
        self._servos: list[Any] = [None] * n
        self._given: list[DutySource] = [None] * n  # the last duty each joint's servo passed
        self._duty: list[float | None] = [None] * n  # duties held over the current grid step
        self._duty_known = False
        self._duty_prev: list[float | None] = [None] * n
        self.joints = tuple(PlantJoint(self, k) for k in range(n))

    # -- what each plant supplies -----------------------------------------------------------------------
    def joint_params(self, k: int) -> PhysicsParams:
        raise NotImplementedError

    def _run(self, x: Any, n: int, h: float, decay: Any, d: list[float | None]) -> Any:
        raise NotImplementedError

    def _split_decay(self, dt: float) -> Any:
        raise NotImplementedError

    def _joint_state(self, j: int, t: float, x: Any, d: list[float | None]) -> PhysicsState:
        raise NotImplementedError

    # -- the grid protocol ------------------------------------------------------------------------------
    def joint(self, k: int) -> PlantJoint:
        return self.joints[k]

    def bind(self, k: int, servo: Any) -> None:
        """Joint k's duty comes from `servo`'s firmware whenever the plant advances."""
        self._servos[k] = servo

    @property
    def t(self) -> float:
        return self._t_last

    def advance_to(self, t: float, k: int, duty: DutySource) -> None:
        """Every joint to t; joint k (whose servo asked) drives `duty`, the others their servos' firmware."""
        self._given[k] = duty
        if t <= self._t_last:
            return
        sources = [self._source(j, t) for j in range(self.n)]
        sources[k] = duty
        if self._t_last > self._t_c and not self._same_sources(sources):
            self._x, self._t_c = self._x_last, self._t_last
            self._duty_prev, self._duty_known = list(self._d_last), False
        h = self._h
        n_target = math.floor((t - self._t_anchor) / h + _GRID_SNAP)
        per_step = any(callable(s) for s in sources)
        while self._k < n_target:
            d = self._step_duty(sources)
            grid = self._t_anchor + self._k * h
            if self._t_c > grid:  # the rest of a split step
                dt = grid + h - self._t_c
                self._x = self._run(self._x, 1, dt, self._split_decay(dt), d)
                m = 1
            else:
                m = 1 if per_step else n_target - self._k
                self._x = self._run(self._x, m, h, self._decay, d)
            self._k += m
            self._t_c = self._t_anchor + self._k * h
            self._duty_prev = list(d)
            self._duty_known = False
        dt = t - self._t_c
        if dt > _GRID_SNAP * h:
            d = self._step_duty(sources)
            x = self._run(self._x, 1, dt, self._split_decay(dt), d)
        else:
            x = self._x
            d = self._duty if self._duty_known else self._duty_prev
        self._t_last, self._x_last, self._d_last = t, x, list(d)

    def _same_sources(self, sources: list[DutySource]) -> bool:
        """Whether every joint's duty is the one already held over the current grid step."""
        if not self._duty_known:
            return True
        for src, held, d in zip(sources, self._step_sources, self._duty, strict=True):
            if callable(src) or callable(held):
                if src != held:
                    return False
            elif clip_duty(src) != d:
                return False
        return True

    def _source(self, j: int, t: float) -> DutySource:
        servo = self._servos[j]
        # the servo's firmware over (its last update, t]: its held duty or per-step loop, the choice its own
        # update makes, as if its own packet had triggered the step
        return servo.duty_source(t) if servo is not None else self._given[j]

    def _step_duty(self, sources: list[DutySource]) -> list[float | None]:
        if self._duty_known:
            return self._duty
        out = [
            clip_duty(
                src(self._joint_state(j, self._t_c, self._x, self._duty_prev)) if callable(src) else src
            )
            for j, src in enumerate(sources)
        ]
        self._duty, self._duty_known, self._step_sources = out, True, list(sources)
        return out

    def _anchor(self, t: float, x: Any) -> None:
        self._t_anchor, self._k, self._x = t, 0, x
        self._t_c = t  # the time of the committed state _x: grid point k, or a split inside step k
        self._step_sources: list[DutySource] = [None] * self.n
        self._t_last, self._x_last = t, x
        self._d_last = list(self._duty_prev)
        self._duty_known = False

    def state(self, j: int) -> PhysicsState:
        return self._joint_state(j, self._t_last, self._x_last, self._d_last)


class PlantJoint:
    """Joint k of a GridPlant behind the ServoPhysics API that EmulatedServo and EmulatedBus use."""

    def __init__(self, plant: GridPlant, k: int) -> None:
        self.plant, self.k = plant, k

    @property
    def params(self) -> PhysicsParams:
        return self.plant.joint_params(self.k)

    @property
    def state(self) -> PhysicsState:
        return self.plant.state(self.k)

    @property
    def gear_angle(self) -> float:
        return self.plant.state(self.k).theta  # a rigid gear train

    def advance_to(self, t: float, duty: DutySource) -> PhysicsState:
        self.plant.advance_to(t, self.k, duty)
        return self.plant.state(self.k)

    def set_state(self, theta: float, omega: float) -> None:
        self.plant.set_state(self.k, theta, omega)  # type: ignore[attr-defined]

    def set_supply_voltage(self, v: float) -> None:
        self.plant.set_supply_voltage(self.k, v)  # type: ignore[attr-defined]
