# Parameters of player_node (rfl_msgs_tools): replays a recorded bag onto the graph, as
# ros2 bag play does. bag is required: set it here or with -p bag:=BAG_FOLDER.
# Every value below is the node's own default, so loading this file changes nothing.
# Use:  ros2 run rfl_msgs_tools player_node --ros-args --params-file player_params.yaml -p bag:=my_bag
# Generated from the nodes' PARAMETERS tables (docs/conventions.md, Parameters): edit the
# tables, then run `python tests/test_param_files.py --write` in the source tree.

rfl_player:
  ros__parameters:
    # Bag folder to replay (path). Required: the default "" names no bag and the node exits with
    # an error, so set it, e.g. -p bag:=bags/run1.
    bag: ''
    # Playback speed factor (> 0, no unit): 1.0 = recorded timing, 2.0 = twice as fast (ros2 bag
    # play --rate). Range: [0, inf].
    rate: 1.0
    # Topics to replay (names); [''] or [] = every topic of the bag (ros2 bag play --topics).
    topics: ['']
    # Topics not to replay (names); [''] = none (ros2 bag play --exclude-topics).
    exclude_topics: ['']
    # Start again at the start offset when the bag is done, until stopped (ros2 bag play
    # --loop).
    loop: false
    # Publish the playback clock (bag time) on /clock at this rate; the bag's own /clock is then
    # not replayed. 0 = no /clock (ros2 bag play --clock). Unit: Hz. Range: [0, inf].
    clock_hz: 0.0
    # Start this far after the bag's first message (ros2 bag play --start-offset). Unit: s.
    # Range: [0, inf].
    start_offset_s: 0.0
    # Wait this long before playing, on every loop (ros2 bag play --delay). Unit: s. Range: [0,
    # inf].
    delay_s: 0.0
    # Play this much bag time from the start offset; negative = to the end (ros2 bag play
    # --playback-duration). Unit: s.
    playback_duration_s: -1.0
    # Wait at most this long for a matched subscriber on each topic before playing anyway. Unit:
    # s.
    wait_for_subscribers_s: 2.0
    # After the last message, wait at most this long for every subscriber to acknowledge every
    # message (reliable QoS) before the node exits; 0 = do not wait (ros2 bag play
    # --wait-for-all-acked, in ms there). Unit: s. Range: [0, inf].
    wait_for_acked_s: 5.0
