"""The live view's client bounds (:mod:`rfl_msgs_tools.live.guard`) on a real Foxglove server.

A :class:`~rfl_msgs_tools.live.server.LiveServer` in this process, its clients raw sockets or the
graph tests' stdlib Foxglove client: the cap refuses, the handshake timeout closes, a subscriber
that never reads loses its oldest messages (counted) while a reader gets the newest, and
``close()`` returns whatever the clients do, even one connected straight to the inner server
(whose ``stop()`` then outlasts its timeout and is left to its daemon thread).
"""

from __future__ import annotations

import contextlib
import socket
import struct
import sys
import threading
import time
from collections import deque
from pathlib import Path

import pytest

from rfl_msgs_tools.live.channels import JOINT_STATES, LIVE_CHANNELS
from rfl_msgs_tools.live.guard import ClientGuard, GuardLimits, frame_length, take_frames
from rfl_msgs_tools.live.server import LiveServer

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "graph"))
from foxglove_client import FoxgloveClient  # noqa: E402 - the graph tests' client

#: Long enough for a closed socket to read as closed on a loaded machine, s.
READ_TIMEOUT_S = 20.0
#: Padding of each message: 1 kB.
PAD = "x" * 1000
#: Time for the Foxglove server to accept a connection on a loaded machine, s.
ACCEPT_WAIT_S = 2.0


def _closed_by_server(sock: socket.socket) -> bool:
    """Whether the server closes ``sock`` (EOF or reset) before :data:`READ_TIMEOUT_S`."""
    sock.settimeout(READ_TIMEOUT_S)
    try:
        return sock.recv(1) == b""
    except ConnectionResetError:
        return True
    except TimeoutError:
        return False


def test_frame_length_of_each_header_form() -> None:
    assert frame_length(b"\x82") is None
    assert frame_length(bytes([0x82, 5]) + b"abc") is None
    assert frame_length(bytes([0x82, 5]) + b"abcde") == 7
    assert frame_length(bytes([0x81, 0x85]) + b"mask" + b"abcde") == 11  # masked
    assert frame_length(bytes([0x82, 126]) + struct.pack(">H", 300) + bytes(300)) == 304
    assert frame_length(bytes([0x82, 127]) + struct.pack(">Q", 70000) + bytes(10)) is None
    assert frame_length(bytes([0x82, 127]) + struct.pack(">Q", 7) + bytes(7)) == 17


def test_take_frames_takes_whole_frames_up_to_the_bound() -> None:
    queue = deque([b"a" * 10, b"b" * 20, b"c" * 30, b"d" * 100])
    assert take_frames(queue, 60) == b"a" * 10 + b"b" * 20 + b"c" * 30
    assert take_frames(queue, 60) == b"d" * 100  # one frame larger than the bound goes whole
    assert not queue


def _toy_upstream(frames: bytes) -> tuple[socket.socket, threading.Thread]:
    """A server on 127.0.0.1 that answers one upgrade request with 101 and ``frames`` at once,
    then waits for its client to hang up.
    """
    listener = socket.create_server(("127.0.0.1", 0))

    def serve() -> None:
        conn, _ = listener.accept()
        with conn:
            while b"\r\n\r\n" not in conn.recv(65536):
                pass
            conn.sendall(b"HTTP/1.1 101 Switching Protocols\r\n\r\n" + frames)
            conn.settimeout(READ_TIMEOUT_S)
            with contextlib.suppress(OSError):
                while conn.recv(65536):
                    pass

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    return listener, thread


def test_queued_frames_reach_a_reader_in_few_writes(monkeypatch) -> None:
    """The guard writes what is queued for a client in batches, not a socket write per frame:
    each write gives the GIL away, so per-frame writes let a busy run slow the guard (and the
    handshakes of new clients waiting behind it) to a few hundred frames a second.
    """
    n = GuardLimits().queue_messages - 24  # all queued at once, none dropped
    frame = bytes([0x82, 8]) + b"\x01payload"[:8]
    listener, upstream = _toy_upstream(frame * n)
    sends: list[int] = []
    real_send = socket.socket.send

    def counted_send(sock: socket.socket, data, *args):
        if threading.current_thread().name == "rfl-live-guard":
            sends.append(len(data))
        return real_send(sock, data, *args)

    monkeypatch.setattr(socket.socket, "send", counted_send)
    guard = ClientGuard("127.0.0.1", 0)
    guard.serve(listener.getsockname()[1])
    client = socket.create_connection(("127.0.0.1", guard.port))
    try:
        client.sendall(b"GET / HTTP/1.1\r\nUpgrade: websocket\r\n\r\n")
        client.settimeout(READ_TIMEOUT_S)
        got = b""
        while got.count(frame) < n:
            data = client.recv(65536)
            assert data, (got.count(frame), guard.counts)
            got += data
    finally:
        client.close()
        guard.close()
        listener.close()
        upstream.join(READ_TIMEOUT_S)
    assert got.endswith(frame * n)
    assert guard.counts.connected == 1 and guard.counts.dropped_messages == 0
    assert len(sends) <= n // 10, len(sends)  # measured before batching: one per frame


def test_limits_refuse_nonsense() -> None:
    with pytest.raises(ValueError, match="handshake timeout"):
        GuardLimits(handshake_timeout_s=0.0)
    with pytest.raises(ValueError, match="client limits"):
        GuardLimits(max_clients=0)


def test_cap_refuses_and_handshake_timeout_closes() -> None:
    server = LiveServer("127.0.0.1", 0, LIVE_CHANNELS,
                        GuardLimits(max_clients=2, handshake_timeout_s=0.5))
    try:
        first, second = (socket.create_connection(("127.0.0.1", server.port)) for _ in range(2))
        assert _closed_by_server(first) and _closed_by_server(second)  # timed out
        held = [socket.create_connection(("127.0.0.1", server.port)) for _ in range(2)]
        # the cap counts connections, handshaking or not: the third goes at once
        deadline = time.monotonic() + READ_TIMEOUT_S
        while server.client_counts["accepted"] < 4 and time.monotonic() < deadline:
            time.sleep(0.01)
        third = socket.create_connection(("127.0.0.1", server.port))
        assert _closed_by_server(third)
        counts = server.client_counts
        assert counts["refused"] == 1 and counts["handshake_timeouts"] >= 2
    finally:
        server.close()
    for s in (first, second, third, *held):
        s.close()
    assert counts["connected"] == 0 and counts["dropped_messages"] == 0


def test_a_client_leaving_as_the_guard_closes_is_counted_once() -> None:
    """Handshaking clients that hang up while the guard closes: each accepted connection ends
    in exactly one count (their EOF may reach the guard after it counted them open at close).
    """
    for _ in range(10):
        guard = ClientGuard("127.0.0.1", 0)
        guard.serve(1)  # no client gets past the handshake: the upstream is never dialled
        clients = [socket.create_connection(("127.0.0.1", guard.port)) for _ in range(8)]
        deadline = time.monotonic() + READ_TIMEOUT_S
        while guard.counts.accepted < len(clients) and time.monotonic() < deadline:
            time.sleep(0.01)
        for c in clients:
            c.shutdown(socket.SHUT_WR)  # EOF before the upgrade request is complete
        guard.close()
        for c in clients:
            c.close()
        counts = guard.counts
        assert counts.accepted == len(clients)
        assert counts.accepted == (counts.handshake_timeouts + counts.bad_handshakes
                                   + counts.open_at_close), counts


def test_slow_reader_drops_and_counts_while_a_reader_is_served() -> None:
    server = LiveServer("127.0.0.1", 0, LIVE_CHANNELS, GuardLimits(queue_messages=16))
    slow = FoxgloveClient("127.0.0.1", server.port, recv_buffer=4096, max_segment=536)
    reader = FoxgloveClient("127.0.0.1", server.port)
    try:
        for client in (slow, reader):
            client.poll_until_advertised(len(LIVE_CHANNELS), READ_TIMEOUT_S)
            client.subscribe_all()
        while not server.wanted(JOINT_STATES.topic):
            reader.poll(0.05)
        reader.poll(0.5)  # both subscriptions reach the server
        n = 20000
        for k in range(n):  # some 20 MB: far beyond the slow one's buffers
            server.log(JOINT_STATES.topic, {"t_s": k * 1e-3, "theta_deg": 1.0, "pad": PAD}, k)
        last = []
        while not last or last[-1][1]["t_s"] < (n - 1) * 1e-3:
            before = len(reader.messages)
            reader.poll(0.5)
            last = reader.topic_messages(JOINT_STATES.topic)
            if len(reader.messages) == before:
                break
    finally:
        server.close()
        slow.close()
        reader.close()
    counts = server.client_counts
    assert last and last[-1][0] == n - 1  # the reader got the newest message
    assert counts["connected"] == 2 and counts["dropped_messages"] > 0
    assert counts["slow_clients_closed"] == 0 and 1 <= counts["open_at_close"] <= 2  # the slow one
    assert server.stop_timed_out is False


def test_close_returns_with_a_client_of_the_inner_server() -> None:
    """A client the guard never saw keeps the SDK's ``stop()`` waiting: close returns anyway."""
    server = LiveServer("127.0.0.1", 0)
    direct = socket.create_connection(("127.0.0.1", server.inner_port))
    time.sleep(ACCEPT_WAIT_S)  # the server takes the connection (it has no count to poll)
    try:
        server.close()
    finally:
        direct.close()
    assert server.stop_timed_out is True and not server.is_open
