"""Real time, in process: SIGTERM ends an OMX run promptly with the safe stop even when the in-process
emulator cannot keep up with the clock (issue 27's safety finding).

The plant is made deliberately slow (RK4 step 10 us instead of 100 us: ten times the integration, several
ms of CPU per emulated ms on any machine), so the emulator is behind from the first cycle. Before the
catch-up was bounded (sim_backend.catchup), every transaction waited on the growing backlog: SIGTERM sent
1.5 s after arming reached torque off 89 s later at load 10. Checked here: exit code 143, every emulated
servo's Torque Enable 0 (the emulator's own register, not the driver's word), the stop confirmed, within
`BOUND_S` of the signal, and the run says that the emulator fell behind.
"""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from hil.config.app import load_config, with_overrides
from hil.runtime.outcome import ExitReason
from hil.wiring.experiment import RunOptions, build_experiment
from tests.e2e.conftest import ROOT

pytestmark = pytest.mark.realtime

CONFIG = ROOT / "configs" / "omx.toml"
IDS = (11, 12, 13, 14)
BOUND_S = 5.0  # [s] SIGTERM -> the run returned (a prompt stop is tens of ms; the machine may be loaded)


def test_sigterm_ends_a_run_whose_emulator_is_behind_promptly_with_torque_off() -> None:
    cfg = load_config(CONFIG)
    cfg = with_overrides(cfg, experiment={"realtime": False}, emulator={"plant": {"step": 1e-5}})
    exp = build_experiment(cfg, RunOptions())
    bus = exp.emulator
    sent: dict[str, float] = {}
    receive = bus.receive

    def receive_and_watch(data: bytes, baud: int, t: float | None = None) -> None:
        receive(data, baud, t)
        if not sent and all(s.mem_get("Torque Enable") for s in bus.servos):  # no physics
            sent["armed"] = time.monotonic()  # the run's SignalGuard is installed by now

            def term() -> None:
                sent["sigterm"] = time.monotonic()
                os.kill(os.getpid(), signal.SIGTERM)

            threading.Timer(0.5, term).start()

    bus.receive = receive_and_watch
    result = exp.execute()
    returned = time.monotonic()
    assert "sigterm" in sent, (result.reason, result.detail)  # the run was still going at the signal
    assert result.reason is ExitReason.TERMINATED and result.exit_code == 143, result.detail
    assert returned - sent["sigterm"] < BOUND_S, returned - sent["sigterm"]
    assert [bus.servo(i).mem_get("Torque Enable") for i in IDS] == [0, 0, 0, 0]
    assert result.summary["safe_stop"]["confirmed"] is True
    assert bus.clock.cut_short > 0  # it really was behind
    assert any("fell" in n and "behind real time" in n for n in result.summary["notes"])
