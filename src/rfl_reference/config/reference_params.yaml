# Parameters of reference_node (rfl_reference): publishes theta_ref on /rfl/reference.
# Every value below is the node's own default, so loading this file changes nothing.
# Use:  ros2 run rfl_reference reference_node --ros-args --params-file reference_params.yaml
# Generated from the nodes' PARAMETERS tables (docs/conventions.md, Parameters): edit the
# tables, then run `python tests/test_param_files.py --write` in the source tree.

rfl_reference:
  ros__parameters:
    # Scenario name in scenarios_file: step | variable_periodic_step | constant_periodic_step
    # (the shipped ones) or any name defined in your own file.
    scenario: step
    # Scenario YAML (path). "" = the shipped share/rfl_reference/config/scenarios.yaml.
    scenarios_file: ''
    # Reference preview sent ahead of the plant's current sample (rounded to whole samples of
    # dt_s). It must be >= the controller's preview (its sidecar's max_lead samples * dt_s); the
    # shipped lqr controller needs 0.0. Unit: s. Range: [0, inf].
    preview_s: 0.0
    # Sample period; must equal the plant model's dt (0.002 s for the paper model). Unit: s.
    dt_s: 0.002
    # realtime: follow the stamps of /rfl/joint_states; lockstep: follow /clock (transient-local
    # QoS). Must match the plant's mode. One of: 'realtime', 'lockstep'.
    mode: realtime
    # Reliability of the /rfl/joint_states subscription in real time (must accept the plant's
    # publisher: best_effort accepts both). One of: 'reliable', 'best_effort'.
    reliability: reliable
    # Executor of the node's process: events (rclpy EventsExecutor, faster) | single. One of:
    # 'events', 'single'.
    executor: events
