"""Layers and packages (DESIGN.md "Layers"), checked on the sources and on a live import.

* The numeric core and the runtime layer must not depend on ROS: importable without rclpy.
* Imports run one way, ``coop_stewart_control -> coop_stewart_sim -> coop_stewart_msgs``: no
  module of the sim package imports the control package; ``model/`` (physics) imports no
  ``runtime/`` module.
* Each package's ``package.xml`` declares exactly what its modules import.
"""

from __future__ import annotations

import ast
import os
import pkgutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SIM = ROOT / "src/coop_stewart_sim/coop_stewart_sim"
CONTROL = ROOT / "src/coop_stewart_control/coop_stewart_control"
CORE_PACKAGES = {
    "coop_stewart_sim.model": SIM / "model",
    "coop_stewart_sim.runtime": SIM / "runtime",
    "coop_stewart_control.core": CONTROL / "core",
}


def _core_modules() -> list[str]:
    mods = []
    for pkg, path in CORE_PACKAGES.items():
        mods.append(pkg)
        mods += [f"{pkg}.{m.name}" for m in pkgutil.iter_modules([str(path)])]
    return mods


@pytest.mark.unit
def test_core_has_modules() -> None:
    # Guard against the next test passing vacuously on an empty core.
    assert len(_core_modules()) >= 6


@pytest.mark.unit
def test_core_imports_without_rclpy() -> None:
    mods = _core_modules()
    code = (
        "import sys, importlib\n"
        "sys.modules['rclpy'] = None  # any import of rclpy now raises ImportError\n"
        f"for m in {mods!r}: importlib.import_module(m)\n"
        "roots = ('rclpy', 'rosidl_runtime_py')\n"
        "loaded = [k for k, v in sys.modules.items() if v is not None]\n"
        "bad = sorted(k for k in loaded if k.split('.')[0] in roots)\n"
        "print('LOADED', bad)\n"
    )
    src = [str(ROOT / "src/coop_stewart_sim"), str(ROOT / "src/coop_stewart_control")]
    env = {"PYTHONPATH": ":".join(src), "PATH": "/usr/bin:/bin"}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert "LOADED []" in out.stdout, out.stdout


# --------------------------------------------------------------------------------------------
# imports run one way
# --------------------------------------------------------------------------------------------
def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def imported_modules(source: str, module: str) -> list[tuple[int, str]]:
    """``(line, absolute module name)`` of every import the code of ``module`` runs.

    Counts ``import x``, ``from x import y`` (relative ones resolved against ``module``, whose
    package is ``module`` minus its last part, or ``module`` itself for an ``__init__``) and
    ``importlib.import_module("x")`` / ``__import__("x")`` with a literal name, anywhere in the
    file (functions included); skips what is imported under ``if TYPE_CHECKING:`` only.
    """
    package = module.rsplit(".", 1)[0] if not module.endswith(".__init__") else module[:-9]
    found: list[tuple[int, str]] = []

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            found.extend((node.lineno, a.name) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1])
                name = f"{base}.{node.module}" if node.module else base
            else:
                name = node.module or ""
            found.append((node.lineno, name))
            found.extend((node.lineno, f"{name}.{a.name}") for a in node.names)
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant):
            f = node.func
            fname = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
            if fname in ("import_module", "__import__") and isinstance(node.args[0].value, str):
                found.append((node.lineno, node.args[0].value))
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(ast.parse(source))
    return found


def _modules_under(root: Path, package: str) -> list[tuple[Path, str]]:
    out = []
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root).with_suffix("")
        out.append((path, ".".join((package, *rel.parts))))
    return out


def _violations(root: Path, package: str, forbidden: str) -> list[str]:
    bad = []
    for path, module in _modules_under(root, package):
        for line, name in imported_modules(path.read_text(), module):
            if name == forbidden or name.startswith(forbidden + "."):
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {name}")
    return bad


@pytest.mark.unit
def test_import_scan_finds_what_it_looks_for() -> None:
    # The scans below must be able to fail: every form of import they claim to see is seen.
    code = (
        "import coop_stewart_control.build as b\n"
        "from coop_stewart_control.core import controllers\n"
        "def f():\n"
        "    from coop_stewart_control import build\n"
        "    importlib.import_module('coop_stewart_control.core')\n"
        "from ..runtime import faults\n"
        "from . import _kernels\n"
        "if TYPE_CHECKING:\n"
        "    from ..runtime.monitors import Level\n"
    )
    names = [n for _, n in imported_modules(code, "coop_stewart_sim.model.plant")]
    control = {n for n in names if n.startswith("coop_stewart_control")}
    assert control == {
        "coop_stewart_control.build",
        "coop_stewart_control.core",
        "coop_stewart_control.core.controllers",
        "coop_stewart_control",
    }, names
    assert "coop_stewart_sim.runtime.faults" in names
    assert "coop_stewart_sim.model._kernels" in names
    assert "coop_stewart_sim.runtime.monitors" not in names  # typing only
    pkg = [n for _, n in imported_modules("from .model import so3\n", "coop_stewart_sim.__init__")]
    assert pkg == ["coop_stewart_sim.model", "coop_stewart_sim.model.so3"]


@pytest.mark.unit
def test_sim_package_never_imports_control_package() -> None:
    modules = _modules_under(SIM, "coop_stewart_sim")
    assert len(modules) >= 20  # the scan covers the package, not an empty folder
    bad = _violations(SIM, "coop_stewart_sim", "coop_stewart_control")
    assert not bad, "the sim package imports the control package:\n" + "\n".join(bad)


@pytest.mark.unit
def test_physics_never_imports_runtime() -> None:
    bad = _violations(SIM / "model", "coop_stewart_sim.model", "coop_stewart_sim.runtime")
    assert not bad, "model/ (physics only) imports the runtime layer:\n" + "\n".join(bad)


@pytest.mark.unit
def test_sim_modules_import_with_control_package_absent() -> None:
    # Every module of the sim package, nodes included, imported in a fresh interpreter in which
    # ``import coop_stewart_control`` raises: none needs it, and none loaded it.
    modules = [m for _, m in _modules_under(SIM, "coop_stewart_sim")]
    modules = [m[: -len(".__init__")] if m.endswith(".__init__") else m for m in modules]
    code = (
        "import sys, importlib\n"
        "sys.modules['coop_stewart_control'] = None  # any import of it now raises ImportError\n"
        f"for m in {modules!r}: importlib.import_module(m)\n"
        "bad = sorted(k for k, v in sys.modules.items()\n"
        "             if v is not None and k.split('.')[0] == 'coop_stewart_control')\n"
        f"print('IMPORTED', {len(modules)}, 'CONTROL', bad)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=dict(os.environ),
        timeout=120, cwd=ROOT,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    assert f"IMPORTED {len(modules)} CONTROL []" in out.stdout, out.stdout


# --------------------------------------------------------------------------------------------
# package.xml declares what is imported
# --------------------------------------------------------------------------------------------
#: rosdep keys of the non-ROS Python modules the packages import.
ROSDEP_KEYS = {
    "numpy": "python3-numpy",
    "numba": "python3-numba",
    "pydantic": "python3-pydantic",
    "yaml": "python3-yaml",
    "scipy": "python3-scipy",
}


def _third_party_imports(root: Path, package: str) -> dict[str, str]:
    """Top-level module -> first place it is imported, for modules outside stdlib and
    ``package``."""
    seen: dict[str, str] = {}
    for path, module in _modules_under(root, package):
        for line, name in imported_modules(path.read_text(), module):
            top = name.split(".")[0]
            if top in sys.stdlib_module_names or top in (package, "__future__"):
                continue
            seen.setdefault(top, f"{path.relative_to(ROOT)}:{line}")
    return seen


@pytest.mark.unit
@pytest.mark.parametrize(
    ("package", "root"), [("coop_stewart_sim", SIM), ("coop_stewart_control", CONTROL)]
)
def test_package_xml_declares_exactly_the_imports(package: str, root: Path) -> None:
    xml = ET.parse(root.parent / "package.xml").getroot()
    declared = {e.text for e in xml.iter("exec_depend")}
    imported = _third_party_imports(root, package)
    unknown = sorted(
        f"{top} ({where})"
        for top, where in imported.items()
        if top not in ROSDEP_KEYS and not (root.parents[1] / top).is_dir()
        and not top.endswith(("_msgs", "_interfaces")) and top != "rclpy"
    )  # fmt: skip
    assert not unknown, f"imports with no known package name: {unknown}"
    needed = {ROSDEP_KEYS.get(top, top): where for top, where in imported.items()}
    missing = sorted(f"{key} (imported at {where})" for key, where in needed.items()
                     if key not in declared)  # fmt: skip
    extra = sorted(declared - set(needed))
    assert not missing, f"{package}/package.xml lacks exec_depend for {missing}"
    assert not extra, f"{package}/package.xml declares {extra}, which no module imports"
