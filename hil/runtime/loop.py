"""The loop (after ros2_control's controller manager): pacing, then read -> update -> supervise -> write
-> record, until the supervisor says stop. Phase costs are measured with perf_counter, whatever the clock.
"""

from __future__ import annotations

import time

from drivers.errors import DriverError
from drivers.state import JointGroup
from hil.clock import Clock
from hil.controllers.base import Controller
from hil.runtime.outcome import ExitReason, StopRun, classify
from hil.runtime.pacing import Pacer, TimingLog
from hil.runtime.record import CycleLog
from hil.runtime.supervisor import Supervisor
from hil.telemetry.schema import Phase


def run_loop(
    group: JointGroup,
    controller: Controller,
    supervisor: Supervisor,
    pacer: Pacer,
    clock: Clock,
    log: CycleLog,
    timing: TimingLog,
) -> tuple[ExitReason, str]:
    """Cycle until the supervisor ends the run; returns its (reason, detail). Faults raise StopRun."""
    perf = time.perf_counter
    written = getattr(controller, "written", None)  # optional: e.g. anti-windup while saturated
    while True:
        pacer.wait()
        t = clock.now()
        p0 = perf()
        try:
            states = supervisor.admit(group)
        except StopRun:  # the cycle that ends the run is in the figures too: a stall before it shows
            timing.record(t, perf() - p0, 0.0, 0.0, 0.0)
            raise
        p1 = perf()
        if states is None:  # a missed read: no command this cycle (the servo holds the last one)
            log.append(t, controller_phase(controller), {}, (p1 - p0, 0.0, 0.0))
            timing.record(t, p1 - p0, 0.0, 0.0, log.last_t_log)
            continue
        try:
            cmd = controller.update(t, states)
        except Exception as exc:
            timing.record(t, p1 - p0, perf() - p1, 0.0, 0.0)
            raise StopRun(ExitReason.CONTROL_ERROR, f"{type(exc).__name__} in the controller: {exc}") from exc
        verdict = supervisor.check(t, cmd)
        p2 = perf()
        values = {"theta": cmd.q, "dtheta": cmd.dq, "voltage": states.voltage}
        if states.current is not None:  # Present Current [A], NaN without current sensing
            values["current"] = states.current
        if verdict.stop is not None:
            timing.record(t, p1 - p0, p2 - p1, 0.0, 0.0)
            if not cmd.done:
                log.append(t, cmd.phase, values, (p1 - p0, p2 - p1, 0.0))
            if verdict.stop[0] is ExitReason.LIMIT:  # the cause may be torque switched off by another client
                supervisor.confirm_armed(group, verdict.stop[1])
            return verdict.stop
        try:
            sent = group.write(verdict.tau)
        except DriverError as exc:
            timing.record(t, p1 - p0, p2 - p1, perf() - p2, 0.0)
            raise StopRun(*classify(exc, armed=True)) from exc
        p3 = perf()
        supervisor.written(sent.saturated)
        if written is not None:
            written(sent.saturated | verdict.clamped, verdict.tau)
        values.update(cmd.telemetry)
        values.update(sent.telemetry)  # the actuation's own columns (duty and Goal PWM counts in PWM mode)
        values.update(tau=verdict.tau, saturated=verdict.clamped | sent.saturated)
        if not log.append(t, cmd.phase, values, (p1 - p0, p2 - p1, p3 - p2)):
            raise StopRun(ExitReason.LIMIT, "recording full (max run time exceeded)")
        timing.record(t, p1 - p0, p2 - p1, p3 - p2, log.last_t_log)


def controller_phase(controller: Controller) -> int:
    """The phase to record for a cycle without a command: the current segment's, ARM before the first."""
    schedule = getattr(controller, "schedule", None)
    if schedule is None or schedule.index < 0:
        return Phase.ARM
    return Phase.MOVE
