"""The package layering of docs/architecture.md, checked on every import in src/.

rfl_plant_sim <- rfl_reference <- rfl_inverse_controller <- rfl_msgs_tools: a package imports
only from itself and from the packages before it, and its package.xml declares each project
package it imports. Imports inside functions count too: a lazy import is still a dependency.

Each third-party module a package imports (setup.py and launch/*.py included) maps to a rosdep
key in IMPORT_TO_ROSDEP, and that key is a dependency in the package's package.xml, so that
``rosdep install --from-paths src -y --ignore-src`` installs everything the nodes and the rfl
command import. Imports under ``if TYPE_CHECKING:`` do not count.
"""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Iterator
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
LAYERS = ("rfl_plant_sim", "rfl_reference", "rfl_inverse_controller", "rfl_msgs_tools")

#: Top-level import name -> rosdep key (ros/rosdistro, rosdep/python.yaml; ROS packages are
#: their own key). None: rosdistro has no key for it, so rosdep cannot install it; it must be
#: installed with pip (requirements.txt pins it).
IMPORT_TO_ROSDEP: dict[str, str | None] = {
    # ROS 2 packages
    "ament_index_python": "ament_index_python",
    "builtin_interfaces": "builtin_interfaces",
    "diagnostic_msgs": "diagnostic_msgs",
    "launch": "launch",
    "launch_ros": "launch_ros",
    "lifecycle_msgs": "lifecycle_msgs",
    "rcl_interfaces": "rcl_interfaces",
    "rclpy": "rclpy",
    "rosgraph_msgs": "rosgraph_msgs",
    "sensor_msgs": "sensor_msgs",
    "std_msgs": "std_msgs",
    # system packages (Debian/Ubuntu)
    "matplotlib": "python3-matplotlib",
    "google": "python3-protobuf",  # google.protobuf
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "setuptools": "python3-setuptools",
    "torch": "python3-torch",
    "tqdm": "python3-tqdm",
    "yaml": "python3-yaml",
    # pip-backed keys
    "control": "python-control-pip",
    "mcap_ros2": "mcap-ros2-support",
    "onnxruntime": "python3-onnxruntime-pip",
    "rosbags": "python3-rosbags-pip",
    # no rosdep key: install with pip (requirements.txt pins it)
    "dask": None,
    "distributed": None,
    "foxglove": None,
    "mcap": None,
    "onnx": None,
}

#: package.xml tags whose keys rosdep installs for the running package ...
RUN_DEPENDS = ("exec_depend", "depend")
#: ... and for building it (what setup.py imports).
BUILD_DEPENDS = ("buildtool_depend", "build_depend", "depend")


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _import_nodes(
    nodes: Iterable[ast.AST], *, type_checking: bool
) -> Iterator[ast.Import | ast.ImportFrom]:
    """Every import in or under ``nodes``; the bodies of ``if TYPE_CHECKING:`` only if asked."""
    for node in nodes:
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        elif isinstance(node, ast.If) and not type_checking and _is_type_checking(node.test):
            yield from _import_nodes(node.orelse, type_checking=type_checking)
        else:
            yield from _import_nodes(ast.iter_child_nodes(node), type_checking=type_checking)


def _imports(path: Path, *, type_checking: bool = True) -> list[tuple[int, str]]:
    """(line, top-level name) for every absolute import in ``path`` but ``__future__``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    found = []
    for node in _import_nodes([tree], type_checking=type_checking):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        found += [(node.lineno, n.split(".")[0]) for n in names if n != "__future__"]
    return found


def _project_imports(path: Path) -> list[tuple[int, str]]:
    """(line, top-level project package) for every import of a project package in ``path``."""
    return [(line, name) for line, name in _imports(path) if name in LAYERS]


def _third_party_imports(path: Path) -> list[tuple[int, str]]:
    """(line, top-level name) for every run-time import of a third-party module in ``path``."""
    return [
        (line, name)
        for line, name in _imports(path, type_checking=False)
        if name not in LAYERS and name not in sys.stdlib_module_names
    ]


def _sources(package: str) -> list[Path]:
    return sorted(p for p in (SRC / package).rglob("*.py") if "__pycache__" not in p.parts)


def _is_test(path: Path) -> bool:
    return (
        bool({"test", "tests"} & set(path.parts))
        or path.name.startswith("test_")
        or path.name == "conftest.py"
    )


def _depends(package: str, tags: Iterable[str] = RUN_DEPENDS) -> set[str]:
    root = ET.parse(SRC / package / "package.xml").getroot()
    return {e.text.strip() for e in root if e.tag in tuple(tags) and e.text}


def _exec_depends(package: str) -> set[str]:
    return _depends(package, RUN_DEPENDS)


def _where(path: Path) -> Path:
    return path.relative_to(SRC) if path.is_relative_to(SRC) else path


def _dependency_problems(package: str, paths: Iterable[Path]) -> list[str]:
    """Each third-party import in ``paths`` without a rosdep key, or whose key ``package``
    does not declare (setup.py: as a build dependency; anything else: as an exec_depend).
    """
    declared = {"run": _depends(package, RUN_DEPENDS), "build": _depends(package, BUILD_DEPENDS)}
    problems = []
    for path in paths:
        if _is_test(path):
            continue
        kind = "build" if path.name == "setup.py" else "run"
        for line, name in _third_party_imports(path):
            if name not in IMPORT_TO_ROSDEP:
                problems.append(
                    f"{_where(path)}:{line} imports {name}, which IMPORT_TO_ROSDEP lacks "
                    "(add its rosdep key from ros/rosdistro rosdep/*.yaml, or None)"
                )
                continue
            key = IMPORT_TO_ROSDEP[name]
            if key is not None and key not in declared[kind]:
                tag = "buildtool_depend" if kind == "build" else "exec_depend"
                problems.append(
                    f"{_where(path)}:{line} imports {name}, but {package}/package.xml lacks "
                    f"<{tag}>{key}</{tag}>"
                )
    return problems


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


@pytest.mark.parametrize("package", LAYERS)
def test_package_xml_declares_the_rosdep_key_of_every_third_party_import(package: str) -> None:
    problems = _dependency_problems(package, _sources(package))
    assert not problems, "undeclared third-party imports:\n" + "\n".join(problems)


#: The layers inside each package, lowest first: a folder or top-level module of the package
#: imports (lazily too) only from itself and from those before it. Its ``__init__`` and
#: ``__main__`` and the launch files are outside the order.
INNER_LAYERS: dict[str, tuple[str, ...]] = {
    "rfl_plant_sim": ("common", "plant", "plant_node"),
    "rfl_reference": ("scenarios", "tracking", "reference_node"),
    "rfl_inverse_controller": ("policy", "loop", "training", "design", "controller_node"),
    "rfl_msgs_tools": ("bag", "graph_events", "recorder_node", "player_node", "live",
                       "live_view_node", "hil", "scale", "analysis", "present", "commission",
                       "campaign", "bench", "api", "cli"),
}


def _inner_part(path: Path, package: str, src: Path = SRC) -> str | None:
    """The folder or top-level module of ``package`` that ``path`` belongs to; None for the
    package's own ``__init__``/``__main__``, setup.py and launch files.
    """
    root = src / package / package
    if not path.is_relative_to(root):
        return None
    first = path.relative_to(root).parts[0].removesuffix(".py")
    return None if first in ("__init__", "__main__") else first


def _inner_imports(path: Path, package: str) -> list[tuple[int, str]]:
    """(line, folder or top-level module of ``package``) for each import of ``package`` in
    ``path`` (lazy ones too), ``from package import x`` counted as ``x``.
    """
    tree = ast.parse(path.read_text(), filename=str(path))
    found = []
    for node in _import_nodes([tree], type_checking=True):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif node.level == 0 and node.module == package:
            names = [f"{package}.{alias.name}" for alias in node.names]
        elif node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        found += [(node.lineno, n.split(".")[1]) for n in names
                  if n.split(".")[0] == package and n.count(".") >= 1]
    return found


def _inner_problems(package: str, paths: Iterable[Path], src: Path = SRC) -> list[str]:
    """Each import in ``paths`` (under ``src``) that points up the order of INNER_LAYERS."""
    order = INNER_LAYERS[package]
    problems = []
    for path in paths:
        part = _inner_part(path, package, src)
        if part is None:
            continue
        if part not in order:
            problems.append(f"{path.relative_to(src)}: {part} has no place in "
                            f"INNER_LAYERS[{package!r}]")
            continue
        for line, target in _inner_imports(path, package):
            if target != part and (target not in order
                                   or order.index(target) > order.index(part)):
                problems.append(f"{path.relative_to(src)}:{line} ({part}) imports {target}")
    return problems


@pytest.mark.parametrize("package", LAYERS)
def test_imports_inside_a_package_point_down_its_layers(package: str) -> None:
    """The shared layer (``rfl_plant_sim.common``) imports nothing else of its package, the
    numerical cores import no node, and the ``rfl`` command is on top of everything.
    """
    problems = _inner_problems(package, _sources(package))
    assert not problems, "imports against INNER_LAYERS:\n" + "\n".join(problems)


def test_the_inner_check_sees_an_upward_import(tmp_path: Path) -> None:
    root = tmp_path / "rfl_plant_sim" / "rfl_plant_sim"
    (root / "common").mkdir(parents=True)
    bad = root / "common" / "x.py"
    bad.write_text("def f():\n    from rfl_plant_sim.plant import batch\n"
                   "from rfl_plant_sim import plant_node\nfrom rfl_plant_sim.common import y\n")
    stray = root / "extra.py"
    stray.write_text("")
    assert _inner_problems("rfl_plant_sim", [bad, stray], tmp_path) == [
        "rfl_plant_sim/rfl_plant_sim/common/x.py:2 (common) imports plant",
        "rfl_plant_sim/rfl_plant_sim/common/x.py:3 (common) imports plant_node",
        "rfl_plant_sim/rfl_plant_sim/extra.py: extra has no place in "
        "INNER_LAYERS['rfl_plant_sim']",
    ]


def test_the_check_sees_an_upward_import(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from rfl_msgs_tools.bag import io\n")
    assert _project_imports(bad) == [(2, "rfl_msgs_tools")]


def test_the_check_sees_a_missing_rosdep_key(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("import os\n\ndef f():\n    import not_a_known_dependency.sub\n")
    assert _dependency_problems("rfl_plant_sim", [bad]) == [
        f"{bad}:4 imports not_a_known_dependency, which IMPORT_TO_ROSDEP lacks "
        "(add its rosdep key from ros/rosdistro rosdep/*.yaml, or None)"
    ]


def test_the_check_sees_an_undeclared_rosdep_key(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("from torch import nn\n")
    assert _dependency_problems("rfl_plant_sim", [bad]) == [
        f"{bad}:1 imports torch, but rfl_plant_sim/package.xml lacks "
        "<exec_depend>python3-torch</exec_depend>"
    ]


def test_type_checking_imports_do_not_count(tmp_path: Path) -> None:
    typed = tmp_path / "typed.py"
    typed.write_text(
        "from __future__ import annotations\n"
        "import typing\n"
        "if typing.TYPE_CHECKING:\n"
        "    import torch\n"
        "else:\n"
        "    import tqdm\n"
    )
    assert _third_party_imports(typed) == [(6, "tqdm")]


def _module_name(path: Path, root: Path) -> str:
    """``rfl_plant_sim.common.errors`` for ``ROOT/rfl_plant_sim/rfl_plant_sim/common/errors.py``."""
    parts = path.relative_to(root).with_suffix("").parts[1:]  # below the package folder
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _module_level_imports(path: Path, modules: set[str]) -> set[str]:
    """The project modules ``path`` imports as it loads: its top-level statements (``if`` and
    ``try`` blocks included, ``if TYPE_CHECKING:`` not), each ``from a.b import c`` taken as
    the module ``a.b.c`` where that is one, else ``a.b``.
    """
    tree = ast.parse(path.read_text(), filename=str(path))
    found: set[str] = set()

    def visit(body: Iterable[ast.stmt]) -> None:
        for node in body:
            if isinstance(node, ast.Import):
                found.update(a.name for a in node.names if a.name in modules)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                for alias in node.names:
                    full = f"{node.module}.{alias.name}"
                    found.add(full if full in modules else node.module)
            elif isinstance(node, ast.If):
                if not _is_type_checking(node.test):
                    visit(node.body)
                visit(node.orelse)
            elif isinstance(node, ast.Try):
                for block in (node.body, node.orelse, node.finalbody,
                              *(h.body for h in node.handlers)):
                    visit(block)

    visit(tree.body)
    return found & modules


def _import_circles(paths: Iterable[Path], root: Path = SRC) -> list[list[str]]:
    """The circles among the modules of ``paths`` under ``root`` (Tarjan's strongly connected
    components of more than one module, or a module importing itself), each sorted.
    """
    paths = [p for p in paths if not _is_test(p) and p.parent.name != "launch"
             and p.name != "setup.py"]
    modules = {_module_name(p, root) for p in paths}
    graph = {_module_name(p, root): _module_level_imports(p, modules) for p in paths}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles = []

    def connect(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        for other in graph[node]:
            if other not in index:
                connect(other)
                low[node] = min(low[node], low[other])
            elif other in stack:
                low[node] = min(low[node], index[other])
        if low[node] == index[node]:
            component = []
            while True:
                top = stack.pop()
                component.append(top)
                if top == node:
                    break
            if len(component) > 1 or node in graph[node]:
                circles.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            connect(node)
    return circles


def test_no_import_circle_at_module_level() -> None:
    """A module never needs, as it loads, a module that needs it back (a lazy import inside a
    function may: it runs once both are loaded).
    """
    circles = _import_circles(p for package in LAYERS for p in _sources(package))
    assert not circles, "import circles:\n" + "\n".join(" <-> ".join(c) for c in circles)


def test_the_check_sees_an_import_circle(tmp_path: Path) -> None:
    package = tmp_path / "pkg" / "pkg"
    package.mkdir(parents=True)
    (package / "__init__.py").write_text("")
    (package / "a.py").write_text("from pkg.b import thing\n")
    (package / "b.py").write_text("import os\nif os:\n    from pkg import a\n")
    (package / "c.py").write_text("def f():\n    from pkg import a\n")  # lazy: no circle
    assert _import_circles(sorted(package.glob("*.py")), tmp_path) == [["pkg.a", "pkg.b"]]
