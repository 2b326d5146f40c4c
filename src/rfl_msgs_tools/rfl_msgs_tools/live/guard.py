"""The live view's client guard: the public port, bounded, in front of the Foxglove server.

foxglove-sdk's WebSocket server (0.30) has no handshake timeout, no connection cap and no count
of what it drops for a slow reader, and its ``stop()`` waits for every client task: a TCP
client that never sends its WebSocket handshake, or a subscriber that never reads (its close
frame never leaves), keeps ``stop()`` blocked for good. So the view's server listens on an
ephemeral port of 127.0.0.1 and :class:`ClientGuard` owns the public one, on an asyncio loop of
its own (a daemon thread):

- a connection beyond :attr:`GuardLimits.max_clients` is closed at once (``refused``);
- a client whose HTTP upgrade request is not complete within
  :attr:`GuardLimits.handshake_timeout_s` (or is longer than
  :attr:`GuardLimits.max_request_bytes`) is closed (``handshake_timeouts``,
  ``bad_handshakes``);
- after the handshake, bytes from the client go to the server as they come, and the server's
  WebSocket frames go to the client through a queue of at most
  :attr:`GuardLimits.queue_messages` frames: when a client reads too slowly the oldest whole
  binary message (a ``messageData``) is dropped and counted (``dropped_messages``); a client
  whose queue holds nothing droppable and twice the bound is closed (``slow_clients_closed``);
- :meth:`ClientGuard.close` stops accepting, lets each connection whose server side has ended
  deliver its queue for at most :data:`CLOSE_GRACE_S`, then aborts every connection left
  (nothing waits on a client) and stops the loop within :data:`CLOSE_TIMEOUT_S`.

The server's frames are parsed only for their boundaries (RFC 6455, section 5.2; a server's
frames are unmasked); nothing is decoded. No rclpy, no foxglove.
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
import struct
import threading
from collections import deque
from dataclasses import asdict, dataclass

__all__ = [
    "CLOSE_GRACE_S",
    "CLOSE_TIMEOUT_S",
    "ClientGuard",
    "GuardCounts",
    "GuardLimits",
    "frame_length",
    "take_frames",
]

#: How long :meth:`ClientGuard.close` lets connections deliver what is queued for them, s;
#: then it aborts the rest.
CLOSE_GRACE_S = 0.5
#: How long :meth:`ClientGuard.close` waits for its loop to stop, s.
CLOSE_TIMEOUT_S = 1.0
#: Bytes read from a socket at a time.
_CHUNK = 65536
#: First byte of a final binary frame (FIN set, opcode 2): a whole message, droppable.
_FINAL_BINARY = 0x82
#: End of an HTTP head.
_HEAD_END = b"\r\n\r\n"


@dataclass(frozen=True)
class GuardLimits:
    """The bounds the guard holds its clients to.

    Attributes
    ----------
    max_clients
        Connections served at once (handshaking or connected); one more is closed at once.
    handshake_timeout_s
        Time a new connection has to complete its HTTP upgrade request, s.
    max_request_bytes
        Largest upgrade request, bytes.
    queue_messages
        Frames queued for one client; beyond it the oldest binary message is dropped.
    write_buffer_bytes
        Bytes one client's socket may hold unsent, in the kernel and again in the guard's
        transport, before the queue takes over.
    """

    max_clients: int = 16
    handshake_timeout_s: float = 5.0
    max_request_bytes: int = 16384
    queue_messages: int = 1024
    write_buffer_bytes: int = 65536

    def __post_init__(self) -> None:
        if self.max_clients < 1 or self.queue_messages < 1 or self.max_request_bytes < 64:
            raise ValueError(f"live view: bad client limits {self}")
        if not 0.0 < self.handshake_timeout_s < float("inf"):
            raise ValueError(
                f"live view: handshake timeout must be > 0 s, got {self.handshake_timeout_s}")


@dataclass
class GuardCounts:
    """What the guard did with its clients (counts since it started).

    Attributes
    ----------
    accepted
        Connections taken (within the cap).
    refused
        Connections closed at once: the cap was reached.
    handshake_timeouts
        Connections closed for no complete upgrade request within the timeout.
    bad_handshakes
        Connections that closed, or sent a request too long, before the upgrade.
    connected
        Clients that completed the WebSocket handshake.
    dropped_messages
        Binary messages dropped for clients that read too slowly.
    slow_clients_closed
        Clients closed because their queue held only undroppable frames, twice the bound.
    open_at_close
        Connections (handshaking, or connected and not taking what was queued for them) the
        guard aborted when it closed.
    """

    accepted: int = 0
    refused: int = 0
    handshake_timeouts: int = 0
    bad_handshakes: int = 0
    connected: int = 0
    dropped_messages: int = 0
    slow_clients_closed: int = 0
    open_at_close: int = 0

    def as_dict(self) -> dict[str, int]:
        """JSON-ready copy."""
        return dict(asdict(self))


def frame_length(buf: bytes | bytearray | memoryview, start: int = 0) -> int | None:
    """Length, bytes, of the WebSocket frame at ``buf[start:]`` (header, mask key and
    payload), or None while ``buf`` holds less than its header says.
    """
    size = len(buf) - start
    if size < 2:
        return None
    b1 = buf[start + 1]
    n = b1 & 0x7F
    head = 2
    if n == 126:
        if size < 4:
            return None
        (n,) = struct.unpack_from(">H", buf, start + 2)
        head = 4
    elif n == 127:
        if size < 10:
            return None
        (n,) = struct.unpack_from(">Q", buf, start + 2)
        head = 10
    if b1 & 0x80:
        head += 4
    total = head + n
    return total if size >= total else None


def take_frames(queue: deque[bytes], max_bytes: int) -> bytes:
    """The oldest whole frames of ``queue``, removed from it: at least one, then as many more
    as fit in ``max_bytes`` bytes. One socket write for many frames: each write releases the
    GIL, and a thread that takes it back from a busy interpreter may wait a switch interval
    (5 ms), so a write per frame would let a busy run slow the guard to a few hundred frames
    a second, and keep new clients' handshakes waiting behind them.
    """
    out = [queue.popleft()]
    size = len(out[0])
    while queue and size + len(queue[0]) <= max_bytes:
        frame = queue.popleft()
        out.append(frame)
        size += len(frame)
    return out[0] if len(out) == 1 else b"".join(out)


class _Client:
    """One connection: its sockets and the queue of the server's frames for it."""

    def __init__(self, writer: asyncio.StreamWriter) -> None:
        self.writer = writer
        self.upstream: asyncio.StreamWriter | None = None
        self.queue: deque[bytes] = deque()
        self.ready = asyncio.Event()
        self.upstream_done = False  # the server closed: deliver the queue, then close
        self.overflowed = False  # nothing droppable, twice the bound: close now
        self.aborted_at_close = False  # counted in open_at_close: its end counts nothing more
        self.task: asyncio.Task[None] | None = None

    def abort(self) -> None:
        for w in (self.writer, self.upstream):
            if w is not None:
                w.transport.abort()


class ClientGuard:
    """Bind ``host``:``port``; once :meth:`serve` names the server's port on 127.0.0.1, relay
    each bounded client to it; see the module docstring. Binding first keeps the server's own
    ephemeral port from taking a public port that is free now.

    Parameters
    ----------
    host, port
        Public address (``port`` 0: any free one, :attr:`port` says which).
    limits
        The client bounds.

    Raises
    ------
    OSError
        The public address could not be bound.
    """

    def __init__(self, host: str, port: int, limits: GuardLimits | None = None) -> None:
        self.limits = limits or GuardLimits()
        self.counts = GuardCounts()
        self._upstream_port = 0
        self._clients: set[_Client] = set()
        self._tasks: set[asyncio.Task[None]] = set()
        self._loop = asyncio.new_event_loop()
        try:
            self._server = self._loop.run_until_complete(asyncio.start_server(
                self._serve, host, int(port), limit=self.limits.max_request_bytes,
                backlog=max(128, 2 * self.limits.max_clients), start_serving=False))
        except BaseException:
            self._loop.close()
            raise
        self.port = int(self._server.sockets[0].getsockname()[1])
        self._thread = threading.Thread(target=self._run, name="rfl-live-guard", daemon=True)

    def serve(self, upstream_port: int) -> None:
        """Start accepting clients, relayed to the server on 127.0.0.1:``upstream_port``."""
        self._upstream_port = int(upstream_port)
        self._loop.run_until_complete(self._server.start_serving())
        self._thread.start()

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        try:
            self._loop.run_forever()
        finally:
            self._loop.close()

    # -- one connection ----------------------------------------------------------------------

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        if len(self._clients) >= self.limits.max_clients:
            self.counts.refused += 1
            writer.transport.abort()
            return
        self.counts.accepted += 1
        client = _Client(writer)
        self._clients.add(client)
        task = client.task = asyncio.current_task()
        if task is not None:
            self._tasks.add(task)
        try:
            await self._relay(client, reader)
        except (OSError, asyncio.IncompleteReadError, asyncio.CancelledError):
            pass  # the client or the server went, or the guard is closing: nothing to report
        finally:
            self._clients.discard(client)
            client.abort()
            if task is not None:
                self._tasks.discard(task)

    async def _relay(self, client: _Client, reader: asyncio.StreamReader) -> None:
        limits = self.limits
        try:
            request = await asyncio.wait_for(reader.readuntil(_HEAD_END),
                                             limits.handshake_timeout_s)
        except TimeoutError:
            if not client.aborted_at_close:
                self.counts.handshake_timeouts += 1
            return
        except (asyncio.IncompleteReadError, asyncio.LimitOverrunError, OSError):
            if not client.aborted_at_close:  # its end may be in flight as the guard closes
                self.counts.bad_handshakes += 1
            return
        up_reader, client.upstream = await asyncio.open_connection(
            "127.0.0.1", self._upstream_port, limit=limits.max_request_bytes)
        client.upstream.write(request)
        head = await asyncio.wait_for(self._response_head(up_reader), limits.handshake_timeout_s)
        end = head.index(_HEAD_END) + len(_HEAD_END)
        response, leftover = bytes(head[:end]), bytes(head[end:])
        client.writer.write(response)
        if not response.startswith(b"HTTP/1.1 101"):
            await asyncio.wait_for(client.writer.drain(), limits.handshake_timeout_s)
            return
        self.counts.connected += 1
        client.writer.transport.set_write_buffer_limits(high=limits.write_buffer_bytes)
        sock = client.writer.get_extra_info("socket")
        if sock is not None:  # a fixed kernel buffer: no autotuning to megabytes
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, limits.write_buffer_bytes)
        ends = [asyncio.create_task(self._to_server(reader, client.upstream)),
                asyncio.create_task(self._to_client(client))]
        tasks = [*ends, asyncio.create_task(self._from_server(up_reader, client, leftover))]
        try:  # the client left, or its queue is delivered after the server's end, or overflowed
            await asyncio.wait(ends, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)

    @staticmethod
    async def _response_head(up_reader: asyncio.StreamReader) -> bytearray:
        """The server's bytes up to and past the end of its HTTP head (frames may follow)."""
        buf = bytearray()
        while _HEAD_END not in buf:
            data = await up_reader.read(_CHUNK)
            if not data:
                raise asyncio.IncompleteReadError(bytes(buf), None)
            buf += data
        return buf

    @staticmethod
    async def _to_server(reader: asyncio.StreamReader, upstream: asyncio.StreamWriter) -> None:
        """The client's bytes, as they come (the server reads them promptly)."""
        while data := await reader.read(_CHUNK):
            upstream.write(data)
            await upstream.drain()

    async def _from_server(self, up_reader: asyncio.StreamReader, client: _Client,
                           leftover: bytes) -> None:
        """The server's frames into the client's bounded queue; never waits on the client."""
        buf = bytearray(leftover)
        bound = self.limits.queue_messages
        try:
            while True:
                at = 0
                while (n := frame_length(buf, at)) is not None:
                    client.queue.append(bytes(buf[at:at + n]))
                    at += n
                    if len(client.queue) > bound and not self._drop_one(client.queue):
                        if len(client.queue) > 2 * bound:
                            self.counts.slow_clients_closed += 1
                            client.overflowed = True
                            return
                del buf[:at]
                client.ready.set()
                data = await up_reader.read(_CHUNK)
                if not data:
                    return
                buf += data
        finally:
            client.upstream_done = True
            client.ready.set()

    def _drop_one(self, queue: deque[bytes]) -> bool:
        """Drop the oldest whole binary message of ``queue``; False if it holds none."""
        for i, frame in enumerate(queue):
            if frame[0] == _FINAL_BINARY:
                del queue[i]
                self.counts.dropped_messages += 1
                return True
        return False

    @staticmethod
    async def _to_client(client: _Client) -> None:
        """The queue to the client, as fast as it reads (the socket's buffer bounds it); once
        the server's side ended, the rest of the queue, then the connection's close.
        """
        writer = client.writer
        while not client.overflowed:
            await client.ready.wait()
            client.ready.clear()
            while client.queue and not client.overflowed:
                writer.write(take_frames(client.queue, _CHUNK))
                await writer.drain()
            if client.upstream_done and not client.queue:
                writer.close()
                await writer.wait_closed()  # all of it sent (or the guard's close aborts it)
                return

    # -- life ---------------------------------------------------------------------------------

    @property
    def is_open(self) -> bool:
        """Whether the guard still serves."""
        return not self._loop.is_closed() and self._thread.is_alive()

    async def _shutdown(self) -> None:
        self._server.close()
        relaying = [c.task for c in self._clients if c.upstream is not None and c.task]
        if relaying:  # those whose server side ended deliver what is queued for them
            await asyncio.wait(relaying, timeout=CLOSE_GRACE_S)
        self.counts.open_at_close += len(self._clients)
        for client in list(self._clients):
            client.aborted_at_close = True
            client.abort()
        for task in list(self._tasks):
            task.cancel()
        with contextlib.suppress(Exception):
            await asyncio.wait_for(asyncio.gather(*self._tasks, return_exceptions=True),
                                   CLOSE_TIMEOUT_S / 2)

    def close(self) -> None:
        """Abort every connection and stop serving (idempotent; at most about
        :data:`CLOSE_TIMEOUT_S`).
        """
        if not self._thread.is_alive():  # never served, or closed
            if not self._loop.is_closed() and not self._loop.is_running():
                self._server.close()
                self._loop.close()
            return
        done = asyncio.run_coroutine_threadsafe(self._shutdown(), self._loop)
        with contextlib.suppress(Exception):
            done.result(CLOSE_TIMEOUT_S)
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(CLOSE_TIMEOUT_S)
