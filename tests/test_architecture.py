"""The dependency rule of docs/architecture.md, checked by import-linter's contracts in pyproject.toml and
by checks of our own over the tree: no import cycles (a strongly-connected-components search over
grimp's module graph, the graph import-linter builds), no module using another module's `_private` name
nor reading another module's objects' `_private` attributes (walks over the AST) and no two classes of
hil/ with one name.

Each check is also run on a copy of the tree with a violation planted, and must catch it: a contract that
cannot fail would prove nothing.
"""

from __future__ import annotations

import ast
import json
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("hil", "drivers", "sim_backend")
SCANNED = (*PACKAGES, "benchmarks", "tools")  # for private names

KNOWN_CYCLES: set[frozenset[str]] = set()  # none tolerated: every cycle found is a failure
KNOWN_PRIVATE: set[str] = set()


def _lint(root: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(root)}
    code = "import sys; from importlinter.cli import lint_imports_command; sys.exit(lint_imports_command())"
    return subprocess.run(
        [sys.executable, "-c", code, "--config", str(root / "pyproject.toml"), "--no-cache"],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


def _copy_tree(dst: Path) -> Path:
    for pkg in SCANNED:
        shutil.copytree(ROOT / pkg, dst / pkg, ignore=shutil.ignore_patterns("__pycache__", "*.parquet"))
    shutil.copy(ROOT / "pyproject.toml", dst / "pyproject.toml")
    return dst


@pytest.fixture(scope="module")
def tree(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One copy of the tree for the module; each planting test restores the file it changed."""
    return _copy_tree(tmp_path_factory.mktemp("tree"))


@pytest.fixture
def plant(tree: Path) -> Iterator:
    saved: dict[Path, str] = {}

    def _plant(module: str, line: str) -> Path:
        path = tree / module
        text = saved.setdefault(path, path.read_text(encoding="utf-8"))
        path.write_text(text + f"\n{line}  # planted by the test\n", encoding="utf-8")
        return tree

    yield _plant
    for path, text in saved.items():
        path.write_text(text, encoding="utf-8")


# -- import-linter's contracts ----------------------------------------------------------------------


def test_the_layers_hold() -> None:
    res = _lint(ROOT)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "0 broken" in res.stdout


# one upward import per layer of the hil contract (and per independent sibling), the four of issue 21
# among them, plus the other contracts
PLANTS = [
    ("drivers/state.py", "import hil.clock", "Layers: hil above"),
    ("sim_backend/protocol.py", "import drivers.errors", "Layers: hil above"),
    ("hil/controllers/feasibility.py", "import dynamixel_sdk", "dynamixel_sdk"),
    ("hil/cli.py", "import hil.__main__", "Inside hil:"),
    ("hil/commands/ports.py", "import hil.cli", "Inside hil:"),
    ("hil/figures/fig3.py", "import hil.commands.run", "Inside hil:"),
    ("hil/identify/report.py", "import hil.figures.identify", "Inside hil:"),
    ("hil/wiring/experiment.py", "import hil.identify.session", "Inside hil:"),
    ("hil/runtime/summary.py", "import hil.wiring.experiment", "Inside hil:"),
    ("hil/offline/compare.py", "import hil.wiring.experiment", "Inside hil:"),
    ("hil/offline/arm.py", "import hil.commands.simulate", "Inside hil:"),
    ("hil/runtime/loop.py", "import hil.offline.chains", "Inside hil:"),
    ("hil/offline/tuning.py", "import hil.runtime.run", "Inside hil:"),
    ("hil/controllers/base.py", "import hil.runtime.outcome", "Inside hil:"),
    ("hil/controllers/schedule.py", "import hil.offline.compare", "Inside hil:"),
    ("hil/config/schema.py", "import hil.controllers.base", "Inside hil:"),
    ("hil/laws/tbg.py", "import hil.config.app", "Inside hil:"),
    ("hil/models/pendulum.py", "import hil.config.schema", "Inside hil:"),
    ("hil/telemetry/offline.py", "import hil.commands.run", "Inside hil:"),
    ("hil/telemetry/schema.py", "import hil.config.app", "Inside hil:"),
    ("hil/laws/registry.py", "import hil.models.pendulum", "Inside hil:"),
    ("hil/models/rigid_body.py", "import hil.telemetry.schema", "Inside hil:"),
    ("hil/errors.py", "import hil.laws.tbg", "Inside hil:"),
    ("hil/clock.py", "import hil.errors", "Inside hil:"),
    ("hil/laws/registry.py", "import hil.laws.builtins", "Inside hil.laws"),
    ("hil/laws/control.py", "import hil.laws.baselines", "Inside hil.laws"),
    ("hil/figures/fig1.py", "import hil.figures.fig2", "figures are independent"),
    ("hil/models/pendulum.py", "import hil.models.rigid_body", "models are independent"),
]


@pytest.mark.parametrize(("module", "line", "contract"), PLANTS, ids=[f"{m}:{ln}" for m, ln, _c in PLANTS])
def test_a_forbidden_import_breaks_a_contract(plant, module: str, line: str, contract: str) -> None:
    res = _lint(plant(module, line))
    assert res.returncode != 0, res.stdout
    broken = res.stdout.split("Broken contracts", 1)[-1]
    imported = line.split()[-1]
    importer = module.removesuffix(".py").replace("/", ".")
    assert contract in broken and f"{importer} -> {imported}" in broken, broken


def test_a_new_hil_package_must_be_given_a_layer(plant, tree: Path) -> None:
    """The hil contract is exhaustive: a module outside its layers breaks it."""
    (tree / "hil" / "stray.py").write_text('"""A module no layer names."""\n', encoding="utf-8")
    try:
        res = _lint(tree)
    finally:
        (tree / "hil" / "stray.py").unlink()
    assert res.returncode != 0 and "hil.stray" in res.stdout


# -- no import cycles -----------------------------------------------------------------------------

_CYCLES = """
import json, sys
import grimp

# run-time imports: an annotation-only import under TYPE_CHECKING (present.py and instructions.py name
# EmulatedServo in their signatures) is no edge at run time
graph = grimp.build_graph(*sys.argv[1:], cache_dir=None, exclude_type_checking_imports=True)
index, low, stack, on, out = {}, {}, [], set(), []
for root in sorted(graph.modules):  # Tarjan's strongly connected components, iteratively
    if root in index:
        continue
    work = [(root, iter(sorted(graph.find_modules_directly_imported_by(root))))]
    index[root] = low[root] = len(index)
    stack.append(root); on.add(root)
    while work:
        v, it = work[-1]
        w = next(it, None)
        if w is not None:
            if w not in index:
                index[w] = low[w] = len(index)
                stack.append(w); on.add(w)
                work.append((w, iter(sorted(graph.find_modules_directly_imported_by(w)))))
            elif w in on:
                low[v] = min(low[v], index[w])
            continue
        work.pop()
        if work:
            low[work[-1][0]] = min(low[work[-1][0]], low[v])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop(); on.discard(w); comp.append(w)
                if w == v:
                    break
            if len(comp) > 1 or v in graph.find_modules_directly_imported_by(v):
                out.append(sorted(comp))
print(json.dumps(out))
"""


def _cycles(root: Path) -> set[frozenset[str]]:
    env = {**os.environ, "PYTHONPATH": str(root)}
    res = subprocess.run(
        [sys.executable, "-c", _CYCLES, *PACKAGES],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    return {frozenset(c) for c in json.loads(res.stdout)}


def test_no_import_cycles() -> None:
    """Module by module over hil/, drivers/ and sim_backend/ (grimp's graph: every import executed at run
    time, also those inside functions; annotation-only imports under TYPE_CHECKING are not edges)."""
    assert _cycles(ROOT) - KNOWN_CYCLES == set()


def test_a_planted_cycle_is_found(plant) -> None:
    root = plant("hil/runtime/outcome.py", "import hil.runtime.supervisor")
    found = _cycles(root) - KNOWN_CYCLES
    assert len(found) == 1 and {"hil.runtime.outcome", "hil.runtime.supervisor"} <= next(iter(found))


# -- no private names across modules ---------------------------------------------------------------


def _module(root: Path, path: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def private_uses(root: Path) -> set[str]:
    """Every `from X import _y` and `X._y` (X a module or a name imported from one of ours) where X is
    another module, in the scanned directories. A private module (`_ops`) may be imported from inside
    its own package (import-linter's rule for private modules)."""
    found = set()
    for top in SCANNED:
        for path in sorted((root / top).rglob("*.py")):
            me, rel = _module(root, path), path.relative_to(root).as_posix()
            tree = ast.parse(path.read_text(encoding="utf-8"))
            bound: set[str] = set()  # local names bound to our modules or their members
            for node in ast.walk(tree):
                if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    if node.module.split(".")[0] not in SCANNED:
                        continue
                    parts = node.module.split(".")
                    for i, part in enumerate(parts):
                        owner = ".".join(parts[:i])
                        if _private(part) and not me.startswith(owner + "."):
                            found.add(f"{rel}: from {node.module} (private module)")
                    for a in node.names:
                        inside = me.startswith(node.module + ".")  # a private submodule of my package
                        if _private(a.name) and not inside:
                            found.add(f"{rel}: from {node.module} import {a.name}")
                        bound.add(a.asname or a.name)
                elif isinstance(node, ast.Import):
                    for a in node.names:
                        if a.name.split(".")[0] in SCANNED:
                            bound.add(a.asname or a.name.split(".")[0])
            for node in ast.walk(tree):
                if isinstance(node, ast.Attribute) and _private(node.attr):
                    base, chain = node.value, []
                    while isinstance(base, ast.Attribute):
                        chain.append(base.attr)
                        base = base.value
                    if isinstance(base, ast.Name) and base.id in bound:
                        dotted = ".".join([base.id, *reversed(chain), node.attr])
                        found.add(f"{rel}: {dotted}")
    return found


def test_no_module_uses_another_modules_private_names() -> None:
    assert private_uses(ROOT) - KNOWN_PRIVATE == set()


def _defined_privates(tree: ast.Module) -> set[str]:
    """The private names a module defines: functions, classes, module-level and `self.`/`cls.` names."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            out.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            out.add(node.id)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            if isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"):
                out.add(node.attr)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            out.add(node.target.id)
    return {n for n in out if _private(n)}


def private_attribute_uses(root: Path) -> set[str]:
    """Every `obj._y` with obj not `self`/`cls` (another object: `sv._current_unit`, `self.bus._fail`) where
    `_y` is a private name that another of our modules defines and this one does not: a module reaching into
    the internals of another module's objects. The type of obj is not known statically, so a name this
    module defines too counts as its own (an `other._x` of its own class), and a private of a library
    (argparse's `parser._actions`) is out of scope: only names defined in the scanned tree are checked."""
    trees = {
        path: ast.parse(path.read_text(encoding="utf-8"))
        for top in SCANNED
        for path in sorted((root / top).rglob("*.py"))
    }
    owners: dict[str, set[str]] = {}
    defined = {path: _defined_privates(tree) for path, tree in trees.items()}
    for path, names in defined.items():
        for name in names:
            owners.setdefault(name, set()).add(_module(root, path))
    found = set()
    for path, tree in trees.items():
        rel = path.relative_to(root).as_posix()
        for node in ast.walk(tree):
            if not (isinstance(node, ast.Attribute) and _private(node.attr)):
                continue
            if isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"):
                continue
            if node.attr in defined[path] or node.attr not in owners:
                continue
            where = ", ".join(sorted(owners[node.attr]))
            found.add(f"{rel}: {ast.unparse(node)} (private to {where})")
    return found


def test_no_module_reads_the_private_attributes_of_another_modules_objects() -> None:
    assert private_attribute_uses(ROOT) == set()


@pytest.mark.parametrize(
    ("module", "line", "expected"),
    [
        (  # the reads sim_backend/current_mode.py made before EmulatedServo.current_unit
            "sim_backend/current_mode.py",
            "def peek(sv):\n    return sv._current_unit",
            "sim_backend/current_mode.py: sv._current_unit (private to sim_backend.servo)",
        ),
        (  # through an attribute, as drivers/scan.py did with Bus._fail
            "drivers/scan.py",
            "def peek(self):\n    return self.bus._tx",
            "drivers/scan.py: self.bus._tx (private to drivers.dynamixel)",
        ),
    ],
)
def test_a_planted_private_attribute_use_is_found(plant, module: str, line: str, expected: str) -> None:
    assert private_attribute_uses(plant(module, line)) == {expected}


@pytest.mark.parametrize(
    ("module", "line", "expected"),
    [
        (
            "hil/identify/session.py",
            "from hil.wiring.experiment import _watchdog_messages",
            "hil/identify/session.py: from hil.wiring.experiment import _watchdog_messages",
        ),
        (
            "benchmarks/bench_loop.py",
            "from hil.runtime import summary\nsummary._joint_report",
            "benchmarks/bench_loop.py: summary._joint_report",
        ),
        (
            "hil/offline/compare.py",
            "from hil.laws.baselines._ops import Array",
            "hil/offline/compare.py: from hil.laws.baselines._ops (private module)",
        ),
    ],
)
def test_a_planted_private_use_is_found(plant, module: str, line: str, expected: str) -> None:
    found = private_uses(plant(module, line)) - KNOWN_PRIVATE
    assert found == {expected}


# -- distinct class names --------------------------------------------------------------------------


def duplicate_classes(root: Path) -> dict[str, list[str]]:
    """Class names defined more than once in hil/ (nested classes included), with where."""
    where: dict[str, list[str]] = {}
    for path in sorted((root / "hil").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ClassDef):
                where.setdefault(node.name, []).append(f"{path.relative_to(root).as_posix()}:{node.lineno}")
    return {name: places for name, places in where.items() if len(places) > 1}


def test_no_two_classes_in_hil_share_a_name() -> None:
    assert duplicate_classes(ROOT) == {}


def test_a_planted_duplicate_class_is_found(plant) -> None:
    root = plant("hil/offline/compare.py", "class TBGConfig:\n    pass")
    found = duplicate_classes(root)
    assert list(found) == ["TBGConfig"] and len(found["TBGConfig"]) == 2
    files = {p.split(":")[0] for p in found["TBGConfig"]}
    assert files == {"hil/offline/compare.py", "hil/config/vocabulary.py"}
