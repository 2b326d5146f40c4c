"""The parameters each node of the ``rfl hil`` graph gets: the user's file, checked, then
the settings ``rfl hil`` itself gives (docs/conventions.md, Parameters).

A ROS 2 parameter file (``--params``) may name the graph's four nodes or ``/**`` (all of them),
and only parameters those nodes declare (their ``PARAMETERS`` tables, plus the ones rclpy
declares on every node such as ``use_sim_time``): ROS 2 would ignore a misspelt name silently.
Per node the values merge as ``/**`` entries, then the node's own entries, then what
``rfl hil`` sets for the run (:func:`node_settings`).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rfl_plant_sim.common.parameters import check_parameter_file, read_parameter_file

__all__ = [
    "ALL_NODES",
    "CONTROLLER",
    "GRAPH_NODES",
    "LIVE_VIEW",
    "PLANT",
    "RECORDER",
    "REFERENCE",
    "graph_parameter_names",
    "node_settings",
    "parameter_overrides",
    "read_node_parameters",
]

RECORDER = "rfl_recorder"
REFERENCE = "rfl_reference"
CONTROLLER = "rfl_controller"
PLANT = "rfl_plant"
#: The live view (``rfl hil --live``): next to the graph, not one of its nodes.
LIVE_VIEW = "rfl_live_view"
#: The graph's nodes, in the order ``rfl hil`` builds them.
GRAPH_NODES = (RECORDER, REFERENCE, CONTROLLER, PLANT)
#: The parameter-file entry for every node (``/**``; read without its slash).
ALL_NODES = "**"

NodeFiles = dict[str, dict[str, Any]]


def graph_parameter_names() -> dict[str, set[str]]:
    """``{node: names of the parameters it declares}`` for the graph's nodes.

    The node tables plus the parameters rclpy declares on every node.
    """
    from rclpy.time_source import USE_SIM_TIME_NAME
    from rclpy.type_description_service import START_TYPE_DESCRIPTION_SERVICE_PARAM

    from rfl_inverse_controller.controller_node import PARAMETERS as CONTROLLER_PARAMETERS
    from rfl_msgs_tools.recorder_node import PARAMETERS as RECORDER_PARAMETERS
    from rfl_plant_sim.plant_node.parameters import PARAMETERS as PLANT_PARAMETERS
    from rfl_reference.reference_node import PARAMETERS as REFERENCE_PARAMETERS

    built_in = {USE_SIM_TIME_NAME, START_TYPE_DESCRIPTION_SERVICE_PARAM}
    tables = {
        RECORDER: RECORDER_PARAMETERS,
        REFERENCE: REFERENCE_PARAMETERS,
        CONTROLLER: CONTROLLER_PARAMETERS,
        PLANT: PLANT_PARAMETERS,
    }
    return {node: {spec.name for spec in table} | built_in for node, table in tables.items()}


def read_node_parameters(path: str | Path | None) -> NodeFiles:
    """Read and check a user's parameter file; ``{}`` when there is none.

    Returns
    -------
    dict
        ``{node: {parameter: value}}``, ``**`` for the ``/**`` entry.

    Raises
    ------
    ParameterError
        The file is missing or malformed, or names a node outside the graph or a parameter
        its node does not declare.
    """
    if path is None:
        return {}
    files = read_parameter_file(path)
    check_parameter_file(path, files, graph_parameter_names())
    return files


def node_settings(node: str, settings: Mapping[str, Any], files: NodeFiles) -> dict[str, Any]:
    """The parameters of ``node``: the file's ``/**`` entries, its own, then ``settings``."""
    return {**files.get(ALL_NODES, {}), **files.get(node, {}), **settings}


def parameter_overrides(node: str, settings: Mapping[str, Any], files: NodeFiles) -> list[Any]:
    """:func:`node_settings` as rclpy ``Parameter`` overrides for a node built in-process."""
    from rclpy.parameter import Parameter

    return [Parameter(k, value=v) for k, v in node_settings(node, settings, files).items()]
