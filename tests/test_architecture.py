"""The package layering of docs/architecture.md, checked on every import in src/.

rfl_plant_sim <- rfl_reference <- rfl_inverse_controller <- rfl_msgs_tools: a package imports
only from itself and from the packages before it, and its package.xml declares each project
package it imports. Imports inside functions count too: a lazy import is still a dependency.
"""

from __future__ import annotations

import ast
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
LAYERS = ("rfl_plant_sim", "rfl_reference", "rfl_inverse_controller", "rfl_msgs_tools")


def _project_imports(path: Path) -> list[tuple[int, str]]:
    """(line, top-level project package) for every import of a project package in ``path``."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        found += [(node.lineno, n.split(".")[0]) for n in names if n.split(".")[0] in LAYERS]
    return found


def _sources(package: str) -> list[Path]:
    return sorted(p for p in (SRC / package).rglob("*.py") if "__pycache__" not in p.parts)


def _exec_depends(package: str) -> set[str]:
    root = ET.parse(SRC / package / "package.xml").getroot()
    return {e.text.strip() for e in root if e.tag in ("exec_depend", "depend") and e.text}


@pytest.mark.parametrize("package", LAYERS)
def test_imports_point_down_the_layers(package: str) -> None:
    allowed = set(LAYERS[: LAYERS.index(package) + 1])
    upward = [
        f"{path.relative_to(SRC)}:{line} imports {target}"
        for path in _sources(package)
        for line, target in _project_imports(path)
        if target not in allowed
    ]
    assert not upward, "upward imports:\n" + "\n".join(upward)


@pytest.mark.parametrize("package", LAYERS)
def test_package_xml_declares_every_project_package_it_imports(package: str) -> None:
    imported = {t for p in _sources(package) for _, t in _project_imports(p)} - {package}
    missing = imported - _exec_depends(package)
    assert not missing, f"{package}/package.xml lacks exec_depend on {sorted(missing)}"


def test_the_check_sees_an_upward_import(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from rfl_msgs_tools.bag import io\n")
    assert _project_imports(bad) == [(2, "rfl_msgs_tools")]
