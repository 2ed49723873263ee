"""The per-cycle record shared by the loop and every telemetry sink.

One row per control cycle, float64 throughout, SI units (s, rad, rad/s, rad/s^2, N m, V, A). The loop
fills a preallocated row (index it with `COLUMN_INDEX`) and hands it to `Sink.append`; a sink copies
it and returns, so the loop may reuse the row at once.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import IntEnum
from typing import Protocol, runtime_checkable

import numpy as np

CYCLE_COLUMNS: tuple[str, ...] = (
    "t",
    "theta",
    "dtheta",
    "theta_ref",
    "dtheta_ref",
    "e1",
    "e2",
    "v",
    "tau",
    "duty",
    "goal_pwm",
    "saturated",
    "voltage",
    "current",
    "period",
    "t_read",
    "t_compute",
    "t_write",
    "t_log",
    "state",
)

COLUMN_INDEX: Mapping[str, int] = {name: i for i, name in enumerate(CYCLE_COLUMNS)}

# The columns that exist once per joint; the rest (t, period, the phase timings, state) once per cycle.
PER_JOINT_COLUMNS: tuple[str, ...] = (
    "theta", "dtheta", "theta_ref", "dtheta_ref", "e1", "e2", "v", "tau", "duty", "goal_pwm", "saturated",
    "voltage", "current",
)  # fmt: skip


def joint_column(quantity: str, joint: str, m: int) -> str:
    """The column of one joint's quantity: the bare name for a single joint (the v1 layout, unchanged),
    `quantity.joint` (e.g. `theta.shoulder`) when there are several."""
    return quantity if m == 1 else f"{quantity}.{joint}"


def cycle_columns(joint_names: tuple[str, ...] | list[str]) -> tuple[str, ...]:
    """The row layout for these joints: `t`, each per-joint quantity for every joint, then the rest of
    CYCLE_COLUMNS. One joint gives exactly CYCLE_COLUMNS."""
    m = len(joint_names)
    if m == 1:
        return CYCLE_COLUMNS
    per = tuple(joint_column(q, name, m) for q in PER_JOINT_COLUMNS for name in joint_names)
    rest = tuple(c for c in CYCLE_COLUMNS if c != "t" and c not in PER_JOINT_COLUMNS)
    return ("t", *per, *rest)


def column_unit(name: str) -> str:
    """The unit of a column, per-joint names included."""
    return COLUMN_UNITS.get(name, COLUMN_UNITS.get(name.split(".", 1)[0], ""))


# Units and meaning, for the Parquet schema's field metadata and for the viewer's series names.
COLUMN_UNITS: Mapping[str, str] = {
    "t": "s",
    "theta": "rad",  # pendulum angle, 0 hanging down, pi upright
    "dtheta": "rad/s",
    "theta_ref": "rad",  # TBG reference H(t) e_i shifted by theta_d
    "dtheta_ref": "rad/s",
    "e1": "rad",  # e = [theta - theta_d, dtheta], the error the TBG law acts on
    "e2": "rad/s",
    "v": "rad/s^2",  # virtual control of Thm 3.2 / 3.3 (the chain's input)
    "tau": "N m",  # computed torque, after the clamp
    "duty": "1",  # PWM duty in [-1, 1]
    "goal_pwm": "count",  # Goal PWM register value sent (e-manual: Goal PWM, +-885)
    "saturated": "bool",  # 1 when the torque clamp was active this cycle
    "voltage": "V",
    # Present Current (126), measured in the cycle's read (any mode); NaN where the servo has no current
    # sensing (MX-28, XL430: 126 is Present Load there) and on cycles without a read
    "current": "A",
    "period": "s",  # time since the previous cycle started
    "t_read": "s",
    "t_compute": "s",
    "t_write": "s",
    "t_log": "s",
    "state": "Phase",
}


class Phase(IntEnum):
    """Lifecycle phase of a run (DESIGN.md, "The run, as a state machine"); stored as `state`.

    Codes are stable: new phases are appended, never inserted, so old recordings keep their meaning.
    """

    CONNECT = 0
    CONFIGURE = 1
    FIRST_READ = 2
    ARM = 3
    MOVE = 4
    HOLD = 5
    SAFE_STOP = 6
    REACH = 7  # reaching the start pose of one run in a multi-run experiment (paper Fig. 4)


EVENT_LEVELS: tuple[str, ...] = ("debug", "info", "warn", "error", "critical")


@dataclass(frozen=True)
class Event:
    """A lifecycle event or fault: `t` on the same time axis as the cycles' `t` column (s)."""

    t: float
    text: str
    level: str = "info"


@runtime_checkable
class Sink(Protocol):
    """Where the loop's cycles and lifecycle events go.

    `append` is on the 1 kHz hot path: it copies the row into a preallocated buffer and returns; it
    never blocks on I/O and never allocates arrays. `event` is for rare lifecycle events and faults.
    `close` flushes everything and stops threads; it is idempotent and never raises.
    """

    def append(self, row: np.ndarray) -> None: ...

    def event(self, t: float, text: str, level: str = "info") -> None: ...

    def close(self) -> None: ...


def check_level(level: str) -> str:
    """Normalize an event level; unknown levels are a programming error, not a user one."""
    low = level.lower()
    if low == "warning":
        low = "warn"
    if low not in EVENT_LEVELS:
        raise ValueError(f"event level {level!r}: use one of {', '.join(EVENT_LEVELS)}")
    return low
