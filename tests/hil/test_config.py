"""The run configuration: the shipped files load, and every mistake names file, key, value and fix."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest

from hil.config.app import load_config, loads_config
from hil.errors import ConfigError, UserError

ROOT = Path(__file__).resolve().parents[2]


def test_the_packaged_default_is_the_papers_experiment() -> None:
    cfg = load_config(None)
    assert cfg.experiment.backend == "emulator"
    assert cfg.experiment.tau_s == 3.0 and math.isclose(cfg.experiment.theta_d, math.pi)
    assert cfg.law_params["linear"].K_f == (11.0, 1.1) and cfg.tbg.kind == "optimal"
    assert cfg.tbg.degree == 8
    assert (cfg.model.mass, cfg.model.length, cfg.model.damping) == (0.11, 0.20, 0.11)


def test_the_packaged_default_is_a_copy_of_configs_pendulum_toml() -> None:
    shipped = (ROOT / "hil" / "data" / "pendulum.toml").read_text()
    assert shipped == (ROOT / "configs" / "pendulum.toml").read_text()


@pytest.mark.parametrize("name", ["pendulum.toml", "paper_fig4.toml", "arm2.toml"])  # the `run` configs
def test_shipped_configs_load_with_the_values_written_in_them(name: str) -> None:
    """Every shipped `run` config loads (the others are simulate/compare files, tested there), and what
    it says is what the run gets (read back with tomllib, not through hil.config.app): the experiment, the
    law, the TBG and the controller's model."""
    path = ROOT / "configs" / name
    raw = tomllib.loads(path.read_text())
    cfg = load_config(path)
    for key, value in raw.get("experiment", {}).items():
        assert getattr(cfg.experiment, key) == value, f"{name}: experiment.{key}"
    for key, value in raw.get("tbg", {}).items():
        got = getattr(cfg.tbg, key)
        assert (list(got) if isinstance(got, tuple) else got) == value, f"{name}: tbg.{key}"
    for key, value in raw.get("model", {}).items():
        assert getattr(cfg.model, key) == value, f"{name}: model.{key}"
    if "law" in raw.get("controller", {}):
        assert cfg.controller.law == raw["controller"]["law"]


def test_the_paper_fig4_config_is_the_papers_fig4_experiment() -> None:
    """Sec. IV.B, Fig. 4(b): the linear law of Theorem 3.2 with K_f = [11, 1.1], the optimal TBG of
    Prop. 3.5 with s = 8, tau_s = 3 s to theta_d = pi, four starts."""
    cfg = load_config(ROOT / "configs" / "paper_fig4.toml")
    assert cfg.controller.law == "linear" and cfg.law_params["linear"].K_f == (11.0, 1.1)
    assert cfg.tbg.kind == "optimal" and cfg.tbg.degree == 8
    assert cfg.experiment.tau_s == 3.0 and cfg.experiment.theta_d == math.pi
    assert len(cfg.sequence.starts) == 4


@pytest.mark.parametrize(
    ("text", "key", "fix_part"),
    [
        ("[experiment]\ntau = 3.0\n", "experiment.tau", "unknown key"),
        ("[experiment]\ntau_s = 'three'\n", "experiment.tau_s", "number"),
        ("[experiment]\ntau_s = -1.0\n", "experiment.tau_s", "0.05"),
        ("[controller]\nK_f = [11.0, -1.1]\n", "controller.K_f", "Hurwitz"),
        ("[controller]\nlaw = 'pid'\n", "controller.law", "linear"),
        ("[controller]\nK_f = [11.0]\n", "controller.K_f", "order n = 2"),
        ("[model]\nmass = 0.0\n", "model.mass", "kg"),
        ("[limits]\nangle_window = [3.0, 1.0]\n", "limits", "low < high"),
        ("[experiment]\nbackend = 'hardware'\n", "experiment.port", "/dev/tty"),
        ("[plant]\nmass = 1.0\n", "plant", "known sections"),
    ],
)
def test_mistakes_name_the_file_key_value_and_fix(text: str, key: str, fix_part: str) -> None:
    with pytest.raises(ConfigError) as info:
        loads_config(text, "my.toml")
    err = info.value
    assert err.where == "my.toml"
    assert err.key == key
    assert fix_part in err.fix
    assert str(err).startswith("my.toml: ")


def test_missing_file_and_bad_syntax_are_user_errors(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="no such config file"):
        load_config(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[experiment\n")
    with pytest.raises(UserError, match=r"bad\.toml: not valid TOML"):
        load_config(bad)
