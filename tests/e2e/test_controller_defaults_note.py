"""A run config without [controller] gets the law's code defaults, the paper's Fig. 3 gains (k1 = 5,
k2 = 3, no hold band), which are not designed for the servo: the run says so in its notes (issue 24), and
a config with its own [controller] gets no such note."""

from __future__ import annotations

import contextlib
import io
import json
import re
from pathlib import Path

import pytest

from hil.cli import main

ROOT = Path(__file__).resolve().parents[2]


def _notes(config: Path) -> tuple[dict, list[str]]:
    out, err = io.StringIO(), io.StringIO()
    argv = [
        "run",
        str(config),
        "--virtual-time",
        "--json",
        "experiment.realtime=false",
        "experiment.hold_s=0.5",
    ]
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        main(argv)
    summary = json.loads(out.getvalue().splitlines()[-1])
    return summary, [n for n in summary["notes"] if "[controller]" in n]


@pytest.mark.parametrize("has_controller", [False, True])
def test_a_config_without_controller_is_told_its_gains_are_the_papers(
    tmp_path: Path, has_controller: bool
) -> None:
    text = (ROOT / "configs" / "pendulum.toml").read_text()
    if not has_controller:
        text = re.sub(r"\n\[controller\].*?(?=\n\[tbg\])", "\n", text, flags=re.S)
        assert "[controller]" not in text
    cfg = tmp_path / "p.toml"
    cfg.write_text(text)
    summary, notes = _notes(cfg)
    if has_controller:
        assert notes == [] and summary["exit_reason"] == "completed", summary
    else:
        assert len(notes) == 1 and "k1 = 5, k2 = 3" in notes[0] and "tbg-hil gains" in notes[0], summary[
            "notes"
        ]
