"""Issue 21's sim_backend circles stay broken: `present` and `coupled` use EmulatedServo's public methods,
and the fault injector does not hold the bus (it imports nothing of the transport)."""

from __future__ import annotations

import ast
from pathlib import Path

import sim_backend

ROOT = Path(sim_backend.__file__).parent


def _tree(name: str) -> ast.Module:
    return ast.parse((ROOT / name).read_text())


def test_present_and_coupled_read_no_private_servo_attribute() -> None:
    for name in ("present.py", "coupled.py"):
        private = [
            f"{name}:{node.lineno} {node.value.id}.{node.attr}"
            for node in ast.walk(_tree(name))
            if isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name)
            and node.value.id in {"sv", "servo", "servo_module"}
            and node.attr.startswith("_")
        ]
        assert private == []
        imports = [n for n in ast.walk(_tree(name)) if isinstance(n, ast.ImportFrom) and n.module]
        assert not any(n.module == "sim_backend" and any(a.name == "servo" for a in n.names) for n in imports)


def test_the_fault_injector_neither_imports_nor_holds_the_bus() -> None:
    tree = _tree("faults.py")
    modules = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert "sim_backend.transport" not in modules
    assert not any(isinstance(n, ast.Attribute) and n.attr == "bus" for n in ast.walk(tree))
