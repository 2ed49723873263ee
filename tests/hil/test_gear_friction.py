"""The richer friction model in the controller (hil.models.gear_friction): the feed-forward's push against
the closed-form root written here, and the identify fragment through `run --params` into the loop's
feed-forward, checked on every recorded cycle of a real run against the same closed form."""

from __future__ import annotations

import contextlib
import io
import json
import math
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hil.cli import main
from hil.models.gear_friction import GearFriction

ROOT = Path(__file__).resolve().parents[2]
G = 9.80665
# An identify fragment of a richer model (the keys hil.identify.friction_report writes).
RICH = {
    "friction_coulomb": 0.012,
    "friction_viscous": 0.004,
    "friction_stribeck": 0.02,
    "friction_stribeck_velocity": 1.5,
    "friction_stribeck_exponent": 1.0,
    "friction_load_motor": 0.2,
    "friction_load_external": 0.03,
    "friction_load_motor_stribeck": 0.1,
    "friction_load_external_stribeck": 0.02,
}


def _lifting_push(p: dict[str, float], tau_ct: float, tau_e: float, w: float) -> float:
    """The root of x = tau_ct + tau_fm(x) for sigma = +1 when x > 0 >= tau_e (driving up against the load:
    both |K_e tau_e - K_m x| are K_m x - K_e tau_e), solved by hand: x (1 - K_lm - s K_lms) = tau_ct + K_c +
    s K_cs - (K_le + s K_les) tau_e. Returns x - tau_ct, or NaN where x <= 0 (the case does not apply)."""
    s = math.exp(-(abs(w / p["friction_stribeck_velocity"]) ** p["friction_stribeck_exponent"]))
    num = tau_ct + p["friction_coulomb"] + s * p["friction_stribeck"]
    num -= (p["friction_load_external"] + s * p["friction_load_external_stribeck"]) * tau_e
    x = num / (1.0 - p["friction_load_motor"] - s * p["friction_load_motor_stribeck"])
    return x - tau_ct if x > 0.0 else math.nan


GF = GearFriction(**{k.removeprefix("friction_"): v for k, v in RICH.items() if k != "friction_viscous"})


@given(
    tau_ct=st.floats(-0.3, 2.0), tau_e=st.floats(-1.0, 0.0), w=st.floats(0.0, 6.0),
)  # fmt: skip
def test_the_push_is_the_root_of_the_budget_equation(tau_ct: float, tau_e: float, w: float) -> None:
    expected = _lifting_push(RICH, tau_ct, tau_e, w)
    if math.isnan(expected):
        return
    assert GF.push(1.0, tau_ct, tau_e, w) == pytest.approx(expected, rel=1e-9, abs=1e-12)


@given(tau_ct=st.floats(-2.0, 2.0), tau_e=st.floats(-1.0, 1.0), w=st.floats(-6.0, 6.0))
def test_the_push_balances_the_budget_at_the_motor_torque_it_implies(
    tau_ct: float, tau_e: float, w: float
) -> None:
    """Whatever the signs: x = tau_ct + push satisfies push = sigma tau_fm(x) (the budget written here)."""
    for sigma in (1.0, -1.0):
        push = GF.push(sigma, tau_ct, tau_e, w)
        x = tau_ct + push
        s = math.exp(-abs(w / 1.5))
        budget = 0.012 + s * 0.02 + abs(0.03 * tau_e - 0.2 * x) + s * abs(0.02 * tau_e - 0.1 * x)
        assert push == pytest.approx(sigma * budget, rel=1e-9, abs=1e-12)


def test_without_richer_terms_the_push_is_the_coulomb_level() -> None:
    gf = GearFriction(coulomb=0.03)
    assert not gf.rich
    assert gf.push(1.0, 0.7, -0.4, 0.2) == 0.03 and gf.push(-1.0, 0.7, -0.4, 0.2) == -0.03


def test_a_budget_that_eats_the_whole_drive_is_refused() -> None:
    with pytest.raises(ValueError, match="below 1"):
        GearFriction(load_motor=0.6, load_motor_stribeck=0.5)


def _run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def test_the_fragment_round_trips_through_run_params_into_the_loops_feed_forward(tmp_path: Path) -> None:
    """Every tracking cycle of a real run (emulator, virtual time, no backlash: pinned) commands tau = the
    computed torque (27) + K_v dq_ref + the richer budget's push at the reference speed, the closed form
    above; the Coulomb-viscous feed-forward c + K_v dq_ref is off by more than 5 mN m on most of them."""
    frag = tmp_path / "params.toml"
    rows = "\n".join(f"{k} = {v}" for k, v in RICH.items())
    frag.write_text(f"# identify\n[motor]\n{rows}\n[controller]\nvelocity_truncated = false\n")
    rec = tmp_path / "run.parquet"
    cfg = str(ROOT / "configs" / "pendulum.toml")
    code, out, err = _run(
        ["run", cfg, "--virtual-time", "--json", "--params", str(frag), "--record", str(rec),
         "comparison.laws=[]", "emulator.plant.friction.backlash=0.0", "experiment.realtime=false"]
    )  # fmt: skip
    assert code == 0, err
    assert json.loads(out.splitlines()[-1])["exit_reason"] == "completed"
    t = pq.read_table(rec).to_pydict()
    q, dq, dq_ref, v, tau = (np.array(t[c]) for c in ("theta", "dtheta", "dtheta_ref", "v", "tau"))
    sat = np.array(t["saturated"])
    m, l, k, j_r = 0.11, 0.20, 0.11, 3.24e-3  # configs/pendulum.toml [model] (mount 0: q = theta)
    load = k * l**2 * dq + m * G * l * np.sin(q)
    tau_ct = (m * l**2 + j_r) * v + load
    kv = RICH["friction_viscous"]
    checked, far = 0, 0
    for i in np.flatnonzero((dq_ref > 0.0) & (sat == 0) & np.isfinite(tau)):
        push = _lifting_push(RICH, tau_ct[i] + kv * dq_ref[i], -load[i], dq_ref[i])
        if math.isnan(push) or load[i] <= 0.0:
            continue
        assert tau[i] == pytest.approx(tau_ct[i] + kv * dq_ref[i] + push, abs=1e-9), i
        checked += 1
        far += abs(push - RICH["friction_coulomb"]) > 0.005
    assert checked > 1000 and far > 0.5 * checked
