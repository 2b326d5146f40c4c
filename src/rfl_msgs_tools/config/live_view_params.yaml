# Parameters of live_view_node (rfl_msgs_tools): streams a running bench to Foxglove
# (docs/live_view.md).
# Every value below is the node's own default, so loading this file changes nothing.
# Use:  ros2 run rfl_msgs_tools live_view_node --ros-args --params-file live_view_params.yaml
# Generated from the nodes' PARAMETERS tables (docs/conventions.md, Parameters): edit the
# tables, then run `python tests/test_param_files.py --write` in the source tree.

rfl_live_view:
  ros__parameters:
    # Address the Foxglove WebSocket server binds (127.0.0.1: this machine only; 0.0.0.0: every
    # interface).
    host: 127.0.0.1
    # TCP port of the Foxglove WebSocket server (0 = any free port, logged at start; rfl hil
    # --live-port). Range: [0, 65535].
    port: 8765
    # Connections served at once (handshaking or connected); one more is closed at once and
    # counted as refused. Range: [1, 1024].
    max_clients: 16
    # Time a new connection has to send its complete WebSocket upgrade request, else it is
    # closed and counted. Unit: s. Range: [0.1, 60].
    handshake_timeout_s: 5.0
    # Messages queued for one client; for a client that reads slower, the oldest message is
    # dropped and counted. Range: [16, 65536].
    client_queue_messages: 1024
    # With a path: the clients' counts are written there as JSON when the view closes (rfl hil
    # --layout multi puts them in its summary); empty: logged only.
    counts_file: ''
