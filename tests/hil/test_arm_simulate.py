"""`tbg-hil simulate configs/pa10_fig2.toml`: the paper's Fig. 2 setup (Sec. IV.A.2) end to end.

The claims are checked against computations outside the code under test: the paper's q_i, q_d written
with math.pi; the gravity torque g(q_d) by a finite difference of the potential energy from our own
forward kinematics (tests/hil/urdf_chain.py); the joint error against the closed form of the
Prop. 3.4 TBG for n = 2, h_1(s) = (1 - s)^3 (1 + 3 s + 6 s^2) (the two-point Hermite form)."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from hil.cli import main
from hil.models.robots import PA10_URDF
from tests.hil.urdf_chain import Chain

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "pa10_fig2.toml"
PI = math.pi
PAPER_Q_I = [0, PI / 3, -PI / 4, PI / 3, PI / 4, PI / 2, PI / 4]
PAPER_Q_D = [PI / 3, -PI / 4, PI / 3, PI / 5, -PI / 2, -PI / 3, 0]


@pytest.fixture(scope="module")
def fig2_run(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """One CLI run with every output: the JSON summary, the CSV, the Rerun recording, the figure."""
    out = tmp_path_factory.mktemp("fig2")
    argv = ["simulate", str(CONFIG), "--json", "--save", str(out / "run.csv"), "--plot", str(out)]
    argv += ["--rerun", f"save={out / 'run.rrd'}"]
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(argv) == 0
    with (out / "run.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    table = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
    return {"summary": json.loads(buf.getvalue()), "csv": table, "dir": out}


def _column(table: dict, prefix: str, names: list[str]) -> np.ndarray:
    return np.stack([table[f"{prefix}_{n}"] for n in names], axis=1)


def test_config_copies_the_papers_configurations() -> None:
    from hil.config.arm import load_arm

    cfg = load_arm(CONFIG)
    spec = cfg.spec
    assert list(spec.q_i) == PAPER_Q_I and list(spec.q_d) == PAPER_Q_D
    assert cfg.K_f == (2.0, 3.0) and (spec.t_i, spec.t_f, cfg.tbg.kind) == (0.0, 3.0, "poly")


def test_every_joint_reaches_q_d_at_rest_by_t_f(fig2_run: dict) -> None:
    s = fig2_run["summary"]
    assert s["t_f"] == 3.0 and len(s["joints"]) == 7
    for j in s["joints"]:
        assert abs(j["error_at_tf"]) < 1e-2
        assert abs(j["velocity_at_tf"]) < 1e-6
        assert 0.0 < j["settling_time"] <= 3.0
    table = fig2_run["csv"]
    names = [j["joint"] for j in s["joints"]]
    k = int(np.argmin(np.abs(table["t"] - 3.0)))
    assert table["t"][k] == pytest.approx(3.0)
    np.testing.assert_allclose(_column(table, "q", names)[k], PAPER_Q_D, atol=1e-2)
    # and it stays there: one more second of hold
    np.testing.assert_allclose(
        _column(table, "q", names)[k:], np.tile(PAPER_Q_D, (table["t"].size - k, 1)), atol=1e-6
    )


def test_final_torque_is_the_gravity_torque_at_q_d(fig2_run: dict) -> None:
    """u(end) = g(q_d) with g from dV/dq of our own kinematics, not from pinocchio."""
    chain, h = Chain(PA10_URDF), 1e-6
    q_d = np.array(PAPER_Q_D)
    g_ours = np.array(
        [
            (chain.potential_energy(q_d + h * e) - chain.potential_energy(q_d - h * e)) / (2 * h)
            for e in np.eye(7)
        ]
    )
    joints = fig2_run["summary"]["joints"]
    u_end = np.array([j["u_end"] for j in joints])
    np.testing.assert_allclose(np.array([j["g_qd"] for j in joints]), g_ours, atol=1e-6)
    np.testing.assert_allclose(u_end, g_ours, atol=1e-6)
    assert np.abs(g_ours).max() > 10.0  # the target is far from gravity-free: the check has teeth
    assert fig2_run["summary"]["max_abs_u_end_minus_g_qd"] < 1e-7


def test_errors_follow_the_prop34_tbg(fig2_run: dict) -> None:
    """Computed torque makes q'' = v, so each error follows H(t) e_i exactly: e_j(0) h_1(t / t_f)."""
    table, names = fig2_run["csv"], [j["joint"] for j in fig2_run["summary"]["joints"]]
    t = table["t"]
    s = np.clip(t / 3.0, 0.0, 1.0)
    h1 = (1 - s) ** 3 * (1 + 3 * s + 6 * s**2)
    want = (np.array(PAPER_Q_I) - np.array(PAPER_Q_D))[None, :] * h1[:, None]
    got = _column(table, "q", names) - np.array(PAPER_Q_D)
    np.testing.assert_allclose(got, want, atol=1e-7)
    assert np.abs(_column(table, "v", names)[[0, -1]]).max() < 1e-6  # v starts and ends at zero


def test_recording_holds_the_moving_arm_and_the_series(fig2_run: dict) -> None:
    from rerun.chunk import RrdReader

    from hil.telemetry.rerun_sink import read_rrd_scalars

    rrd, table = fig2_run["dir"] / "run.rrd", fig2_run["csv"]
    names = [j["joint"] for j in fig2_run["summary"]["joints"]]
    t, e = read_rrd_scalars(rrd)["arm/e"]
    np.testing.assert_allclose(t, table["t"], atol=1e-9)
    np.testing.assert_allclose(e, _column(table, "q", names) - np.array(PAPER_Q_D), atol=1e-10)
    strips: list = []
    for chunk in RrdReader(str(rrd)).stream():
        if str(chunk.entity_path).lstrip("/") == "arm/world/arm":
            batch = chunk.to_record_batch()
            if "LineStrips3D:strips" in batch.schema.names:
                strips.extend(batch.column("LineStrips3D:strips").to_pylist())
    assert len(strips) == 401  # every 10 ms over 4 s, and the last sample
    chain = Chain(PA10_URDF)
    q = _column(table, "q", names)
    for row, k in ((0, 0), (-1, -1), (150, 1500)):
        (strip,) = strips[row]
        np.testing.assert_allclose(np.array(strip), chain.joint_origins(q[k]), atol=1e-6)


def test_plot_writes_the_figure(fig2_run: dict) -> None:
    png = fig2_run["dir"] / "fig2.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 50_000


def test_override_changes_the_predefined_time(capsys) -> None:
    assert main(["simulate", str(CONFIG), "arm.t_f=2", "arm.t_end=2.5", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["t_f"] == 2.0 and all(
        abs(j["error_at_tf"]) < 1e-6 and j["settling_time"] <= 2.0 for j in s["joints"]
    )


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (("q_i = [", 'q_i = ["pi/x", '), "arm.q_i[0]"),
        (('"pi/4", "pi/2", "pi/4"]', '"pi/4", "pi/2"]'), "give 7 angles"),
        (('"-pi/3", "0"]', '"-pi/3", "3*pi/2"]'), "arm.q_d[6] = 4.71"),
        (("K_f = [2.0, 3.0]", "K_f = [-2.0, 3.0]"), "controller.K_f"),
        (("K_f = [2.0, 3.0]", "K_f = [2.0, 3.0, 1.0]"), "controller.K_f"),
        (('kind = "poly"', 'kind = "spline"'), "tbg.kind"),
        (('kind = "poly"', 'kind = "optimal"\ndegree = 4'), "tbg.degree"),
        (("[controller]", "[controller]\nfriction = 1"), "controller.friction"),
        (("eps = 0.01", "epsilon = 0.01"), "unknown key"),
        (('urdf = "pa10"', 'urdf = "nowhere.urdf"'), "arm.urdf"),
        (("t_end = 4.0", "t_end = 2.0"), "arm.t_end"),
    ],
)
def test_bad_arm_config_is_one_line_exit_2(
    tmp_path: Path, capsys, edit: tuple[str, str], needle: str
) -> None:
    text = CONFIG.read_text()
    assert edit[0] in text
    cfg = tmp_path / "arm.toml"
    cfg.write_text(text.replace(edit[0], edit[1], 1))
    assert main(["simulate", str(cfg), "--json"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err and str(cfg) in err


def test_prop35_tbg_also_converges_on_another_path(capsys) -> None:
    """tbg = "optimal" (Prop. 3.5, degree 8): the same end point by t_f, through a different path
    (the error at t_f / 2 differs from the Prop. 3.4 closed form e_i h_1(1/2) = e_i / 2)."""
    argv = ["simulate", str(CONFIG), "tbg.kind=optimal", "tbg.degree=8", "--json"]
    assert main(argv) == 0
    s = json.loads(capsys.readouterr().out)
    assert all(abs(j["error_at_tf"]) < 1e-6 for j in s["joints"])
    from hil.config.arm import load_arm, with_spec
    from hil.config.vocabulary import TBGConfig
    from hil.offline.arm import simulate_arm

    cfg = with_spec(load_arm(CONFIG), tbg=TBGConfig(kind="optimal", degree=8), t_end=3.0)
    run = simulate_arm(cfg)
    half = run.e[run.index_at(1.5)]
    e_i = np.array(PAPER_Q_I) - np.array(PAPER_Q_D)
    assert np.abs(half - e_i / 2).max() > 1e-3


@pytest.mark.parametrize(
    ("old", "now"),
    [
        ("K_f = [2.0, 3.0]", "[controller] K_f"),
        ('tbg = "poly"', "[tbg] kind"),
        ("degree = 8", "[tbg] degree"),
    ],
)
def test_first_version_arm_keys_name_their_new_place(tmp_path: Path, capsys, old: str, now: str) -> None:
    """[arm] K_f / tbg / degree (the first version's spelling) are refused with the key's new place."""
    cfg = tmp_path / "old.toml"
    cfg.write_text(CONFIG.read_text().replace("[arm]\n", f"[arm]\n{old}\n", 1))
    assert main(["simulate", str(cfg), "--json"]) == 2
    err = capsys.readouterr().err.strip()
    key = "arm." + old.split(" ")[0]
    assert len(err.splitlines()) == 1 and key in err and f"moved to {now}" in err


def test_the_arms_law_is_built_by_the_registry() -> None:
    """[controller] law takes any registered law that follows a TBG (built by its entry, one chain of order
    2 per joint); one that follows none is refused with the laws that fit."""
    from hil.config.arm import load_arm
    from hil.errors import ConfigError
    from hil.laws.control import TBGLinear, TBGSuperTwisting
    from hil.offline.arm import build_law

    q_i, q_d = np.zeros(7), np.full(7, 0.1)
    cfg = load_arm(CONFIG)
    assert cfg.law == "linear" and isinstance(build_law(cfg, q_i, q_d), TBGLinear)
    st = load_arm(CONFIG, ['controller.law="super_twisting"', "controller.k1=4.0"])
    law = build_law(st, q_i, q_d)
    assert isinstance(law, TBGSuperTwisting) and np.shape(law.step(0.0, np.zeros((7, 2)))) == (7,)
    with pytest.raises(ConfigError, match=r"controller.law = 'twisting'.*'linear'"):
        load_arm(CONFIG, ['controller.law="twisting"'])
