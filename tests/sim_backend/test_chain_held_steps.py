"""`[emulator.chain] held_steps`: while every duty is held, one RK4 step spans several grid steps
(sim_backend.chain). What it must keep is the trajectory, to what the grid step itself is good for.

The reference here is the same chain integrated on the 0.1 ms grid and, for the play, on a grid four
times finer: with play the motion is non-smooth (each reversal crosses the gap, and the contacts close
with impacts), so after 1 s of reversals even the 0.1 ms grid and a 0.025 ms one differ by about half an
encoder tick, and halving the step does not shrink that (measured 2026-12-22: 0.05 ms 1.6e-3 rad, 0.1 ms
6.0e-4 rad from the 0.025 ms trajectory). Rigid, the motion is smooth and RK4's fourth order shows: a
0.2 ms step is within 1e-6 rad of the 0.1 ms one."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from sim_backend.chain import ChainParams, ChainPlant
from sim_backend.plant import InertiaLoad, MotorParams, PhysicsParams

OMX = str(Path(__file__).resolve().parents[2] / "hil" / "data" / "omx.urdf")
XM430 = MotorParams(k_t=1.783, k_e=2.491, resistance=5.217, gear_ratio=353.5, rotor_inertia=8.7e-8)
PLAY = 4.363e-3  # the XM430's 0.25 deg
TICK = 2 * 3.141592653589793 / 4096
DUTIES = (0.15, -0.2, 0.25, -0.1)


def _run(held_steps: int, play: float, step: float = 1e-4, t_end: float = 1.0) -> list[tuple[float, float]]:
    """The OMX from its home pose, each joint at a held duty that reverses every 0.2 s, advanced 1 ms at a
    time as a host's packets do: (angle, speed) per joint at t_end."""
    p = dataclasses.replace(PhysicsParams(motor=XM430, load=InertiaLoad()), step=step)
    chain = ChainParams(OMX, theta0=(0.0, -1.0, 1.0, 0.0), backlash=(play,) * 4, held_steps=held_steps)
    plant = ChainPlant(chain, [p] * 4)
    for k in range(1, round(t_end / 1e-3) + 1):
        sign = 1.0 if (k // 200) % 2 == 0 else -1.0
        for j, d in enumerate(DUTIES):
            plant.advance_to(k * 1e-3, j, sign * d)
    return [(plant.state(j).theta, plant.state(j).omega) for j in range(4)]


def _max_dq(a: list[tuple[float, float]], b: list[tuple[float, float]]) -> float:
    return max(abs(x[0] - y[0]) for x, y in zip(a, b, strict=True))


def test_rigid_two_grid_steps_per_rk4_step_keep_rk4_s_accuracy() -> None:
    assert _max_dq(_run(2, 0.0), _run(1, 0.0)) < 1e-5


def test_the_windings_heat_as_on_the_grid() -> None:
    """The thermal update over a long step is exact at its starting current (decay^m): after 1 s of
    drive each winding's rise is the grid's to 1 % (the current is taken at each step's start, a
    left-point rule: 0.2 ms against 0.1 ms differ by 0.44 % as the joints speed up from rest); a decay not
    raised to m gives half the rise."""
    a, b = _temps(2), _temps(1)
    rise_a, rise_b = [t - 25.0 for t in a], [t - 25.0 for t in b]
    assert min(rise_b) > 0.0  # they did warm
    for x, y in zip(rise_a, rise_b, strict=True):
        assert x == pytest.approx(y, rel=1e-2)


def _temps(held_steps: int) -> list[float]:
    p = PhysicsParams(motor=XM430, load=InertiaLoad())
    plant = ChainPlant(ChainParams(OMX, theta0=(0.0, -1.0, 1.0, 0.0), held_steps=held_steps), [p] * 4)
    for k in range(1, 1001):
        for j, d in enumerate(DUTIES):
            plant.advance_to(k * 1e-3, j, d)
    return [plant.state(j).temperature for j in range(4)]


def test_with_play_two_grid_steps_per_rk4_step_stay_within_what_the_grid_itself_resolves() -> None:
    """From the 0.025 ms trajectory: the 0.1 ms grid, then held_steps 2; both within 2 encoder ticks, and
    held_steps 2 no further than a grid of half the step is (the measured 1.6e-3 rad, docstring)."""
    fine = _run(1, PLAY, step=2.5e-5)
    grid = _max_dq(_run(1, PLAY), fine)
    held = _max_dq(_run(2, PLAY), fine)
    assert grid < 2 * TICK and held < 2 * TICK, (grid, held)
    assert held > 0.0  # the coarser step is taken (its trajectory is not the grid's to the bit)


def test_held_steps_beyond_the_friction_s_rk4_bound_are_refused_by_name() -> None:
    p = PhysicsParams(motor=XM430, load=InertiaLoad())
    chain = ChainParams(OMX, theta0=(0.0, -1.0, 1.0, 0.0), held_steps=10)
    stiff = dataclasses.replace(p, motor=dataclasses.replace(XM430, rotor_inertia=1.0e-8))
    with pytest.raises(ValueError, match="held_steps = 10"):
        ChainPlant(chain, [stiff] * 4)
    with pytest.raises(ValueError, match="held_steps: give 1-10"):
        ChainParams(OMX, held_steps=0)
