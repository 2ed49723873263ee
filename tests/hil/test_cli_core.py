"""`tbg-hil design` and `tbg-hil simulate`: outputs users rely on, and one-line errors with exit code 2."""

import json
from pathlib import Path

import pytest

from hil.cli import main

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def test_design_json_gives_the_degree5_polynomials(capsys) -> None:
    assert main(["design", "--order", "2", "--tau", "6", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["coefficients"][0] == [1, 0, 0, -10, 15, -6]
    assert out["coefficients"][1] == pytest.approx([0, 6, 0, -36, 48, -18])
    assert out["boundary_residual"] <= 1e-12
    assert set(out) >= {"coefficients", "boundary_residual", "cost", "peak_u"}


def test_design_optimal_costs_less(capsys) -> None:
    main(["design", "-n", "2", "--tau", "3", "--json"])
    j34 = json.loads(capsys.readouterr().out)["cost"]
    main(["design", "-n", "2", "--tau", "3", "--degree", "8", "--q", "1,1", "--r", "1", "--json"])
    j35 = json.loads(capsys.readouterr().out)["cost"]
    assert j35 < j34


def test_simulate_third_order_json(capsys, tmp_path) -> None:
    png, csv = tmp_path / "fig3.png", tmp_path / "run.csv"
    assert (
        main(
            ["simulate", str(CONFIGS / "third_order.toml"), "--json", "--plot", str(png), "--save", str(csv)]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["settling_time"] <= 6.0 and out["final_error"] < 1e-2
    assert png.stat().st_size > 10_000
    assert csv.read_text().splitlines()[0].startswith("t,e1,e2,e3,e1_ref")


def test_simulate_overrides(capsys) -> None:
    args = [
        "simulate",
        str(CONFIGS / "third_order.toml"),
        "tbg.tau_s=4",
        "simulation.t_end=8",
        "controller.law=linear",
        "controller.K_f=[6, 11, 6]",
        "tbg.e_i=[10, -6, 6]",
        "simulation.disturbance=0",
        "--json",
    ]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["tau_s"] == 4.0 and out["settling_time"] <= 4.0


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["design", "--order", "2", "--tau", "0"], "--tau"),
        (["design", "--order", "2", "--tau", "1", "--degree", "4"], "--degree"),
        (["design", "--order", "2", "--tau", "1", "--r", "0"], "--r"),
        (["design", "--order", "2", "--tau", "1", "--q", "1,-1"], "--q"),
        (["design", "--order", "2", "--tau", "1", "--e0", "1,x"], "e0"),
        (["simulate", "nope.toml"], "no such config file"),
        (["simulate", str(CONFIGS / "third_order.toml"), "controller.K_fr=[1,-2]"], "controller.K_fr"),
        (["simulate", str(CONFIGS / "third_order.toml"), "tbg.tau_s=-1"], "tbg.tau_s"),
        (["simulate", str(CONFIGS / "third_order.toml"), "tbg.colour=1"], "unknown key"),
        (["simulate", str(CONFIGS / "third_order.toml"), "tbg.kind=optimal", "tbg.degree=5"], "tbg.degree"),
        (["simulate", str(CONFIGS / "third_order.toml"), "simulation.x0=[1,x]"], "simulation.x0"),
    ],
)
def test_bad_input_is_one_line_exit_2(capsys, argv, needle) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "Traceback" not in err and len(err.splitlines()) == 1


def test_simulate_without_a_config_runs_the_fig1_like_default(capsys) -> None:
    """No config: n = 2, tau_s = 6, Theorem 3.2 with the default poles -1, -2 (K_f = [2, 3]), from (1, 0)."""
    assert main(["simulate", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["law"] == "linear" and 5.5 <= out["settling_time"] <= 6.0


def test_simulate_overrides_without_a_config_and_sampling(capsys) -> None:
    """Overrides alone apply to the defaults; `controller.sampling=auto` samples the law for the Euler
    integrator, which brings ||e(t_f)|| from x1(0) = 100 from ~5e-3 down to below 1e-5."""
    assert main(["simulate", "simulation.x0=[100, 0.5]", "--json"]) == 0
    naive = json.loads(capsys.readouterr().out)
    assert main(["simulate", "simulation.x0=[100, 0.5]", "controller.sampling=auto", "--json"]) == 0
    sampled = json.loads(capsys.readouterr().out)
    assert naive["error_at_tf"] > 1e-3 > 1e-5 > sampled["error_at_tf"]
