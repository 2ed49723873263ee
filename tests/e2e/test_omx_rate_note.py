"""A run that does not hold its rate says so (hil.wiring.experiment.rate_note), in virtual time: every
cycle of the shipped OMX run is made to cost 2.5 periods (a sink advances the injected clock), so the
pacer skips two deadlines of every three and the loop holds a third of the configured 1 kHz."""

from __future__ import annotations

import re

from hil.config.app import load_config, with_overrides
from tests.e2e.conftest import ROOT, CycleHook, virtual_experiment

CONFIG = ROOT / "configs" / "omx.toml"


class SlowCycles(CycleHook):
    """Each recorded cycle costs `cost` seconds of the run's clock."""

    def __init__(self, cost: float) -> None:
        super().__init__(0, lambda e: None)
        self.cost = cost

    def append(self, row) -> None:
        if self.experiment is not None:
            self.experiment.clock.advance(self.cost)


def _run(cost: float):
    cfg = with_overrides(load_config(CONFIG), experiment={"realtime": False, "hold_s": 0.5})
    hook = SlowCycles(cost)
    exp = virtual_experiment(cfg, hook=hook)
    return exp.execute()


def test_a_loop_that_holds_a_third_of_its_rate_says_so() -> None:
    result = _run(2.5e-3)
    notes = [n for n in result.summary["notes"] if n.startswith("the loop did not hold 1000 Hz")]
    assert len(notes) == 1, result.summary["notes"]
    held = float(re.search(r"about (\d+) Hz held", notes[0]).group(1))
    assert abs(held - 1000.0 / 3.0) < 15.0, notes[0]  # a cycle every third deadline
    missed = int(re.search(r"(\d+) of", notes[0]).group(1))
    assert missed == result.stats.overruns


def test_a_loop_that_holds_its_rate_has_no_such_note() -> None:
    result = _run(0.0)
    assert result.stats.overruns == 0
    assert not any("did not hold" in n for n in result.summary["notes"])
