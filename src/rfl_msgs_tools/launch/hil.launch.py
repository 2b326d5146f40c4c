"""Launch the whole RFL-HIL graph: plant, reference, controller and recorder, one process each.

    ros2 launch rfl_msgs_tools hil.launch.py
    ros2 launch rfl_msgs_tools hil.launch.py mode:=lockstep controller:=lqr scenario:=step
    ros2 launch rfl_msgs_tools hil.launch.py scenario:=variable_periodic_step bag:=bags/run1

Launch arguments
----------------
mode         realtime | lockstep (default realtime). In lockstep the plant publishes /clock,
             the recorder runs with use_sim_time and transient-local QoS (lockstep: true).
             The controller waits for 2 subscribers of its commands (plant and recorder)
             and the recorder for their publisher (wait_for_commands) before they take
             joint_states, so the plant starts only once the recorder gets the commands.
             In both modes the plant waits for its subscribers before the first sample and
             ends after duration_s (shutdown_when_done), which ends the launch.
controller   shipped controller name or sidecar path (default lqr).
scenario     reference scenario name (default step).
preview_s    reference preview, s; '' (default) = what the controller needs, i.e. its
             sidecar's max_lead samples times the reference's dt_s.
duration_s   plant run length, s; '' (default) = the scenario's length, 0 = unlimited.
             The nodes keep running after the plant stopped: end the launch with Ctrl-C,
             which makes the recorder close the bag.
bag          bag folder to create (default '' = rfl_hil_CONTROLLER_SCENARIO_MODE_YYYYmmdd-HHMMSS
             in the working directory); it must not exist yet.
params_file  ROS 2 parameter YAML for all nodes (default: the package's config/hil_params.yaml,
             which holds the nodes' defaults). The arguments above override it for the
             parameters they set: mode (all nodes), controller, scenario, preview_s,
             duration_s, and the recorder's output, lockstep and use_sim_time; in lockstep
             the plant's min_subscribers is set to 2 (the controller and the recorder).

When any of the four processes exits, the launch shuts the others down.
"""

import os
import tempfile
import time
from pathlib import Path

import yaml
from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from rfl_msgs_tools.hil.node_parameters import (
    CONTROLLER,
    PLANT,
    RECORDER,
    REFERENCE,
    node_settings,
)
from rfl_msgs_tools.hil.options import MODE_LOCKSTEP, MODE_REALTIME, MODES
from rfl_msgs_tools.hil.settings import COMMAND_SUBSCRIBERS, state_subscribers
from rfl_plant_sim.common.parameters import read_parameter_file
from rfl_reference.scenarios import PAPER_SCENARIOS

#: The graph's nodes (names as in the parameter files) and their executables, started in this
#: order.
NODES = {
    RECORDER: ('rfl_msgs_tools', 'recorder_node'),
    REFERENCE: ('rfl_reference', 'reference_node'),
    CONTROLLER: ('rfl_inverse_controller', 'controller_node'),
    PLANT: ('rfl_plant_sim', 'plant_node'),
}
#: The launch arguments besides params_file: name, default value, description.
ARGUMENTS = (
    ('mode', MODE_REALTIME,
     'realtime (wall-clock plant) or lockstep (deterministic, /clock)'),
    ('controller', 'lqr',
     'shipped controller name (lqr, ...) or path to its sidecar .json'),
    ('scenario', PAPER_SCENARIOS[0],
     'reference scenario: ' + ', '.join(PAPER_SCENARIOS)),
    ('preview_s', '',
     "reference preview, s ('' = what the controller's sidecar needs)"),
    ('duration_s', '',
     "plant run length, s ('' = the scenario's length, 0 = unlimited)"),
    ('bag', '',
     "bag folder to create ('' = rfl_hil_CONTROLLER_SCENARIO_MODE_STAMP)"),
)
#: Choices of the launch arguments that have them.
CHOICES = {'mode': MODES}


def _parameters_file(folder, node, params):
    """Write ``params`` as the one parameter file of ``node`` and return its path.

    One file per node, written here rather than passed to launch_ros as a dict, so the launch
    arguments override the params_file (launch_ros writes dicts under ``/**``, which loses
    against the node's own entries in params_file) and values keep their YAML types
    (launch_ros would re-parse strings such as ``""``).
    """
    path = os.path.join(folder, f'{node}.yaml')
    with open(path, 'w', encoding='utf-8') as stream:
        yaml.safe_dump({'/**': {'ros__parameters': params}}, stream, default_flow_style=False)
    return path


def _preview_s(controller, dt_s):
    """Return the preview the controller's sidecar asks for, s."""
    from rfl_inverse_controller.policy.exported import Sidecar, resolve_controller

    sidecar = Sidecar.read(resolve_controller(controller))
    return sidecar.regressor.max_lead * dt_s


def _scenario_duration_s(scenario, scenarios_file):
    """Return the scenario's length, s."""
    from rfl_reference.scenarios import load_scenario

    return float(load_scenario(scenario, scenarios_file or None).duration_s)


def _reference_dt_s(reference):
    """The reference's sample period, s: its parameter, else the reference node's default."""
    from rfl_plant_sim.common.parameters import defaults
    from rfl_reference.reference_node import PARAMETERS

    return float(reference.get('dt_s', defaults(PARAMETERS)['dt_s']))


def _node_actions(folder, node, params):
    """The process of ``node`` with its parameter file, and the shutdown when it exits."""
    package, executable = NODES[node]
    process = Node(
        package=package,
        executable=executable,
        name=node,
        parameters=[_parameters_file(folder, node, params)],
        output='screen',
    )
    on_exit = RegisterEventHandler(
        OnProcessExit(
            target_action=process,
            on_exit=[EmitEvent(event=Shutdown(reason=f'{node} exited'))],
        )
    )
    return [process, on_exit]


def _graph(context):
    """Build the four nodes from the launch arguments' values."""
    def arg(name):
        return LaunchConfiguration(name).perform(context).strip()

    mode = arg('mode')
    if mode not in MODES:
        raise ValueError(f"launch argument mode must be one of {MODES}, got {mode!r}")
    lockstep = mode == MODE_LOCKSTEP
    controller = arg('controller')
    scenario = arg('scenario')
    params_file = arg('params_file')
    files = read_parameter_file(params_file) if params_file else {}
    params = {node: node_settings(node, {}, files) for node in NODES}  # /** entries first

    reference = params[REFERENCE]
    dt_s = _reference_dt_s(reference)
    preview = arg('preview_s')
    preview_s = float(preview) if preview else _preview_s(controller, dt_s)
    duration = arg('duration_s')
    duration_s = (
        float(duration) if duration
        else _scenario_duration_s(scenario, str(reference.get('scenarios_file', '')))
    )
    bag = arg('bag') or 'rfl_hil_{}_{}_{}_{}'.format(
        Path(controller).stem, scenario, mode, time.strftime('%Y%m%d-%H%M%S')
    )

    # The plant ends after duration_s, which ends the launch (and closes the bag). The first
    # sample waits for every subscriber of /rfl/joint_states (controller and recorder, and in
    # realtime the reference), so the bag holds the run from sample 0.
    params[PLANT].update(mode=mode, duration_s=duration_s, shutdown_when_done=True,
                         min_subscribers=state_subscribers(lockstep))
    params[REFERENCE].update(scenario=scenario, mode=mode, preview_s=preview_s)
    # The controller takes joint_states only once plant and recorder subscribe to its
    # commands, so the plant cannot start before the recorder would get them.
    params[CONTROLLER].update(controller=controller, mode=mode,
                              min_command_subscribers=COMMAND_SUBSCRIBERS)
    params[RECORDER].update(output=bag, lockstep=lockstep, use_sim_time=lockstep,
                            wait_for_commands=True)

    folder = tempfile.mkdtemp(prefix='rfl_hil_launch_')
    return [action for node in NODES for action in _node_actions(folder, node, params[node])]


def _argument(name, default, description):
    """One launch argument, with its choices where it has them."""
    choices = CHOICES.get(name)
    extra = {'choices': list(choices)} if choices else {}
    return DeclareLaunchArgument(name, default_value=default, description=description, **extra)


def generate_launch_description():
    """Launch arguments and the graph (built once their values are known)."""
    default_params = os.path.join(
        get_package_share_directory('rfl_msgs_tools'), 'config', 'hil_params.yaml'
    )
    return LaunchDescription([
        *(_argument(name, default, description) for name, default, description in ARGUMENTS),
        _argument('params_file', default_params,
                  'ROS 2 parameter YAML for all nodes (default: the nodes\' defaults)'),
        OpaqueFunction(function=_graph),
    ])
