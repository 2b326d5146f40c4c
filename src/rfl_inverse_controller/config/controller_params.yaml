# Parameters of controller_node (rfl_inverse_controller): runs one exported controller
# (NAME.onnx + NAME.json sidecar) and publishes /rfl/voltage (V) once per plant sample.
# Every value below is the node's own default, so loading this file changes nothing.
# Use:  ros2 run rfl_inverse_controller controller_node --ros-args --params-file controller_params.yaml
# Generated from the nodes' PARAMETERS tables (docs/conventions.md, Parameters): edit the
# tables, then run `python tests/test_param_files.py --write` in the source tree.

rfl_controller:
  ros__parameters:
    # A shipped controller name (a NAME.json in share/rfl_inverse_controller/models, e.g. lqr)
    # or a path to a sidecar .json, its .onnx, or their common stem.
    controller: lqr
    # realtime: never wait, hold the newest earlier reference sample when one is missing;
    # lockstep: wait for theta_ref(k .. k + preview) before answering sample k. Must match the
    # plant's mode. One of: 'realtime', 'lockstep'.
    mode: realtime
    # Sample period; must equal the plant model's dt (0.002 s for the paper model). Unit: s.
    dt_s: 0.002
    # Subscribe to /rfl/joint_states only once /rfl/voltage has this many subscribers (1: the
    # plant; 2 with a recorder, so a real-time run cannot start before the recorder gets the
    # commands). The plant waits for its min_subscribers, so it waits for this too. Range: [0,
    # inf].
    min_command_subscribers: 1
    # Inference: auto (numpy evaluation of the ONNX weights where the graph allows, checked
    # against onnxruntime at start; else onnxruntime) | onnxruntime | numpy. One of: 'auto',
    # 'onnxruntime', 'numpy'.
    backend: auto
    # Executor of the node's process: events (rclpy EventsExecutor, faster) | single. One of:
    # 'events', 'single'.
    executor: events
    # Reliability of /rfl/joint_states and /rfl/voltage in real time. One of: 'reliable',
    # 'best_effort'.
    reliability: reliable
    # SCHED_FIFO priority for the process (1..99); 0 = off. Falls back with one log line. Range:
    # [0, 99].
    rt_priority: 0
    # Period of the JSON compute-time statistics on /rfl/controller_stats and of /diagnostics (0
    # = none). Unit: s. Range: [0, inf].
    stats_period_s: 1.0
    # Real time: the command sent before the first reference, and once on deactivate (lock-step
    # sends neither: one command per sample). Unit: V. Range: [-10, 10]. Applies at run time
    # (ros2 param set). While a run is active it may only move toward 0 V (|new| <= |in force|).
    safe_voltage_v: 0.0
    # Lifecycle: false = configure and activate by itself at start (ros2 run, rfl hil); true =
    # wait unconfigured for a manager: ros2 lifecycle set NODE configure, then activate (rfl hil
    # --managed and hil.launch.py managed:=true drive them; docs/conventions.md, Lifecycle).
    managed: false
