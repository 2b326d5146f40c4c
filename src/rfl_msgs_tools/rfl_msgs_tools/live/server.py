"""The live view's Foxglove WebSocket server and its JSON channels (foxglove-sdk).

One :class:`LiveServer` owns a Foxglove context of its own, so two views in one process (or a
view next to other Foxglove users) never share channels. Messages are encoded only while a
client subscribes to their channel. No rclpy here.

The Foxglove server listens on an ephemeral port of 127.0.0.1; the public port is the
:class:`~rfl_msgs_tools.live.guard.ClientGuard`'s, which bounds the clients (handshake
timeout, connection cap, a per-client queue that drops and counts for a slow reader). The
SDK's ``stop()`` waits for every client task, with no timeout: :meth:`LiveServer.close` runs
it on a daemon thread and waits for it at most :data:`STOP_TIMEOUT_S` (the guard reads
everything the server sends, so its connections end at once: the server flushes its queues and
closes), then closes the guard (each client gets what is queued for it within the guard's
grace, then whatever is left is aborted). A client the guard never saw (one connected straight
to the inner port) leaves ``stop()`` to its daemon thread: it cannot hold the process.
"""

from __future__ import annotations

import threading
from typing import Any

from rfl_msgs_tools.live import DEFAULT_HOST, DEFAULT_PORT
from rfl_msgs_tools.live.channels import LIVE_CHANNELS, LiveChannel
from rfl_msgs_tools.live.guard import ClientGuard, GuardLimits
from rfl_plant_sim.common.errors import RflError

__all__ = ["DEFAULT_HOST", "DEFAULT_PORT", "STOP_TIMEOUT_S", "LiveServer", "LiveViewError"]

#: The server's name, shown by the Foxglove app.
SERVER_NAME = "rfl-hil live view"
#: Where the Foxglove server itself listens (the guard's upstream; port 0: any free one).
_INNER_HOST = "127.0.0.1"
#: How long :meth:`LiveServer.close` waits for the SDK's ``stop()``, s; past it the stop is
#: left to its daemon thread (the process may exit meanwhile).
STOP_TIMEOUT_S = 1.0


class LiveViewError(RflError):
    """The live view's server could not start (a port in use, a bad host)."""


class LiveServer:
    """A Foxglove WebSocket server on ``host``:``port`` with the channels of ``channels``.

    Parameters
    ----------
    host
        Address to bind (``127.0.0.1``: this machine only; ``0.0.0.0``: every interface).
    port
        TCP port; 0 picks a free one (:attr:`port` says which).
    channels
        The channels to advertise.
    limits
        The bounds of the clients (default :class:`~rfl_msgs_tools.live.guard.GuardLimits`).

    Raises
    ------
    LiveViewError
        The server did not start.
    """

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 channels: tuple[LiveChannel, ...] = LIVE_CHANNELS,
                 limits: GuardLimits | None = None) -> None:
        import foxglove

        try:
            self._guard = ClientGuard(host, int(port), limits)
        except (OSError, OverflowError) as exc:
            raise LiveViewError(f"live view: cannot serve {host}:{port}: {exc}") from exc
        self._context = foxglove.Context()
        self._channels: dict[str, Any] = {
            c.topic: foxglove.Channel(c.topic, schema=c.schema(), context=self._context)
            for c in channels
        }
        try:
            self._server: Any = foxglove.start_server(name=SERVER_NAME, host=_INNER_HOST, port=0,
                                                      context=self._context)
        except Exception as exc:  # the SDK raises its own error types from Rust
            self._close_channels()
            self._guard.close()
            raise LiveViewError(f"live view: no Foxglove server on {_INNER_HOST}: {exc}") from exc
        self._guard.serve(int(self._server.port))
        self.host = host
        self.stop_timed_out = False

    @property
    def port(self) -> int:
        """The public TCP port (the guard's)."""
        return self._guard.port

    @property
    def inner_port(self) -> int:
        """The Foxglove server's own port on 127.0.0.1 (the guard's upstream), 0 once closed."""
        return int(self._server.port) if self._server is not None else 0

    @property
    def client_counts(self) -> dict[str, int]:
        """What the guard did with the clients so far
        (:class:`~rfl_msgs_tools.live.guard.GuardCounts`).
        """
        return self._guard.counts.as_dict()

    @property
    def url(self) -> str:
        """``ws://HOST:PORT``, what the Foxglove app connects to."""
        return f"ws://{self.host}:{self.port}"

    @property
    def is_open(self) -> bool:
        """Whether the server still runs."""
        return self._server is not None

    def wanted(self, topic: str) -> bool:
        """Whether a client subscribes to ``topic`` now (else its messages need no encoding)."""
        channel = self._channels.get(topic)
        return channel is not None and bool(channel.has_sinks())

    def log(self, topic: str, record: dict[str, Any], log_time_ns: int) -> None:
        """Send ``record`` on ``topic``'s channel, logged at ``log_time_ns`` (ns)."""
        self._channels[topic].log(record, log_time=int(log_time_ns))

    def _close_channels(self) -> None:
        for channel in self._channels.values():
            channel.close()

    def _stop_server(self) -> bool:
        """The SDK's ``stop()`` on a daemon thread; whether it ended within the timeout."""
        server, self._server = self._server, None
        stopper = threading.Thread(target=server.stop, name="rfl-live-stop", daemon=True)
        stopper.start()
        stopper.join(STOP_TIMEOUT_S)
        return not stopper.is_alive()

    def close(self) -> None:
        """Stop the server, close the guard and the channels (idempotent; at most about
        ``STOP_TIMEOUT_S + CLOSE_TIMEOUT_S``, 2 s, whatever the clients do).
        """
        if self._server is not None:
            self.stop_timed_out = not self._stop_server()  # its queues go to the guard
            self._guard.close()
            self._close_channels()
