#!/usr/bin/env python3
"""A hostile publisher: floods a loop topic with std_msgs/Float64 at a given rate.

``python bench/flood.py --topic /rfl/voltage --hz 5000 [--value 9.99]`` publishes ``--value``
in bursts of ``--burst`` messages, the bursts spaced so that the mean rate is ``--hz``, until
SIGINT or SIGTERM; it then prints how many it sent. ``bench/soak.py --flood-hz`` runs it
beside the graph.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--topic", default="/rfl/voltage")
    parser.add_argument("--hz", type=float, default=5000.0, help="mean message rate")
    parser.add_argument("--burst", type=int, default=10, help="messages per burst")
    parser.add_argument("--value", type=float, default=9.99, help="the command sent, V")
    args = parser.parse_args(argv)
    if not args.hz > 0 or args.burst < 1:
        parser.error("--hz must be positive and --burst at least 1")

    import rclpy
    from std_msgs.msg import Float64

    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(True))
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node("rfl_flood")
    pub = node.create_publisher(Float64, args.topic, 10)
    msg = Float64(data=args.value)
    period = args.burst / args.hz
    sent = 0
    next_t = time.monotonic()
    while not stop:
        for _ in range(args.burst):
            pub.publish(msg)
        sent += args.burst
        next_t += period
        delay = next_t - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        elif delay < -1.0:  # fell behind by a second: do not burst to catch up
            next_t = time.monotonic()
    print(f"flood: sent {sent} messages on {args.topic}", flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
