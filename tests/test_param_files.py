"""The shipped parameter YAMLs load into the real nodes and hold exactly their defaults.

Each file is passed as ``--ros-args --params-file`` to a node built in its own rclpy context,
and the node's parameters are compared with those of a node built without the file. Also checks
that every declared parameter is in the file (so the file documents all of them) and that the
launch files compile.
"""

from __future__ import annotations

import py_compile
import shutil
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "src"
PARAM_FILES = {
    "rfl_plant_sim/config/plant_params.yaml": ("rfl_plant",),
    "rfl_reference/config/reference_params.yaml": ("rfl_reference",),
    "rfl_inverse_controller/config/controller_params.yaml": ("rfl_controller",),
    "rfl_msgs_tools/config/recorder_params.yaml": ("rfl_recorder",),
    "rfl_msgs_tools/config/hil_params.yaml": (
        "rfl_plant",
        "rfl_reference",
        "rfl_controller",
        "rfl_recorder",
        "rfl_player",
    ),
}
LAUNCH_FILES = (
    "rfl_plant_sim/launch/plant.launch.py",
    "rfl_msgs_tools/launch/hil.launch.py",
)
#: Declared by rclpy itself; a file may set them but need not.
BUILT_IN = {"use_sim_time", "start_type_description_service"}


def _node_class(name: str) -> type:
    if name == "rfl_plant":
        from rfl_plant_sim.plant_node import PlantNode

        return PlantNode
    if name == "rfl_reference":
        from rfl_reference.reference_node import ReferenceNode

        return ReferenceNode
    if name == "rfl_controller":
        from rfl_inverse_controller.controller_node import ControllerNode

        return ControllerNode
    if name == "rfl_recorder":
        from rfl_msgs_tools.recorder_node import RecorderNode

        return RecorderNode
    from rfl_msgs_tools.player_node import PlayerNode

    return PlayerNode


def _plain(value: object) -> object:
    """Parameter values as YAML would hold them (arrays as lists)."""
    if isinstance(value, (str, bytes, bool, int, float)) or value is None:
        return value
    return list(value)  # type: ignore[call-overload]


def _parameters(name: str, args: list[str] | None, bag: Path) -> dict:
    """Build node ``name`` with ``args`` in a fresh context and return its parameter values.

    Runs in the test's working directory, where the recorder creates (and here deletes) its
    default bag ``rfl_bag``.
    """
    import rclpy
    from rclpy.parameter import Parameter

    # The player's default bag "" names no bag, so it gets a real one.
    overrides = [Parameter("bag", value=str(bag))] if name == "rfl_player" else None
    context = rclpy.Context()
    rclpy.init(context=context, args=args)
    node = None
    try:
        node = _node_class(name)(context=context, parameter_overrides=overrides)
        return {p: _plain(node.get_parameter(p).value) for p in node._parameters}
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if callable(close):
                close()
            node.destroy_node()
        rclpy.try_shutdown(context=context)
        shutil.rmtree("rfl_bag", ignore_errors=True)


@pytest.fixture(scope="module")
def tiny_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Write a one-message bag for the player."""
    from rfl_msgs_tools.bag.io import _typestore, write_messages

    float64 = _typestore().types["std_msgs/msg/Float64"]
    path = tmp_path_factory.mktemp("bag") / "tiny"
    return write_messages(path, [("/rfl/voltage", 1, float64(data=1.0))])


@pytest.mark.parametrize(
    ("rel", "node"), [(rel, node) for rel, nodes in PARAM_FILES.items() for node in nodes]
)
def test_param_file_holds_the_node_defaults(
    rel: str, node: str, tiny_bag: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Loading the file changes no parameter, and every declared parameter is in it."""
    monkeypatch.chdir(tmp_path)
    path = SRC / rel
    in_file = yaml.safe_load(path.read_text())[node]["ros__parameters"]
    defaults = _parameters(node, None, tiny_bag)
    loaded = _parameters(node, ["--ros-args", "--params-file", str(path)], tiny_bag)
    assert set(defaults) - BUILT_IN <= set(in_file), "parameters missing from the file"
    assert set(in_file) <= set(defaults), "the file sets parameters the node does not declare"
    for key, value in in_file.items():
        if (node, key) != ("rfl_player", "bag"):  # overridden above
            assert loaded[key] == value and type(loaded[key]) is type(value), key
    assert loaded == defaults


@pytest.mark.parametrize("rel", LAUNCH_FILES)
def test_launch_file_compiles(rel: str, tmp_path: Path) -> None:
    """launch/launch_ros are not installed here, so only the syntax can be checked."""
    py_compile.compile(str(SRC / rel), cfile=str(tmp_path / "launch.pyc"), doraise=True)
