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
    # Controller-silence watchdog, s (issue 6). 0.0 = the mode's default: 0.05 s in realtime
    # (then the plant applies safe_voltage_v until commands return), 1 s in lockstep (then the
    # plant ends the run with an error: it cannot step without commands). Negative = off.
    watchdog_s: 0.0
    # Voltage applied by the watchdog, before the first command and after the alpha limit, V.
    safe_voltage_v: 0.0
    # Stop the run safely when |alpha| exceeds this, rad (0.15 rad = 8.6 deg, paper eq. 17).
    # 0.0 = off.
    alpha_limit_rad: 0.15
    # -- real-time loop (issue 5; docs/realtime.md) --
    # Real-time tick: loop (absolute time.perf_counter deadlines, driven by the node's main or
    # rfl hil) | timer (an rclpy wall timer, drifts and jitters more: measured).
    tick_source: loop
    # Executor of the node's process: events (rclpy EventsExecutor, faster) | single.
    executor: events
    # Reliability of /rfl/joint_states and /rfl/voltage in real time: reliable | best_effort
    # (every subscriber must then be best_effort or reliable-compatible). Lock-step: reliable.
    reliability: reliable
    # SCHED_FIFO priority for the process (1..99); 0 = off. Falls back with one log line.
    rt_priority: 0
    # Busy wait before each deadline, us (covers the executor's wake-up latency).
    busy_wait_us: 300.0
    # Catching up after a stall, ticks come at least this fraction of a period apart
    # (0 = back to back; 0.9 spreads a 30 ms stall over 140 periods 10 % short).
    catch_up_period_fraction: 0.9
    # Period of the JSON loop statistics on /rfl/loop_stats, s (0 = only the final one).
    stats_period_s: 1.0
