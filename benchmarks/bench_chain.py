"""The emulated URDF chain (sim_backend.chain.ChainPlant) for the 4-joint OpenMANIPULATOR-X: CPU per
emulated millisecond.

Figures: the plant alone advanced 1 ms at a time with the four duties held (the PWM-mode path), the same
with a per-step duty callback on one joint (a firmware loop asked every 0.1 ms), and, for scale, the
two-link closed form (sim_backend.coupled) and the chain on arm2; the OMX also with the XM430's 0.25 deg
play on every joint (sim_backend.chain_backlash: each joint two bodies, its gear side integrated too).
Both wall time and process CPU time are printed: on a shared machine the CPU time is the one to compare.
Real time at 1 kHz needs the in-process emulator's whole share (physics + firmware + framing) well under
1000 us per emulated ms beside the driver's own cycle. Figures, not asserts. About 20 s.

Run: python benchmarks/bench_chain.py
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable
from pathlib import Path

from sim_backend.chain import ChainParams, ChainPlant
from sim_backend.coupled import CoupledArm, TwoLinkParams
from sim_backend.plant import InertiaLoad, MotorParams, PhysicsParams

ROOT = Path(__file__).resolve().parents[1]
MS = 1000
XM430 = MotorParams(k_t=1.783, k_e=2.491, resistance=5.217, gear_ratio=353.5, rotor_inertia=8.7e-8)


def _omx(per_step: bool, play: float = 0.0) -> ChainPlant:
    p = PhysicsParams(motor=XM430, load=InertiaLoad())
    urdf = str(ROOT / "hil" / "data" / "omx.urdf")
    plant = ChainPlant(ChainParams(urdf, theta0=(0.0, -1.0, 1.0, 0.0), backlash=(play,) * 4), [p] * 4)
    for j in range(4):
        plant.advance_to(0.0, j, 0.05)
    if per_step:
        plant.advance_to(0.0, 0, lambda s: 0.1 - 0.2 * s.theta)
    return plant


def _time(advance: Callable[[float], object]) -> tuple[list[float], float]:
    out = []
    c0 = time.process_time()
    for k in range(1, MS + 1):
        t0 = time.perf_counter_ns()
        advance(k * 1e-3)
        out.append((time.perf_counter_ns() - t0) / 1e3)
    return out, (time.process_time() - c0) / MS * 1e6


def _line(name: str, wall: list[float], cpu: float) -> str:
    s = sorted(wall)
    p99 = s[int(0.99 * (len(s) - 1))]
    return f"{name:40s} wall median {statistics.median(s):7.1f} us  p99 {p99:8.1f} us  cpu {cpu:6.1f} us"


def main() -> None:
    print(f"CPU per emulated ms ({MS} ms each, step 0.1 ms)")
    held = _omx(False)
    print(_line("OMX chain, 4 duties held", *_time(lambda t: held.advance_to(t, 1, 0.05))))
    step = _omx(True)
    fw = lambda s: 0.1 - 0.2 * s.theta  # noqa: E731
    print(_line("OMX chain, a per-step duty on joint 1", *_time(lambda t: step.advance_to(t, 0, fw))))
    play = math.radians(0.25)  # the XM430-W350's datasheet backlash on every joint (the chain default)
    held_bl = _omx(False, play)
    print(_line("OMX chain with play, 4 duties held", *_time(lambda t: held_bl.advance_to(t, 1, 0.05))))
    step_bl = _omx(True, play)
    print(_line("OMX chain with play, a per-step duty", *_time(lambda t: step_bl.advance_to(t, 0, fw))))
    arm = TwoLinkParams()
    oracle = CoupledArm(arm, PhysicsParams(), 0.0, (0.3, -0.2))
    print(_line("arm2 closed form (sim_backend.coupled)", *_time(lambda t: oracle.advance_to(t, 0, 0.2))))
    urdf = ROOT / "hil" / "data" / "arm2.urdf"
    chain2 = ChainPlant(ChainParams(str(urdf), theta0=(0.3, -0.2)), [PhysicsParams()] * 2)
    print(_line("arm2 as a URDF chain", *_time(lambda t: chain2.advance_to(t, 0, 0.2))))


if __name__ == "__main__":
    main()
