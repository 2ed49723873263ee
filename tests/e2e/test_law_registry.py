"""A law registered from outside `hil/` (here, from this test) runs through `tbg-hil run --virtual-time`,
`tbg-hil simulate` and `tbg-hil compare` with no change to the application: one module plus one registry
entry (the file count of issue 21: this module's law and its `register` call, plus its tests).

The law is Theorem 3.2 written again from the TBG's public reference (Lemma 3.1's H(t) e_i and
K_t(t) e_i): u = K_t e_i - kp (e_1 - (H e_i)_1) - kd (e_2 - (H e_i)_2), with its gains in a table of its own.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from hil import laws
from hil.cli import main


@dataclass(frozen=True, slots=True)
class PDParams:
    kp: float = field(default=2.0, metadata={"lo": 0.0, "lo_open": True})
    kd: float = field(default=3.0, metadata={"lo": 0.0, "lo_open": True})


class TBGPD:
    def __init__(self, p: PDParams, ctx: laws.LawContext) -> None:
        assert ctx.tbg is not None and ctx.n == 2
        self.tbg, self.e_i, self.k = ctx.tbg, np.asarray(ctx.e_i, dtype=float), np.array([p.kp, p.kd])
        self.t_f = ctx.tbg.t_f  # optional: simulate reports the error at t_f of a law that has one

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(H(t) e_i, K_t(t) e_i) for e_i of shape (2,) (run, simulate) or a batch (N, 2) (compare)."""
        e_ref, u_ff = self.tbg.reference(float(t), self.e_i)
        return np.asarray(e_ref, dtype=float), np.asarray(u_ff, dtype=float)

    def step(self, t: float, e: np.ndarray) -> np.ndarray:
        """On e of shape (..., 2): one pendulum in the loop, a batch of one in simulate, a sweep in
        compare."""
        TBGPD.instances += 1
        e_ref, u_ff = self.reference(t)
        return u_ff - ((np.asarray(e) - e_ref) * self.k).sum(axis=-1)

    instances = 0


@pytest.fixture
def registered() -> Iterator[None]:
    laws.register(
        laws.LawEntry("tbg_pd", PDParams, TBGPD, section="tbg_pd", description="test PD law", reference=True)
    )
    TBGPD.instances = 0
    try:
        yield
    finally:
        laws.unregister("tbg_pd")


def _run_config(tmp_path: Path) -> Path:
    base = resources.files("hil").joinpath("data", "pendulum.toml").read_text(encoding="utf-8")
    text = base.replace('law = "super_twisting"', 'law = "tbg_pd"', 1)
    assert text != base
    path = tmp_path / "pd.toml"
    path.write_text(text + "\n[tbg_pd]\nkp = 11.0\nkd = 1.1\n", encoding="utf-8")
    return path


def test_a_registered_law_runs_through_run(
    registered: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Under test is the registry's path into run, with a plain PD (the soft K_f = [11, 1.1] of Theorem 3.2)
    # and no hold: on the emulated MX-28's default 0.33 deg play it ends 0.058 rad off, as the linear law
    # does (docs/gains.md), so the plant's play is pinned off here.
    rigid = "emulator.plant.friction.backlash=0"
    argv = ["run", str(_run_config(tmp_path)), "--virtual-time", "--json", "experiment.hold_s=0.5", rigid]
    code = main(argv)
    out = json.loads(capsys.readouterr().out)
    assert code == 0, out["detail"]
    assert out["segments"][0]["law"] == "tbg_pd" and TBGPD.instances > 3000
    assert out["exit_reason"] == "completed" and out["settled_within_tau_s"] is True
    assert out["final_error"]["angle"] < 0.01


def test_a_registered_law_runs_through_simulate(
    registered: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "pd_sim.toml"
    path.write_text(
        "[system]\norder = 2\n[tbg]\ntau_s = 3.0\n[controller]\nlaw = 'tbg_pd'\n"
        "[tbg_pd]\nkp = 2.0\nkd = 3.0\n"
        "[simulation]\nx0 = [1.0, 0.0]\nt_end = 4.0\ndt = 0.001\n",
        encoding="utf-8",
    )
    assert main(["simulate", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["law"] == "tbg_pd" and TBGPD.instances >= 4000
    assert out["error_at_tf"] < 1e-2 and out["settling_time"] <= 3.0


def test_the_registered_laws_parameters_are_validated(
    registered: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[controller]\nlaw = 'tbg_pd'\n[tbg_pd]\nkp = -1.0\n", encoding="utf-8")
    assert main(["simulate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "tbg_pd.kp" in err and "-1.0" in err


_COMPARE = """controllers = ["tbg"]
[sweep]
x1_min = 0.0
x1_max = 20.0
points = 5
t_end = 8.0
[tbg]
kind = "poly"
tau_s = 6.0
[controller]
"""


def _compare(tmp_path: Path, name: str, controller: str, capsys: pytest.CaptureFixture[str]) -> dict:
    path = tmp_path / f"{name}.toml"
    path.write_text(_COMPARE + controller, encoding="utf-8")
    out = tmp_path / name
    assert main(["compare", str(path), "--out", str(out), "--json", "--no-plot", "--quiet"]) == 0
    return json.loads(capsys.readouterr().out)["controllers"]["tbg"]


def test_a_registered_law_runs_through_compare(
    registered: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The PD law with kp, kd = 2, 3 is Theorem 3.2's (10) with K_f = [2, 3] written again: compare's
    "tbg" row must reproduce the built-in "linear" row, point for point, and settle within tau_s."""
    pd = _compare(tmp_path, "pd", "law = 'tbg_pd'\n[tbg_pd]\nkp = 2.0\nkd = 3.0\n", capsys)
    assert TBGPD.instances >= 16_000  # 8 s at 0.5 ms: one batched step per Euler step
    linear = _compare(tmp_path, "linear", "K_f = [2.0, 3.0]\n", capsys)
    assert pd["gains"] == {"tau_s": 6.0, "law": "tbg_pd", "kp": 2.0, "kd": 3.0, "tbg": "Prop. 3.4"}
    assert pd["label"] == "TBG (test PD law)" and linear["label"] == "TBG (Theorem 3.2)"
    assert pd["x1_0"] == [0.0, 5.0, 10.0, 20.0 * 0.75, 20.0]
    assert pd["settling_time_s"] == linear["settling_time_s"]
    assert all(T is not None and T <= 6.0 for T in pd["settling_time_s"])
    np.testing.assert_allclose(pd["max_abs_u"], linear["max_abs_u"], rtol=1e-9)


def test_compare_refuses_a_law_that_follows_no_tbg(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(_COMPARE + "law = 'twisting'\n", encoding="utf-8")
    assert main(["compare", str(path), "--out", str(tmp_path / "o"), "--no-plot", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "controller.law = 'twisting'" in err and "'linear'" in err and "'zuo'" not in err


def test_a_tbg_law_without_a_reference_of_its_own_saves_the_tbgs(tmp_path: Path) -> None:
    """Lemma 3.1's law declares no reference (its entry): simulate --save writes the TBG's H(t) e_i and
    K_t(t) e_i for it, the same columns as Theorem 3.2's law on the same TBG and e_i."""
    columns = {}
    for law in ("lemma", "linear"):
        path = tmp_path / f"{law}.toml"
        path.write_text(
            f"[system]\norder = 2\n[tbg]\nkind = 'poly'\ntau_s = 3.0\n[controller]\nlaw = '{law}'\n"
            "[simulation]\nx0 = [1.0, 0.0]\nt_end = 4.0\ndt = 0.001\n",
            encoding="utf-8",
        )
        assert main(["simulate", str(path), "--save", str(tmp_path / f"{law}.csv")]) == 0
        rows = np.genfromtxt(tmp_path / f"{law}.csv", delimiter=",", names=True)
        columns[law] = np.stack([rows["e1_ref"], rows["e2_ref"], rows["u_ff"]])
    assert columns["lemma"].shape[1] >= 300 and abs(columns["lemma"][0, 0] - 1.0) < 1e-12  # e_ref(0) = e_1(0)
    np.testing.assert_array_equal(columns["lemma"], columns["linear"])
