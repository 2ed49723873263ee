"""The identify report: warnings for poorly determined values, and the fragment `run --params` reads."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from hil.config.app import load_config
from hil.errors import UserError
from hil.identify.report import Estimate, params_overrides, warnings

ROOT = Path(__file__).resolve().parents[2]


def _result(s2: float = 1.0, runs: int = 3) -> SimpleNamespace:
    return SimpleNamespace(model_fit=SimpleNamespace(s2=s2), velocity=SimpleNamespace(runs=runs))


def test_a_wide_interval_or_an_unphysical_value_is_warned_about_but_fixed_values_are_not() -> None:
    ests = [
        Estimate("model.mass", 0.15, 0.001, "kg", "fit"),  # 0.7 %: fine
        Estimate("model.rotor_inertia", 0.004, 0.0006, "kg m^2", "fit"),  # 15 %: poorly determined
        Estimate("model.damping", -0.01, 0.0001, "kg/s", "fit"),  # negative: not physical
        Estimate("model.length", 0.2, 0.0, "m", "fixed: config"),
    ]
    out = warnings(ests, _result())
    assert len(out) == 2
    assert "model.rotor_inertia is poorly determined: +-15 %" in out[0]
    assert "model.damping" in out[1] and "not physical" in out[1]
    assert any("residual variance" in w for w in warnings(ests[:1], _result(s2=40.0)))
    assert any("velocity check" in w for w in warnings(ests[:1], _result(runs=0)))


def test_a_richer_friction_term_s_wide_interval_is_no_warning_but_the_coulomb_level_s_is() -> None:
    """The Stribeck and load terms trade against each other over a bench pendulum's readings: a wide
    interval on one of them is the model's nature, not a rig to re-run (their note says so, see
    hil.identify.report.estimates); the Coulomb level, which the simpler model has too, still warns."""
    ests = [
        Estimate("motor.friction_stribeck", 0.013, 0.003, "N m", "fit (Stribeck + load model)"),  # 22 %
        Estimate("motor.friction_load_motor_stribeck", 0.01, 0.2, "1", "fit (Stribeck + load model)"),
        Estimate("motor.friction_coulomb", 0.04, 0.008, "N m", "fit"),  # 20 %
    ]
    out = warnings(ests, _result())
    assert out == ["motor.friction_coulomb is poorly determined: +-20 % (95 %); repeat with a larger "
                   "--max-duty or longer swings"]  # fmt: skip


def test_the_fragment_becomes_overrides_that_the_config_validates(tmp_path: Path) -> None:
    frag = tmp_path / "p.toml"
    frag.write_text(
        "# header\n[motor]\nk_e = 2.4  # comment\nR = 9.0\n[model]\nmass = 0.154\nlength = 0.2\n"
        "rotor_inertia = 0.0042\n[controller]\nvelocity_truncated = false\n"
    )
    cfg = load_config(ROOT / "configs" / "pendulum.toml", params_overrides(frag))
    assert cfg.motor["k_e"] == 2.4 and cfg.motor["R"] == 9.0
    assert cfg.model.mass == 0.154 and cfg.model.rotor_inertia == 0.0042
    assert cfg.controller.velocity_truncated is False


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("[limits]\nspeed_max = 99.0\n", "[limits]"),
        ("[model]\nmass = 'heavy'\n", "model.mass"),
        ("[model\n", "TOML"),
    ],
)
def test_a_fragment_with_anything_else_is_one_clear_error(tmp_path: Path, text: str, says: str) -> None:
    frag = tmp_path / "p.toml"
    frag.write_text(text)
    with pytest.raises(UserError, match="--params") as err:
        params_overrides(frag)
    assert says in str(err.value)


def _fit_result(b: float) -> tuple[object, SimpleNamespace]:
    from hil.models.pendulum import PendulumParams

    cfg = load_config(ROOT / "configs" / "pendulum.toml")
    params = {"k_e": 2.1, "a": 1.79 / 8.6, "coulomb": 0.02, "mgl": 0.08 * 9.80665 * 0.2, "b": b,
              "J": 0.08 * 0.04 + 3.2e-3, "mount": 0.0}  # fmt: skip
    fit = SimpleNamespace(params=params, free=list(params), cov=np.diag([1e-10] * len(params)), s2=1.0)
    return cfg, SimpleNamespace(
        model_fit=fit, model=PendulumParams(), velocity=SimpleNamespace(runs=3), joint=None
    )


def test_a_joint_viscous_term_below_the_gear_share_is_written_whole_with_no_negative_drag() -> None:
    from hil.identify.report import estimates

    cfg, result = _fit_result(b=0.004)  # the config's friction_viscous is 0.005
    got = {e.key: e for e in estimates(cfg, result, "motor")}  # type: ignore[arg-type]
    assert got["model.damping"].value == 0.0 and got["model.damping"].constrained
    assert got["motor.friction_viscous"].value == pytest.approx(0.004)
    assert got["motor.friction_viscous"].half_width > 0  # a fitted value, with its interval
    assert not any("damping" in w for w in warnings(list(got.values()), result))  # type: ignore[arg-type]
    cfg2, result2 = _fit_result(b=0.009)  # above it: the drag takes the rest, k = (b - b_f) / l^2
    got2 = {e.key: e for e in estimates(cfg2, result2, "motor")}  # type: ignore[arg-type]
    assert got2["model.damping"].value == pytest.approx((0.009 - 0.005) / 0.2**2)
    assert got2["motor.friction_viscous"].fixed


def test_torque_derived_values_say_they_scale_with_the_assumed_torque_constant() -> None:
    from hil.identify.report import estimates

    cfg, result = _fit_result(b=0.009)
    got = {e.key: e for e in estimates(cfg, result, "motor")}  # type: ignore[arg-type]
    for key in ("model.mass", "model.rotor_inertia", "model.damping", "motor.friction_coulomb"):
        assert "unobservable without --anchor mass" in got[key].source, key
    assert "unobservable" not in got["motor.k_e"].source  # a voltage-side value: not scaled
    anchored = {e.key: e for e in estimates(cfg, result, "mass")}  # type: ignore[arg-type]
    assert "unobservable" not in anchored["model.rotor_inertia"].source
