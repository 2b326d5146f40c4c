"""The shipped parameter YAMLs are rendered from the nodes' tables, load into the real nodes and
hold exactly their defaults.

Each file must equal :func:`rfl_plant_sim.common.parameters.render_parameter_file` of its nodes'
``PARAMETERS`` tables (``python tests/test_param_files.py --write`` regenerates them). Each file
is also passed as ``--ros-args --params-file`` to a node built in its own rclpy context, and the
node's parameters are compared with those of a node built without the file. Also checks that
every declared parameter is in the file (so the file documents all of them) and that the launch
files compile.
"""

from __future__ import annotations

import argparse
import py_compile
import shutil
import sys
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "src"
#: How to regenerate the files, written into every header.
GENERATED = (
    "Generated from the nodes' PARAMETERS tables (docs/conventions.md, Parameters): edit the\n"
    "tables, then run `python tests/test_param_files.py --write` in the source tree."
)
DEFAULTS_NOTE = "Every value below is the node's own default, so loading this file changes nothing."
PARAM_FILES = {
    "rfl_plant_sim/config/plant_params.yaml": (
        ("rfl_plant",),
        "Parameters of plant_node (rfl_plant_sim): the simulated Quanser rotary flexible link.\n"
        f"{DEFAULTS_NOTE}\n"
        "Use:  ros2 run rfl_plant_sim plant_node --ros-args --params-file plant_params.yaml\n"
        "  or  ros2 launch rfl_plant_sim plant.launch.py params_file:=plant_params.yaml\n"
        f"{GENERATED}",
    ),
    "rfl_reference/config/reference_params.yaml": (
        ("rfl_reference",),
        "Parameters of reference_node (rfl_reference): publishes theta_ref on /rfl/reference.\n"
        f"{DEFAULTS_NOTE}\n"
        "Use:  ros2 run rfl_reference reference_node --ros-args --params-file "
        "reference_params.yaml\n"
        f"{GENERATED}",
    ),
    "rfl_inverse_controller/config/controller_params.yaml": (
        ("rfl_controller",),
        "Parameters of controller_node (rfl_inverse_controller): runs one exported controller\n"
        "(NAME.onnx + NAME.json sidecar) and publishes /rfl/voltage (V) once per plant sample.\n"
        f"{DEFAULTS_NOTE}\n"
        "Use:  ros2 run rfl_inverse_controller controller_node --ros-args --params-file "
        "controller_params.yaml\n"
        f"{GENERATED}",
    ),
    "rfl_msgs_tools/config/recorder_params.yaml": (
        ("rfl_recorder",),
        "Parameters of recorder_node (rfl_msgs_tools): records RFL topics into a rosbag2 (MCAP) "
        "folder.\n"
        f"{DEFAULTS_NOTE}\n"
        "Use:  ros2 run rfl_msgs_tools recorder_node --ros-args --params-file "
        "recorder_params.yaml\n"
        f"{GENERATED}",
    ),
    "rfl_msgs_tools/config/player_params.yaml": (
        ("rfl_player",),
        "Parameters of player_node (rfl_msgs_tools): replays a recorded bag onto the graph, as\n"
        "ros2 bag play does. bag is required: set it here or with -p bag:=BAG_FOLDER.\n"
        f"{DEFAULTS_NOTE}\n"
        "Use:  ros2 run rfl_msgs_tools player_node --ros-args --params-file player_params.yaml "
        "-p bag:=my_bag\n"
        f"{GENERATED}",
    ),
    "rfl_msgs_tools/config/live_view_params.yaml": (
        ("rfl_live_view",),
        "Parameters of live_view_node (rfl_msgs_tools): streams a running bench to Foxglove\n"
        "(docs/live_view.md).\n"
        f"{DEFAULTS_NOTE}\n"
        "Use:  ros2 run rfl_msgs_tools live_view_node --ros-args --params-file "
        "live_view_params.yaml\n"
        f"{GENERATED}",
    ),
    "rfl_msgs_tools/config/hil_params.yaml": (
        ("rfl_plant", "rfl_reference", "rfl_controller", "rfl_recorder", "rfl_player"),
        "Parameters of every RFL-HIL node in one ROS 2 parameter file (standard form:\n"
        "node_name: {ros__parameters: {...}}). Every value below is the node's own default, so "
        "loading\n"
        "this file changes nothing; edit a copy and pass it on.\n"
        "  ros2 launch rfl_msgs_tools hil.launch.py params_file:=my_hil_params.yaml\n"
        "  rfl hil --params my_hil_params.yaml ...\n"
        "Both hil.launch.py and `rfl hil` set these themselves, overriding this file: mode (all "
        "nodes),\n"
        "controller, scenario, preview_s, duration_s, and the recorder's output, lockstep and\n"
        "use_sim_time. hil.launch.py also sets min_subscribers 2 in lockstep; `rfl hil` also "
        "sets\n"
        "model_file and autostart (plant), dt_s (reference, controller), scenarios_file and\n"
        "compression. Keep dt_s of rfl_reference and rfl_controller equal to the plant model's "
        "dt.\n"
        "rfl hil's loop options (--executor, --tick, --qos, --backend, --rt-priority) set the\n"
        "parameters they name when given; in lockstep it sets the recorder's clock_source to "
        "clock_topic\n"
        "(use_sim_time false). --profile and --profile-seed set the plant's profile and "
        "profile_seed.\n"
        f"{GENERATED}",
    ),
}
LAUNCH_FILES = (
    "rfl_plant_sim/launch/plant.launch.py",
    "rfl_msgs_tools/launch/hil.launch.py",
)
#: Declared by rclpy itself; a file may set them but need not.
BUILT_IN = {"use_sim_time", "start_type_description_service"}
#: Units of parameters that must declare as doubles (so ``-p name:=1.5`` is accepted).
FLOAT_UNITS = {"s", "V", "Hz", "deg", "rad", "us"}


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
    if name == "rfl_live_view":
        from rfl_msgs_tools.live_view_node import LiveViewNode

        return LiveViewNode
    from rfl_msgs_tools.player_node import PlayerNode

    return PlayerNode


def _table(name: str) -> tuple:
    """The ``PARAMETERS`` table of node ``name``."""
    return sys.modules[_node_class(name).__module__].PARAMETERS  # type: ignore[no-any-return]


def _render(rel: str) -> str:
    """The text file ``rel`` must hold: its nodes' tables rendered under its header."""
    from rfl_plant_sim.common.parameters import render_parameter_file

    nodes, header = PARAM_FILES[rel]
    return render_parameter_file({node: _table(node) for node in nodes}, header)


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
    from rfl_msgs_tools.bag import typestore, write_messages

    float64 = typestore().types["std_msgs/msg/Float64"]
    path = tmp_path_factory.mktemp("bag") / "tiny"
    return write_messages(path, [("/rfl/voltage", 1, float64(data=1.0))])


@pytest.mark.parametrize("rel", PARAM_FILES)
def test_param_file_is_the_rendering_of_the_tables(rel: str) -> None:
    """Run ``python tests/test_param_files.py --write`` after changing a table."""
    assert (SRC / rel).read_text() == _render(rel)


@pytest.mark.parametrize("node", PARAM_FILES["rfl_msgs_tools/config/hil_params.yaml"][0])
def test_unit_parameters_declare_as_doubles(node: str) -> None:
    """A parameter with a physical unit has a float default, so ``-p x:=1.5`` is accepted."""
    for spec in _table(node):
        if spec.unit in FLOAT_UNITS:
            assert type(spec.default) is float, spec.name


@pytest.mark.parametrize(
    ("rel", "node"), [(rel, node) for rel, (nodes, _) in PARAM_FILES.items() for node in nodes]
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


def main() -> None:
    """``python tests/test_param_files.py --write``: regenerate the shipped parameter files."""
    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("--write", action="store_true", help="write the files (else: check)")
    args = parser.parse_args()
    stale = [rel for rel in PARAM_FILES
             if not (SRC / rel).exists() or (SRC / rel).read_text() != _render(rel)]
    for rel in stale:
        if args.write:
            (SRC / rel).write_text(_render(rel))
        print(f"{'wrote' if args.write else 'stale'}: src/{rel}")
    if stale and not args.write:
        raise SystemExit(1)


if __name__ == "__main__":
    # tests/ holds folders named like the packages: import the packages, not them.
    here = Path(__file__).resolve().parent
    sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != here]
    main()
