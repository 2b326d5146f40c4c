# Parameters of recorder_node (rfl_msgs_tools): records RFL topics into a rosbag2 (MCAP) folder.
# Every value below is the node's own default, so loading this file changes nothing.
# Use:  ros2 run rfl_msgs_tools recorder_node --ros-args --params-file recorder_params.yaml
# Generated from the nodes' PARAMETERS tables (docs/conventions.md, Parameters): edit the
# tables, then run `python tests/test_param_files.py --write` in the source tree.

rfl_recorder:
  ros__parameters:
    # Bag folder to create (path, relative to the working directory); it must not exist yet.
    output: rfl_bag
    # Topics to record (names); only the RFL topics, whose types are known, are accepted. /clock
    # is published by the plant in lockstep mode only; /diagnostics is recorded once a node
    # publishes it.
    topics: [/rfl/joint_states, /rfl/voltage, /rfl/reference, /clock, /diagnostics, /parameter_events, /rfl_plant/transition_event, /rfl_controller/transition_event]
    # More topics to record (names; [''] = none), of any standard ROS 2 message type: each is
    # subscribed once a publisher appears, with the type it publishes (rfl hil --record-topic).
    extra_topics: ['']
    # Provenance: the run's controller, a shipped name or a sidecar .json path (the bag's
    # custom_data gets the sha256 of its sidecar and ONNX file); an outside controller's name is
    # recorded as it is. "" = not recorded.
    controller: ''
    # Provenance: the run's reference scenario (name). "" = not recorded.
    scenario: ''
    # Provenance: the plant model file of the run (path; its sha256 is recorded). "" = not
    # recorded.
    model_file: ''
    # Provenance: the plant profile of the run (name, or path of its file, whose sha256 is then
    # recorded). "" = none.
    profile: ''
    # MCAP chunk compression. One of: 'none', 'zstd'.
    compression: none
    # true = transient-local QoS as the lock-step graph uses; set it (and use_sim_time) when the
    # plant runs in lockstep mode.
    lockstep: false
    # Crash safety (> 0): the open MCAP chunk reaches the disk at least this often (wall clock),
    # so a killed recorder loses at most that much; `rfl bag repair BAG` recovers the rest.
    # Unit: s. Range: [0, inf].
    chunk_interval_s: 0.5
    # Subscribe to /rfl/joint_states only once /rfl/voltage has a publisher, so a plant waiting
    # for its min_subscribers does not start before the commands reach the bag (the launch file
    # and rfl hil --layout multi set true).
    wait_for_commands: false
    # ROS 2 built-in: stamp each message's log time with /clock (simulated time, ns) instead of
    # the wall clock. Set true in lockstep mode.
    use_sim_time: false
    # Reliability of the subscriptions in real time (best_effort accepts both kinds of
    # publisher). Lock-step: reliable. One of: 'reliable', 'best_effort'.
    reliability: reliable
    # Log time source: node (the node's clock; sim time with use_sim_time) | clock_topic (the
    # newest recorded /clock value: the same simulated time without rclpy's time source, which
    # costs lock-step a third of its throughput; rfl hil uses it in lockstep). One of: 'node',
    # 'clock_topic'.
    clock_source: node
    # Executor of the node's process: events (rclpy EventsExecutor, faster) | single. One of:
    # 'events', 'single'.
    executor: events
