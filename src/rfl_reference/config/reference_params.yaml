# Parameters of reference_node (rfl_reference): publishes theta_ref on /rfl/reference.
# Every value below is the node's own default, so loading this file changes nothing.
# Use:  ros2 run rfl_reference reference_node --ros-args --params-file reference_params.yaml
rfl_reference:
  ros__parameters:
    # Scenario name in scenarios_file: step | variable_periodic_step | constant_periodic_step
    # (the shipped ones) or any name defined in your own file.
    scenario: step
    # Scenario YAML (path). "" = the shipped share/rfl_reference/config/scenarios.yaml.
    scenarios_file: ""
    # Reference preview sent ahead of the plant's current sample, s (rounded to whole samples
    # of dt_s). It must be >= the controller's preview (its sidecar's max_lead samples * dt_s);
    # the shipped lqr controller needs 0.0.
    preview_s: 0.0
    # Sample period, s; must equal the plant model's dt (0.002 s for the paper model).
    dt_s: 0.002
    # realtime: follow the stamps of /rfl/joint_states; lockstep: follow /clock (transient-local
    # QoS). Must match the plant's mode.
    mode: realtime
    # Reliability of the /rfl/joint_states subscription in real time: reliable | best_effort
    # (must accept the plant's publisher: best_effort accepts both).
    reliability: reliable
