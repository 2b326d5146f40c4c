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

MODES = ('realtime', 'lockstep')
#: The graph's nodes (names as in the parameter files), started in this order.
NODES = {
    'rfl_recorder': ('rfl_msgs_tools', 'recorder_node'),
    'rfl_reference': ('rfl_reference', 'reference_node'),
    'rfl_controller': ('rfl_inverse_controller', 'controller_node'),
    'rfl_plant': ('rfl_plant_sim', 'plant_node'),
}
#: Sample period used when the parameter file does not set the reference's dt_s, s.
DEFAULT_DT_S = 0.002


def _file_parameters(params_file, node):
    """Read the ``ros__parameters`` of ``node`` from a parameter file (``/**`` ones first)."""
    if not params_file:
        return {}
    with open(params_file, encoding='utf-8') as stream:
        data = yaml.safe_load(stream) or {}
    if not isinstance(data, dict):
        raise ValueError(f"{params_file}: expected 'node_name: {{ros__parameters: ...}}' entries")
    merged = {}
    for key in ('/**', node, '/' + node):
        body = data.get(key)
        if isinstance(body, dict) and isinstance(body.get('ros__parameters'), dict):
            merged.update(body['ros__parameters'])
    return merged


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


def _graph(context):
    """Build the four nodes from the launch arguments' values."""
    def arg(name):
        return LaunchConfiguration(name).perform(context).strip()

    mode = arg('mode')
    if mode not in MODES:
        raise ValueError(f"launch argument mode must be one of {MODES}, got {mode!r}")
    lockstep = mode == 'lockstep'
    controller = arg('controller')
    scenario = arg('scenario')
    params_file = arg('params_file')
    params = {node: _file_parameters(params_file, node) for node in NODES}

    reference = params['rfl_reference']
    dt_s = float(reference.get('dt_s', DEFAULT_DT_S))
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
    params['rfl_plant'].update(mode=mode, duration_s=duration_s, shutdown_when_done=True,
                               min_subscribers=2 if lockstep else 3)
    params['rfl_reference'].update(scenario=scenario, mode=mode, preview_s=preview_s)
    # The controller takes joint_states only once plant and recorder subscribe to its
    # commands, so the plant cannot start before the recorder would get them.
    params['rfl_controller'].update(controller=controller, mode=mode, min_command_subscribers=2)
    params['rfl_recorder'].update(output=bag, lockstep=lockstep, use_sim_time=lockstep,
                                  wait_for_commands=True)

    folder = tempfile.mkdtemp(prefix='rfl_hil_launch_')
    actions = []
    for node, (package, executable) in NODES.items():
        process = Node(
            package=package,
            executable=executable,
            name=node,
            parameters=[_parameters_file(folder, node, params[node])],
            output='screen',
        )
        actions.append(process)
        actions.append(RegisterEventHandler(
            OnProcessExit(
                target_action=process,
                on_exit=[EmitEvent(event=Shutdown(reason=f'{node} exited'))],
            )
        ))
    return actions


def generate_launch_description():
    """Launch arguments and the graph (built once their values are known)."""
    default_params = os.path.join(
        get_package_share_directory('rfl_msgs_tools'), 'config', 'hil_params.yaml'
    )
    return LaunchDescription([
        DeclareLaunchArgument(
            'mode', default_value='realtime', choices=list(MODES),
            description='realtime (wall-clock plant) or lockstep (deterministic, /clock)',
        ),
        DeclareLaunchArgument(
            'controller', default_value='lqr',
            description='shipped controller name (lqr, ...) or path to its sidecar .json',
        ),
        DeclareLaunchArgument(
            'scenario', default_value='step',
            description='reference scenario: step, variable_periodic_step, constant_periodic_step',
        ),
        DeclareLaunchArgument(
            'preview_s', default_value='',
            description="reference preview, s ('' = what the controller's sidecar needs)",
        ),
        DeclareLaunchArgument(
            'duration_s', default_value='',
            description="plant run length, s ('' = the scenario's length, 0 = unlimited)",
        ),
        DeclareLaunchArgument(
            'bag', default_value='',
            description="bag folder to create ('' = rfl_hil_CONTROLLER_SCENARIO_MODE_STAMP)",
        ),
        DeclareLaunchArgument(
            'params_file', default_value=default_params,
            description='ROS 2 parameter YAML for all nodes (default: the nodes\' defaults)',
        ),
        OpaqueFunction(function=_graph),
    ])
