# Parameters of every RFL-HIL node in one ROS 2 parameter file (standard form:
# node_name: {ros__parameters: {...}}). Every value below is the node's own default, so loading
# this file changes nothing; edit a copy and pass it on.
#   ros2 launch rfl_msgs_tools hil.launch.py params_file:=my_hil_params.yaml
#   rfl hil --params my_hil_params.yaml ...
# Both hil.launch.py and `rfl hil` set these themselves, overriding this file: mode (all nodes),
# controller, scenario, preview_s, duration_s, and the recorder's output, lockstep and
# use_sim_time. hil.launch.py also sets min_subscribers 2 in lockstep; `rfl hil` also sets
# model_file and autostart (plant), dt_s (reference, controller), scenarios_file and
# compression. Keep dt_s of rfl_reference and rfl_controller equal to the plant model's dt.
# rfl hil's loop options (--executor, --tick, --qos, --backend, --rt-priority) set the
# parameters they name when given; in lockstep it sets the recorder's clock_source to clock_topic
# (use_sim_time false).

rfl_plant:
  ros__parameters:
    # Plant model YAML (path). "" = the shipped paper model,
    # share/rfl_plant_sim/config/paper_model.yaml (dt = 0.002 s).
    model_file: ""
    # realtime (wall-clock timer, zero-order hold) | lockstep (one sample per command, /clock).
    mode: realtime
    # Step rate, Hz. 0.0 = 1 / model dt (500 Hz for the paper model).
    rate_hz: 0.0
    # x(0) in the model's state basis (not physical units); used only when its length equals
    # the model order (4). The default [0.0] means x(0) = 0.
    initial_state: [0.0]
    # Symmetric input limit, V (> 0).
    saturation_v: 10.0
    # Standard deviation of white Gaussian noise on the published theta and alpha, deg (0 = none).
    noise_std_deg: 0.0
    # Noise seed (integer, no unit); negative = a fresh random seed each run.
    noise_seed: -1
    # Encoder resolution on theta and alpha, deg (0 = no quantisation).
    quantization_deg: 0.0
    # euler | zoh; "" = the model file's discretization.
    integrator: ""
    # Run length, s (0.0 = unlimited).
    duration_s: 0.0
    # Start by itself once min_subscribers listen and a controller publishes.
    autostart: true
    # autostart: subscribers of /rfl/joint_states to wait for (count).
    # hil.launch.py sets 2 in lockstep (controller, recorder), 3 in realtime (+ reference).
    min_subscribers: 1
    # End the node after duration_s (a launch file's shutdown-on-exit then ends the run).
    shutdown_when_done: false
    # Controller-silence watchdog, s: 0.0 = 0.05 s realtime (apply safe_voltage_v), 1 s lockstep
    # (end the run with an error); negative = off.
    watchdog_s: 0.0
    # Voltage of the watchdog, before the first command and after the alpha limit, V.
    safe_voltage_v: 0.0
    # Safety stop on |alpha|, rad (paper eq. 17: 0.15 rad = 8.6 deg); 0.0 = off.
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

rfl_reference:
  ros__parameters:
    # Scenario name: step | variable_periodic_step | constant_periodic_step, or one of your file.
    scenario: step
    # Scenario YAML (path). "" = the shipped share/rfl_reference/config/scenarios.yaml.
    scenarios_file: ""
    # Reference preview ahead of the plant's sample, s; >= the controller's preview
    # (sidecar max_lead samples * dt_s). lqr needs 0.0.
    preview_s: 0.0
    # Sample period, s (= the plant model's dt).
    dt_s: 0.002
    # realtime (follow /rfl/joint_states stamps) | lockstep (follow /clock).
    mode: realtime
    # Reliability of the /rfl/joint_states subscription in real time: reliable | best_effort
    # (must accept the plant's publisher: best_effort accepts both).
    reliability: reliable

rfl_controller:
  ros__parameters:
    # Shipped controller name (share/rfl_inverse_controller/models/NAME.json) or a sidecar path.
    controller: lqr
    # realtime (never wait for the reference) | lockstep (wait for theta_ref(k .. k + preview)).
    mode: realtime
    # Sample period, s (= the plant model's dt).
    dt_s: 0.002
    # Subscribe to /rfl/joint_states only once /rfl/voltage has this many subscribers (1: the
    # plant; 2 with a recorder, so a real-time run cannot start before the recorder gets the
    # commands). The plant waits for its min_subscribers, so it waits for this too.
    min_command_subscribers: 1
    # Inference: auto (numpy evaluation of the ONNX weights where the graph allows, checked
    # against onnxruntime at start; else onnxruntime) | onnxruntime | numpy.
    backend: auto
    # Executor of the node's process: events (rclpy EventsExecutor) | single.
    executor: events
    # Reliability of /rfl/joint_states and /rfl/voltage in real time: reliable | best_effort.
    reliability: reliable
    # SCHED_FIFO priority for the process (1..99); 0 = off. Falls back with one log line.
    rt_priority: 0
    # Period of the JSON compute-time statistics on /rfl/controller_stats, s.
    stats_period_s: 1.0

rfl_recorder:
  ros__parameters:
    # Bag folder to create (path, relative to the working directory); must not exist yet.
    output: rfl_bag
    # Topics to record (names); only the RFL topics are accepted.
    topics: [/rfl/joint_states, /rfl/voltage, /rfl/reference, /clock]
    # MCAP chunk compression: none | zstd.
    compression: none
    # true = transient-local QoS of the lock-step graph.
    lockstep: false
    # The open MCAP chunk reaches the disk at least this often, s (what a SIGKILL can lose).
    chunk_interval_s: 0.5
    # Subscribe to /rfl/joint_states only once /rfl/voltage has a publisher, so a plant waiting
    # for its min_subscribers does not start before the commands reach the bag (the launch
    # file and rfl hil --layout multi set true).
    wait_for_commands: false
    # ROS 2 built-in: log times from /clock (simulated time, ns) instead of the wall clock.
    use_sim_time: false
    # Reliability of the subscriptions in real time: reliable | best_effort (accepts both kinds
    # of publisher). Lock-step: reliable.
    reliability: reliable
    # Log time source: node (the node's clock; sim time with use_sim_time) | clock_topic (the
    # newest recorded /clock value: the same simulated time without rclpy's time source, which
    # costs lock-step a third of its throughput; rfl hil uses it in lockstep).
    clock_source: node

rfl_player:
  ros__parameters:
    # Bag folder to replay (path). Required: the default "" names no bag and the node exits
    # with an error, so set it, e.g. -p bag:=bags/run1.
    bag: ""
    # Playback speed factor (no unit): 1.0 = recorded timing, 2.0 = twice as fast,
    # 0.0 = as fast as possible.
    rate: 1.0
    # Topics to replay (names) when the bag holds them.
    topics: [/rfl/joint_states, /rfl/voltage, /rfl/reference, /clock]
    # Wait at most this long for a subscriber on each topic before playing anyway, s.
    wait_for_subscribers_s: 2.0
    # After the last message, wait at most this long for every subscriber to acknowledge every
    # message (reliable QoS) before the node exits, s.
    wait_for_acked_s: 5.0
