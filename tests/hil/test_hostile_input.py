"""Issue 12: hostile input. Every case of the issue's table runs through the CLI as a subprocess and
must end in exit code 2 with exactly one line on stderr naming the problem, no traceback, within 10 s
(the timeout is a hang guard, not a speed assert). The rows owned by others (the recording's
`max_run_s`, `scan --reply-margin-ms`) are at the end, in `test_cases_owned_by_others`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import subprocess
import sys
import typing
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
# A hang guard, not a time bound: `tbg-hil --help` alone took 9.8 s of wall time (1.3 s of CPU) at load
# 12.9 on the shared 2-core VM, so 10 s failed a healthy CLI on a busy host (issue 25 item 12).
HANG_GUARD_S = 60.0
# `python -c` with matplotlib made unimportable (a None entry in sys.modules makes `import` raise
# ImportError, exactly as when it is not installed), then the real CLI
NO_MATPLOTLIB = (
    "import sys; sys.modules['matplotlib'] = None; from hil.cli import main; sys.exit(main(sys.argv[1:]))"
)


def cli(*args: str, cwd: Path, no_matplotlib: bool = False) -> subprocess.CompletedProcess[str]:
    head = ["-c", NO_MATPLOTLIB] if no_matplotlib else ["-m", "hil"]
    try:
        return subprocess.run(
            [sys.executable, *head, *args], cwd=cwd, capture_output=True, text=True, timeout=HANG_GUARD_S
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"tbg-hil {' '.join(a[:60] for a in args)} still running after {HANG_GUARD_S} s")


def assert_one_line_exit_2(res: subprocess.CompletedProcess[str], needle: str) -> str:
    err = res.stderr
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert "Traceback" not in err, err[-3000:]
    assert res.returncode == 2, (res.returncode, err[-3000:])
    assert len(lines) == 1, err[-3000:]
    assert needle in lines[0], lines[0]
    return lines[0]


# ---------------------------------------------------------------- the table
@dataclass(frozen=True)
class Case:
    """`make(tmp)` writes what the case needs into tmp and returns the CLI arguments."""

    name: str
    make: Callable[[Path], list[str]]
    needle: str  # what the message must name
    no_matplotlib: bool = False


def _file(tmp: Path, name: str, data: bytes | str) -> str:
    p = tmp / name
    p.write_bytes(data if isinstance(data, bytes) else data.encode())
    return str(p)


# 4e6 steps, about a minute: a check made only after the run would miss the hang guard
LONG_SIM = "simulation.t_end=2000"
NOT_UTF8 = b"[experiment]\ntau_s = 3 # \xff\n"
DEEP = "[emulator]\nx = " + "[" * 5000 + "]" * 5000 + "\n"


def _disturbance(tmp: Path, expr: str) -> list[str]:
    return ["simulate", _file(tmp, "dist.toml", f'[simulation]\ndisturbance = "{expr}"\n'), "--json"]


CASES = [
    Case("run config not UTF-8", lambda d: ["run", _file(d, "c.toml", NOT_UTF8)], "byte offset 25"),
    Case("simulate config not UTF-8", lambda d: ["simulate", _file(d, "c.toml", NOT_UTF8)], "UTF-8"),
    Case(
        "emulate --config not UTF-8",
        lambda d: ["emulate", "--config", _file(d, "e.toml", b"[emulator]\n# \xff\n")],
        "save the file as UTF-8",
    ),
    Case("run TOML nested 5000 deep", lambda d: ["run", _file(d, "deep.toml", DEEP)], "nested"),
    Case(
        "emulate TOML nested 5000 deep",
        lambda d: ["emulate", "--config", _file(d, "deep.toml", DEEP)],
        "nested",
    ),
    Case("disturbance t+t+... 2000 terms", lambda d: _disturbance(d, "+".join(["t"] * 2000)), "characters"),
    Case("disturbance a sum of 300 terms", lambda d: _disturbance(d, "+".join(["t"] * 300)), "nested"),
    Case("disturbance 400-digit integer", lambda d: _disturbance(d, "9" * 400), "too large"),
    Case("disturbance 1e400", lambda d: _disturbance(d, "1e400"), "too large"),
    Case("disturbance - x 100000", lambda d: _disturbance(d, "-" * 100_000 + "t"), "characters"),
    Case("disturbance 9**9**9 = inf", lambda d: _disturbance(d, "9**9**9"), "inf"),
    Case("disturbance log(t) at t = 0", lambda d: _disturbance(d, "log(t)"), "t = 0"),
    Case("disturbance 0/0 = nan", lambda d: _disturbance(d, "0*t/0"), "nan"),
    Case(
        "simulate override longer than 255 characters",
        lambda d: ["simulate", "simulation.colour=" + "x" * 300],
        "unknown key",
    ),
    Case("simulate dt=1e-300", lambda d: ["simulate", "simulation.dt=1e-300"], "steps"),
    Case(
        "compare dt=1e-9",
        lambda d: ["compare", _file(d, "cmp.toml", "[sweep]\ndt = 1e-9\n"), "--out", str(d / "o")],
        "steps",
    ),
    Case(
        "compare tuning target 1e9",
        lambda d: ["compare", _file(d, "cmp.toml", "[tuning]\ntarget = 1e9\n"), "--out", str(d / "o")],
        "tuning.target",
    ),
    Case("design -n 50", lambda d: ["design", "-n", "50", "--tau", "1"], "--order"),
    # beyond the table: a settling time whose powers tau_s**+-n leave floating-point range
    Case("simulate tbg.tau_s=1e-300", lambda d: ["simulate", "tbg.tau_s=1e-300"], "tau_s"),
    Case("design --tau 1e300", lambda d: ["design", "-n", "3", "--tau", "1e300"], "tau_s"),
    Case(
        "design --degree 100000",
        lambda d: ["design", "-n", "2", "--tau", "1", "--degree", "100000"],
        "--degree",
    ),
    Case("emulate --config DIR", lambda d: ["emulate", "--config", str(d)], "directory"),
    Case("emulate --link DIR", lambda d: ["emulate", "--link", str(d)], "only replaces a symlink"),
    Case(
        "run --plot, matplotlib missing",
        lambda d: ["run", "--virtual-time", "--plot", str(d / "p")],
        "matplotlib",
        no_matplotlib=True,
    ),
    Case(
        "simulate --plot, matplotlib missing",
        lambda d: ["simulate", LONG_SIM, "--plot", str(d / "f.png")],
        "matplotlib",
        no_matplotlib=True,
    ),
    Case(
        "compare --out, matplotlib missing",
        lambda d: ["compare", "--out", str(d / "o")],
        "--no-plot",
        no_matplotlib=True,
    ),
    # a path below a regular file can never be created, whoever runs the tests (root included)
    Case(
        "run --plot DIR not creatable",
        lambda d: ["run", "--virtual-time", "--plot", _file(d, "f", "x") + "/p"],
        "cannot create",
    ),
    Case(
        "simulate --plot DIR not creatable",
        lambda d: ["simulate", LONG_SIM, "--plot", _file(d, "f", "x") + "/sub/f.png"],
        "cannot create",
    ),
    Case(
        "compare --out DIR not creatable",
        lambda d: ["compare", "--out", _file(d, "f", "x") + "/o"],
        "cannot create",
    ),
]


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_hostile_input_is_one_line_exit_2(case: Case, tmp_path: Path) -> None:
    res = cli(*case.make(tmp_path), cwd=tmp_path, no_matplotlib=case.no_matplotlib)
    assert_one_line_exit_2(res, case.needle)
    # refused before any work: no run banner, no result, no progress bar
    assert res.stdout == "", res.stdout[-2000:]


def _read_only_dir(tmp: Path) -> Path:
    """A directory nobody may write into: mode 0555, or /proc when running as root (root ignores
    permission bits, but procfs refuses new files to everyone)."""
    if os.geteuid() != 0:
        d = tmp / "ro"
        d.mkdir()
        d.chmod(0o555)
        return d
    if not Path("/proc/self").exists():
        pytest.skip("running as root without /proc: no directory to make read-only")
    return Path("/proc")


@pytest.mark.parametrize(
    "args",
    [
        ["run", "--virtual-time", "--plot", "{ro}"],
        ["simulate", LONG_SIM, "--plot", "{ro}/fig.png"],
        ["compare", "--out", "{ro}"],
    ],
    ids=["run", "simulate", "compare"],
)
def test_plot_dir_not_writable_fails_before_the_run(args: list[str], tmp_path: Path) -> None:
    ro = _read_only_dir(tmp_path)
    res = cli(*[a.format(ro=ro) for a in args], cwd=tmp_path)
    assert_one_line_exit_2(res, "cannot write")
    assert res.stdout == ""


@pytest.mark.parametrize("what", ["file", "directory"])
def test_emulate_link_never_removes_what_is_there(what: str, tmp_path: Path) -> None:
    target = tmp_path / "ttyDXL"
    if what == "file":
        target.write_text("the user's data\n")
    else:
        target.mkdir()
        (target / "inside.txt").write_text("kept\n")
    res = cli("emulate", "--link", str(target), cwd=tmp_path)
    assert_one_line_exit_2(res, str(target))
    if what == "file":
        assert target.is_file() and target.read_text() == "the user's data\n"
    else:
        assert (target / "inside.txt").read_text() == "kept\n"


def test_pty_server_replaces_a_symlink_but_never_a_file(tmp_path: Path) -> None:
    """The layer below the CLI check: PtyServer itself must not delete a regular file either."""
    from hil.clock import VirtualClock
    from sim_backend.pty_server import PtyServer
    from sim_backend.transport import EmulatorConfig, build_bus

    bus = build_bus(EmulatorConfig(), VirtualClock())
    old = tmp_path / "old"
    old.symlink_to("/nonexistent")
    server = PtyServer(bus, str(old))
    try:
        assert os.readlink(old) == server.path  # the stale link now points at the new pty
    finally:
        server.close()
    regular = tmp_path / "regular"
    regular.write_text("data")
    with pytest.raises(FileExistsError):
        PtyServer(bus, str(regular))
    assert regular.read_text() == "data"


def test_closed_stdout_after_the_run_is_one_line_not_a_traceback(tmp_path: Path) -> None:
    """`tbg-hil run | head -1`: the reader takes the first line (printed before the run) and goes; the
    summary, printed after the run has ended, meets a closed pipe."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "hil", "run", "--virtual-time"],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    first = proc.stdout.readline()
    proc.stdout.close()  # what `head -1` does after its line
    try:
        _, err = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail("tbg-hil run did not end after its stdout was closed")
    assert first.startswith("tbg-hil run:")
    res = subprocess.CompletedProcess(proc.args, proc.returncode, "", err)
    assert_one_line_exit_2(res, "the output was closed")


def test_a_long_valid_override_is_an_override(tmp_path: Path) -> None:
    """The other side of the 255-character case: a long override that is right must simply work."""
    expr = "+".join(["0.01*sin(t)"] * 30)  # 359 characters, 30 terms: within the disturbance limits
    res = cli("simulate", f'simulation.disturbance="{expr}"', "--json", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert '"settling_time"' in res.stdout


# ---------------------------------------------------------------- limits, at the library level
def test_a_disturbance_infinite_between_the_checked_samples_stops_the_simulation() -> None:
    """check_finite samples the horizon; a pole it misses (here at a step time) is still an error
    during the run, not NaN in the result."""
    import numpy as np

    from hil.laws.control import TBGLinear
    from hil.laws.tbg import tbg_poly
    from hil.models.disturbances import DisturbanceError, Expression, check_finite
    from hil.offline.chains import simulate_chain

    # a pole at 1/4 + 2^-13, exactly the first step time from t0 = 1/4 at dt = 2^-13 (all dyadic: exact)
    rho = Expression("1/(t - 0.2501220703125)")
    check_finite(rho, 0.0, 1.0)  # 2001 samples, 0.0005 apart: the pole is not one of them
    law = TBGLinear(tbg_poly(2, 1.0), [2.0, 3.0], np.array([1.0, 0.0]))
    with pytest.raises(DisturbanceError, match=r"inf at t = 0\.250122"):
        simulate_chain(law, [1.0, 0.0], 1.0, dt=2**-13, disturbance=rho, t0=0.25)


def test_step_limit_admits_every_shipped_run() -> None:
    """MAX_STEPS must leave every shipped config (and the paper's settings) runnable."""
    from hil.commands.compare import load_compare_config
    from hil.config.simulate import load_simulation
    from hil.offline.chains import MAX_STEPS
    from hil.offline.compare import CompareConfig
    from hil.offline.tuning import HORIZON

    for cfg in (CompareConfig(), load_compare_config(str(CONFIGS / "paper_fig1.toml"))):
        assert cfg.sweep.t_end / cfg.sweep.dt <= MAX_STEPS
        assert HORIZON * cfg.tuning.target / cfg.sweep.dt <= MAX_STEPS
    sim = load_simulation(CONFIGS / "third_order.toml").simulation
    assert sim.t_end / sim.dt <= MAX_STEPS


def test_step_limit_is_exact() -> None:
    from hil.errors import UserError
    from hil.offline.chains import MAX_STEPS, check_step_count

    assert check_step_count(MAX_STEPS * 0.5, 0.5, "x", "dt", "t_end") == MAX_STEPS
    with pytest.raises(UserError, match=r"at least 0\.5\d* s"):
        check_step_count(MAX_STEPS * 0.5 + 1.0, 0.5, "x", "dt", "t_end")


def _exact_cost_prop34(n: int) -> float:
    """J of (21) with Q = I, R = 1, tau_s = 1, e_i = e_1 for Prop. 3.4's h_1, in exact rationals: the sum
    over j = 0..n of the integral over [0, 1] of (h_1^(j))^2. Written apart from hil.laws.tbg's cost
    matrix."""
    from fractions import Fraction

    from hil.laws.tbg import prop34_normalized

    h = prop34_normalized(n)[0]
    total = Fraction(0)
    for _ in range(n + 1):
        sq = [Fraction(0)] * (2 * len(h) - 1)
        for i, a in enumerate(h):
            for k, b in enumerate(h):
                sq[i + k] += a * b
        total += sum(c / (m + 1) for m, c in enumerate(sq))
        h = [c * m for m, c in enumerate(h)][1:] or [Fraction(0)]
    return float(total)


def test_design_bound_is_where_the_cost_is_still_accurate() -> None:
    """The reason for design's MAX_ORDER: up to it, the printed J agrees with an exact computation and
    Prop. 3.5 improves on Prop. 3.4; one order beyond, design refuses."""
    import json

    from hil.commands.design import MAX_DEGREE, MAX_ORDER

    n = MAX_ORDER
    base = ["design", "-n", str(n), "--tau", "1", "--json"]
    j34 = json.loads(cli(*base, cwd=Path.cwd()).stdout)["cost"]
    assert j34 == pytest.approx(_exact_cost_prop34(n), rel=1e-3)
    j35 = json.loads(cli(*base, "--degree", str(MAX_DEGREE), cwd=Path.cwd()).stdout)["cost"]
    assert 0 < j35 < j34
    assert_one_line_exit_2(cli("design", "-n", str(n + 1), "--tau", "1", cwd=Path.cwd()), "--order")


# ---------------------------------------------------------------- fuzzing (Hypothesis)
# Issue 12 asks for 10^4 examples per fuzz test: `HYPOTHESIS_PROFILE=thorough pytest ...` runs them
# (measured: about 2-3 minutes for the five). The normal run takes 2000 each (about 30 s for the five),
# so that the suite stays quick; see the README's "Tests and benchmarks".
FUZZ_EXAMPLES = 10_000 if os.environ.get("HYPOTHESIS_PROFILE") == "thorough" else 2_000
fuzz = settings(
    max_examples=FUZZ_EXAMPLES,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
)


def _sections() -> dict[str, list[str]]:
    """The config's sections and their keys, read from AppConfig's own dataclasses (so that the fuzzer
    reaches the validation of real keys, not only "unknown section")."""
    from hil.config.app import AppConfig

    out = {}
    for name, tp in typing.get_type_hints(AppConfig).items():
        tp = next((a for a in typing.get_args(tp) if dataclasses.is_dataclass(a)), tp)
        out[name] = (
            [f.name for f in dataclasses.fields(tp)] if dataclasses.is_dataclass(tp) else ["ids", "baud"]
        )
    out.pop("source", None)
    return out


SECTIONS = _sections()
_names = st.sampled_from(sorted({k for keys in SECTIONS.values() for k in keys})) | st.text(
    'abxyz_-0 ."é', min_size=0, max_size=6
)
# beyond float range, and past int()'s 4300-digit limit (written as hex, which tomllib does not limit)
_huge_ints = st.sampled_from([309, -400, 5000]).map(lambda k: 16**k if k > 0 else -(16**-k)) | st.integers(
    -(2**1100), 2**1100
)
_scalars = (
    st.booleans()
    | st.integers(min_value=-(2**70), max_value=2**70)
    | _huge_ints
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=12)
)
_values = st.recursive(
    _scalars,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(_names, inner, max_size=3),
    max_leaves=6,
)


def _toml(value: object) -> str:
    """A TOML literal for `value` (written here, not taken from the code under test)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return hex(value) if value > 16**1000 else str(value)
    if isinstance(value, float):
        return (
            "nan"
            if math.isnan(value)
            else ("inf" if value > 0 else "-inf")
            if math.isinf(value)
            else repr(value)
        )
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    assert isinstance(value, dict)
    return "{" + ", ".join(f"{json.dumps(k)} = {_toml(v)}" for k, v in value.items()) + "}"


@st.composite
def _documents(draw: st.DrawFn) -> dict[str, dict[str, object]]:
    names = draw(st.lists(st.sampled_from(sorted(SECTIONS)) | _names, max_size=4, unique=True))
    doc = {}
    for name in names:
        keys = st.sampled_from(SECTIONS[name]) | _names if name in SECTIONS else _names
        doc[name] = draw(st.dictionaries(keys, _values, max_size=5))
    return doc


def _serialize(doc: dict[str, dict[str, object]]) -> str:
    return "".join(
        f"[{json.dumps(name)}]\n" + "".join(f"{json.dumps(k)} = {_toml(v)}\n" for k, v in table.items())
        for name, table in doc.items()
    )


_lines = st.one_of(
    st.builds(lambda n: f"[{n}]", st.sampled_from(sorted(SECTIONS)) | _names),
    st.builds(lambda k, v: f"{k} = {_toml(v)}", _names, _values),
    st.builds(lambda k, d: f"{k} = " + "[" * d + "]" * d, _names, st.integers(0, 3000)),
    st.builds(lambda k, n: f"{k} = 1" + "0" * n, _names, st.integers(4000, 5000)),
    st.text(max_size=40),
)


def _assert_clean(load: Callable[[], object]) -> None:
    """A config loads into finite values, or fails with a UserError; anything else is a bug."""
    from hil.errors import UserError

    try:
        cfg = load()
    except UserError:
        return
    _assert_finite(cfg)


def _assert_finite(obj: object) -> None:
    if dataclasses.is_dataclass(obj):
        for f in dataclasses.fields(obj):
            _assert_finite(getattr(obj, f.name))
    elif isinstance(obj, tuple):
        for v in obj:
            _assert_finite(v)
    elif isinstance(obj, float):
        assert math.isfinite(obj)


@fuzz
@given(st.lists(_lines, max_size=12).map("\n".join))
def test_fuzz_config_loader_on_generated_toml_text(text: str) -> None:
    from hil.config.app import loads_config

    _assert_clean(lambda: loads_config(text, "fuzz.toml"))


@fuzz
@given(_documents())
def test_fuzz_config_loader_on_generated_structures(doc: dict[str, dict[str, object]]) -> None:
    from hil.config.app import loads_config

    _assert_clean(lambda: loads_config(_serialize(doc), "fuzz.toml"))


def _spliced(text: str, at: int, junk: bytes) -> bytes:
    raw = text.encode()
    k = at % (len(raw) + 1)
    return raw[:k] + junk + raw[k:]


@fuzz
@given(
    st.binary(max_size=300)
    | st.builds(_spliced, st.lists(_lines, max_size=8).map("\n".join), st.integers(0), st.binary(max_size=4))
)
def test_fuzz_config_loader_on_random_bytes(data: bytes) -> None:
    """A file's bytes as read_toml sees them: decoded as UTF-8 (or refused, naming the first bad byte's
    offset), then parsed and validated."""
    from hil.config.app import loads_config
    from hil.config.schema import decode_utf8
    from hil.errors import UserError

    try:
        data.decode("utf-8")
    except UnicodeDecodeError as exc:
        with pytest.raises(UserError, match=f"byte offset {exc.start},"):
            decode_utf8(data, "fuzz.toml")
        return
    _assert_clean(lambda: loads_config(decode_utf8(data, "fuzz.toml"), "fuzz.toml"))


_atoms = st.one_of(
    st.sampled_from(["t", "pi", "e", "x", "__import__", "'s'", "True", "None", "1j", "inf", "nan"]),
    st.integers(min_value=0, max_value=10**30).map(str),
    st.sampled_from(["9" * 400, "1e400", "1e308", "1e-320", "0.0"]),
    st.floats(min_value=0, allow_nan=False, allow_infinity=False).map(repr),
)
_funcs = st.sampled_from(["sin", "cos", "tan", "exp", "sqrt", "abs", "tanh", "sign", "log", "open", "eval"])
_ops = st.sampled_from(["+", "-", "*", "/", "**", "%", "//", "@", "<", " and ", ","])


def _compound(inner: st.SearchStrategy[str]) -> st.SearchStrategy[str]:
    return st.one_of(
        st.builds(lambda a, o, b: f"({a}{o}{b})", inner, _ops, inner),
        st.builds(lambda a, o, b: f"{a}{o}{b}", inner, _ops, inner),
        st.builds(lambda a: f"-{a}", inner),
        st.builds(lambda f, a: f"{f}({a})", _funcs, inner),
        st.builds(lambda f, a, b: f"{f}({a}, {b})", _funcs, inner, inner),
        st.builds(lambda a: f"[{a}]", inner),
        st.builds(lambda a: f"{a}.real", inner),
    )


_exprs = st.recursive(_atoms, _compound, max_leaves=40)
_pathological = st.builds(
    lambda piece, k, tail: piece * k + tail,
    st.sampled_from(["-", "+", "(", "t+", "t**", "sin(", "~", "not "]),
    st.integers(0, 1500),
    st.sampled_from(["t", "1", ")" * 5, ""]),
)
T_SAMPLES = np.array([-1.0, 0.0, 0.5, 1.0, 3.0, 10.0, 100.0])


def _assert_finite_or_user_error(rho: Callable[[object], object]) -> None:
    from hil.errors import UserError

    for t in (T_SAMPLES, 0.5):
        try:
            v = np.asarray(rho(t))
        except UserError:
            continue
        assert v.shape == np.shape(t) and np.all(np.isfinite(v)), (t, v)


@fuzz
@given(_exprs | _pathological | st.text(max_size=60))
def test_fuzz_disturbance_expression_parser(text: str) -> None:
    from hil.errors import UserError
    from hil.models.disturbances import Expression

    try:
        rho = Expression(text)
    except UserError:
        return
    _assert_finite_or_user_error(rho)


def _spec_forms(inner: st.SearchStrategy[object]) -> st.SearchStrategy[object]:
    tables = st.fixed_dictionaries(
        {"kind": st.sampled_from(["sine", "constant", "square"])},
        optional={k: _scalars for k in ("amplitude", "omega", "offset", "phase", "value", "frequency")},
    )
    return st.lists(inner, max_size=4) | tables


_specs = st.recursive(_scalars | _exprs, _spec_forms, max_leaves=8)


@fuzz
@given(_specs, st.floats(-100, 100), st.floats(0.001, 100))
def test_fuzz_disturbance_specs(spec: object, t0: float, span: float) -> None:
    """The config forms of rho (numbers, strings, tables, lists): a clean error or a finite rho, also
    through the pre-run check over a horizon."""
    from hil.errors import UserError
    from hil.models.disturbances import check_finite, from_spec

    try:
        rho = from_spec(spec)
    except UserError:
        return
    if rho is None:
        return
    _assert_finite_or_user_error(rho)
    with contextlib.suppress(UserError):
        check_finite(rho, t0, t0 + span)


# ---------------------------------------------------------------- rows owned by others
_PTYS: list[int] = []


def _silent_pty() -> str:
    """A pty nobody serves: a scan there gets no answer. Closed by the test that opened it."""
    master, slave = os.openpty()
    _PTYS.extend((master, slave))
    return os.ttyname(slave)


def _max_run(value: str) -> Callable[[Path], list[str]]:
    return lambda d: ["run", "--virtual-time", _file(d, "m.toml", f"[limits]\nmax_run_s = {value}\n")]


OWNED_BY_OTHERS = [
    # the lead's, with runtime v2 (recording memory in chunks, a bound on max_run_s)
    Case("max_run_s = 1e300", _max_run("1e300"), "max_run_s"),
    Case("max_run_s = 1e5", _max_run("1e5"), "max_run_s"),
    # the lead's too: hil/config/simulate.py's parse_override catches only TOMLDecodeError from tomllib
    Case("simulate override nested 3000 deep", lambda d: ["simulate", "simulation.x0=" + "[" * 3000], "x0"),
    Case(
        "simulate override of 5000 digits", lambda d: ["simulate", "simulation.t_end=1" + "0" * 5000], "t_end"
    ),
    # helper hw's
    *(
        Case(
            f"scan --reply-margin-ms {m}",
            lambda d, m=m: ["scan", "--port", _silent_pty(), "--reply-margin-ms", m, "--ids", "1"],
            "--reply-margin-ms",
        )
        for m in ("nan", "1e9")
    ),
]


@pytest.mark.parametrize("case", OWNED_BY_OTHERS, ids=[c.name for c in OWNED_BY_OTHERS])
def test_cases_owned_by_others(case: Case, tmp_path: Path) -> None:
    try:
        res = cli(*case.make(tmp_path), cwd=tmp_path)
    finally:
        while _PTYS:
            os.close(_PTYS.pop())
    assert_one_line_exit_2(res, case.needle)


def test_a_long_max_run_s_costs_no_memory_up_front(tmp_path: Path) -> None:
    """max_run_s = 3e4 is a legal bound (8 h): the run must start at once and complete, because the
    recording grows in chunks instead of being preallocated for 3e7 cycles (v1: 4.5 GB, 14 s). The shipped
    config with that bound: a file with only [limits] would run the code defaults (the paper's (12), no hold
    band), which miss the target against the emulated MX-28's default backlash."""
    import resource

    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    res = cli("run", "--virtual-time", "limits.max_run_s=3e4", "experiment.hold_s=0.2", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    peak_kib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    assert max(peak_kib, before) < 1_000_000  # KiB: far below the 1.2 GB a preallocation would take
