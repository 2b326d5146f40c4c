# Parameters of plant_node (rfl_plant_sim): the simulated Quanser rotary flexible link.
# Every value below is the node's own default, so loading this file changes nothing.
# Use:  ros2 run rfl_plant_sim plant_node --ros-args --params-file plant_params.yaml
#   or  ros2 launch rfl_plant_sim plant.launch.py params_file:=plant_params.yaml
rfl_plant:
  ros__parameters:
    # Plant model YAML (A, B, C, D, dt, discretization; path). "" = the shipped paper model,
    # share/rfl_plant_sim/config/paper_model.yaml (dt = 0.002 s).
    model_file: ""
    # realtime: a wall-clock timer steps the plant and holds the latest command (late commands
    #           are counted, never waited for).
    # lockstep: one sample per received command, /clock published before each sample
    #           (deterministic; the recorder then needs use_sim_time and lockstep: true).
    mode: realtime
    # Step rate, Hz. 0.0 = 1 / model dt (500 Hz for the paper model).
    rate_hz: 0.0
    # x(0), the model's state vector (the model basis, not physical units; C maps it to deg).
    # Used only when its length equals the model order (4); the default [0.0] means x(0) = 0.
    initial_state: [0.0]
    # Symmetric input limit, V: every command is clipped to [-saturation_v, saturation_v] (> 0).
    saturation_v: 10.0
    # Standard deviation of white Gaussian noise added to the published theta and alpha, deg.
    # 0.0 = no noise.
    noise_std_deg: 0.0
    # Seed of the noise generator (integer, no unit); negative = a fresh random seed each run.
    noise_seed: -1
    # Encoder resolution applied to theta and alpha, deg. 0.0 = no quantisation.
    quantization_deg: 0.0
    # Discretisation of the continuous model: euler | zoh. "" = the model file's discretization.
    integrator: ""
    # Run length, s; the plant stops stepping after round(duration_s * rate_hz) samples.
    # 0.0 = unlimited (until the node is stopped).
    duration_s: 0.0
    # Start by itself as soon as min_subscribers subscribe to /rfl/joint_states and a
    # controller publishes /rfl/voltage (both modes). false = wait for start().
    autostart: true
    # autostart: subscribers of /rfl/joint_states to wait for (count).
    min_subscribers: 1
    # End the node after duration_s (a launch file's shutdown-on-exit then ends the run).
    shutdown_when_done: false
