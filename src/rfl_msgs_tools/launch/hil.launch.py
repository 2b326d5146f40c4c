"""Launch the whole RFL-HIL graph: plant, reference, controller and recorder, one process each.

    ros2 launch rfl_msgs_tools hil.launch.py
    ros2 launch rfl_msgs_tools hil.launch.py mode:=lockstep controller:=lqr scenario:=step
    ros2 launch rfl_msgs_tools hil.launch.py scenario:=variable_periodic_step bag:=bags/run1
    ros2 launch rfl_msgs_tools hil.launch.py mode:=lockstep namespace:=/rig1
    ros2 launch rfl_msgs_tools hil.launch.py mode:=lockstep managed:=true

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
namespace    ROS namespace of every node (default '' = none: /rfl/joint_states, /clock ...);
             /rig1 puts the graph on /rig1/rfl/joint_states, /rig1/clock ..., so rigs in
             different namespaces share a ROS domain. The bag records the topics under their
             names without the namespace. Each node also remaps /clock to its namespace's
             clock, for use_sim_time.
managed      false (default) | true. true: the plant and the controller are lifecycle nodes
             the launch drives: it asks both to configure, and activates each once it is
             inactive; the plant's activation starts the run (once its peers are connected).
             Without it both configure and activate themselves. Either way
             `ros2 lifecycle get /rfl_plant` shows the state (docs/conventions.md, Lifecycle).
params_file  ROS 2 parameter YAML for all nodes (default: the package's config/hil_params.yaml,
             which holds the nodes' defaults). The arguments above override it for the
             parameters they set: mode (all nodes), controller, scenario, preview_s,
             duration_s, and the recorder's output, lockstep and use_sim_time; in lockstep
             the plant's min_subscribers is set to 2 (the controller and the recorder).

When any of the four processes exits, the launch shuts the others down.

Discovery stays on this host (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) unless you set a range,
and the graph gets a free ROS domain unless you set ROS_DOMAIN_ID; the launch logs both
(docs/security.md).
"""

import atexit
import os
import time
from pathlib import Path

import yaml
from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import matches_action
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode, Node
from launch_ros.event_handlers import OnStateTransition
from launch_ros.events.lifecycle import ChangeState
from lifecycle_msgs.msg import Transition

from rfl_msgs_tools.hil.namespace import check_namespace
from rfl_msgs_tools.hil.node_parameters import (
    CONTROLLER,
    PLANT,
    RECORDER,
    REFERENCE,
    node_settings,
)
from rfl_msgs_tools.hil.options import MODE_LOCKSTEP, MODE_REALTIME, MODES
from rfl_msgs_tools.hil.scratch import new_scratch
from rfl_msgs_tools.hil.settings import COMMAND_SUBSCRIBERS, state_subscribers
from rfl_plant_sim.common.launch_env import end_launch_once, isolation_actions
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
    ('namespace', '',
     "ROS namespace of every node ('' = none: /rfl/..., /clock)"),
    ('managed', 'false',
     'true: the launch drives the lifecycle of the plant and the controller '
     '(configure, then activate)'),
)
#: rclpy's time source (use_sim_time) subscribes /clock; in a namespace the plant's clock is
#: NAMESPACE/clock (the nodes' relative name ``clock``).
CLOCK_REMAPPING = ('/clock', 'clock')
#: Choices of the launch arguments that have them.
CHOICES = {'mode': MODES, 'managed': ('false', 'true')}
#: The nodes that are lifecycle nodes the launch drives with managed:=true.
MANAGED_NODES = (CONTROLLER, PLANT)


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


def _node_actions(folder, node, params, namespace, managed=False):
    """The process of ``node`` in ``namespace`` ('' for none) with its parameter file, and the
    end of the launch when it exits (the first node to exit ends it); with ``managed``, a
    lifecycle node asked to configure, and to activate once configured.
    """
    package, executable = NODES[node]
    common = dict(
        package=package,
        executable=executable,
        name=node,
        parameters=[_parameters_file(folder, node, params)],
        remappings=[CLOCK_REMAPPING],
        output='screen',
    )
    if managed:
        process = LifecycleNode(namespace=namespace or '', **common)
    else:
        process = Node(namespace=namespace or None, **common)
    on_exit = RegisterEventHandler(
        OnProcessExit(
            target_action=process,
            on_exit=[end_launch_once(f'{node} exited')],
        )
    )
    if not managed:
        return [process, on_exit]

    def change(transition_id):
        return EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(process),
                                           transition_id=transition_id))

    # Only a finished configure activates (not a deactivate, which also ends in inactive).
    activate_when_configured = RegisterEventHandler(
        OnStateTransition(target_lifecycle_node=process, start_state='configuring',
                          goal_state='inactive',
                          entities=[change(Transition.TRANSITION_ACTIVATE)])
    )
    return [activate_when_configured, process, on_exit, change(Transition.TRANSITION_CONFIGURE)]


def _graph(context):
    """Build the four nodes from the launch arguments' values."""
    def arg(name):
        return LaunchConfiguration(name).perform(context).strip()

    mode = arg('mode')
    if mode not in MODES:
        raise ValueError(f"launch argument mode must be one of {MODES}, got {mode!r}")
    lockstep = mode == MODE_LOCKSTEP
    namespace = check_namespace(arg('namespace'))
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

    managed = arg('managed') == 'true'
    if managed:
        for node in MANAGED_NODES:
            params[node]['managed'] = True

    folder = _scratch_folder()
    nodes = [action for node in NODES
             for action in _node_actions(folder, node, params[node], namespace,
                                         managed and node in MANAGED_NODES)]
    return [*isolation_actions(), *nodes]  # the environment first: the nodes inherit it


def _scratch_folder():
    """The folder of the nodes' parameter files, removed when the launch exits (a later
    launch removes it if this one was killed: rfl_msgs_tools.hil.scratch).
    """
    scratch = new_scratch('launch')
    atexit.register(scratch.remove)
    return scratch.path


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
