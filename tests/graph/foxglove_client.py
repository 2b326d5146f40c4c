"""A minimal Foxglove WebSocket client for the graph tests (stdlib only).

The Foxglove WebSocket protocol (subprotocol ``foxglove.websocket.v1``, which foxglove-sdk 0.30
names ``foxglove.sdk.v1``: the client offers both, the server picks its own): the server sends
``serverInfo`` and ``advertise`` as JSON text frames; the client sends ``subscribe``; the
server then sends binary ``messageData`` frames: opcode 1, uint32 subscription id, uint64 log
time (ns), payload (all little endian). Only what the tests need: unfragmented frames, no TLS.
"""

from __future__ import annotations

import base64
import json
import os
import socket
import struct
import time
from typing import Any

#: The subprotocols the client offers, newest first.
SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")
#: Opcode of a binary messageData frame.
MESSAGE_DATA = 1
_TEXT, _BINARY, _CLOSE, _PING = 0x1, 0x2, 0x8, 0x9


class FoxgloveClient:
    """Connect to ``ws://host:port``, collect the advertised channels and the messages."""

    def __init__(self, host: str, port: int, timeout_s: float = 10.0,
                 recv_buffer: int | None = None, max_segment: int | None = None) -> None:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                self.sock = socket.socket()
                if recv_buffer is not None:  # a small window: a slow reader fills it soon
                    self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, recv_buffer)
                if max_segment is not None:  # small segments: the server's buffer grows less
                    self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_MAXSEG, max_segment)
                self.sock.settimeout(1.0)
                self.sock.connect((host, port))
                break
            except OSError:
                self.sock.close()
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.05)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((
            f"GET / HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n"
            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
            f"Sec-WebSocket-Version: 13\r\n"
            f"Sec-WebSocket-Protocol: {', '.join(SUBPROTOCOLS)}\r\n\r\n"
        ).encode())
        self._buf = b""
        head = self._read_until(b"\r\n\r\n", deadline).decode()
        assert head.startswith("HTTP/1.1 101"), head
        self.subprotocol = next(p for p in SUBPROTOCOLS if p in head)
        self.server_info: dict[str, Any] | None = None
        self.channels: dict[int, dict[str, Any]] = {}  # channel id -> advertised channel
        self.subscriptions: dict[int, int] = {}  # subscription id -> channel id
        self.messages: list[tuple[int, int, bytes]] = []  # (channel id, log time ns, payload)

    def _read_until(self, marker: bytes, deadline: float) -> bytes:
        """The buffer up to ``marker``, waiting for it until ``deadline`` (monotonic, s)."""
        while marker not in self._buf:
            try:
                self._buf += self._recv()
            except TimeoutError:  # the 1 s socket timeout: a busy server answers later
                if time.monotonic() > deadline:
                    raise
        head, _, self._buf = self._buf.partition(marker)
        return head

    def _recv(self) -> bytes:
        data = self.sock.recv(65536)
        if not data:
            raise ConnectionError("the server closed the connection")
        return data

    def _read(self, n: int) -> bytes:
        while len(self._buf) < n:
            self._buf += self._recv()
        out, self._buf = self._buf[:n], self._buf[n:]
        return out

    def _frame(self) -> tuple[int, bytes]:
        b0, b1 = self._read(2)
        length = b1 & 0x7F
        if length == 126:
            (length,) = struct.unpack(">H", self._read(2))
        elif length == 127:
            (length,) = struct.unpack(">Q", self._read(8))
        return b0 & 0x0F, self._read(length)

    def _send(self, opcode: int, payload: bytes) -> None:
        mask = os.urandom(4)
        n = len(payload)
        head = bytes([0x80 | opcode])
        head += bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + struct.pack(">H", n)
        body = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
        self.sock.sendall(head + mask + body)

    def poll(self, duration_s: float) -> None:
        """Handle frames for ``duration_s`` s (or until the server closes)."""
        until = time.monotonic() + duration_s
        while time.monotonic() < until:
            try:
                opcode, payload = self._frame()
            except TimeoutError:
                continue
            except (ConnectionError, OSError):
                return
            if opcode == _TEXT:
                op = json.loads(payload)
                if op["op"] == "serverInfo":
                    self.server_info = op
                elif op["op"] == "advertise":
                    self.channels.update({c["id"]: c for c in op["channels"]})
            elif opcode == _BINARY and payload[0] == MESSAGE_DATA:
                sub, log_time = struct.unpack_from("<IQ", payload, 1)
                self.messages.append((self.subscriptions[sub], log_time, payload[13:]))
            elif opcode == _PING:
                self._send(0xA, payload)
            elif opcode == _CLOSE:
                return

    def poll_until_advertised(self, n: int, timeout_s: float) -> None:
        """Handle frames until ``n`` channels are advertised (or ``timeout_s`` s passed)."""
        until = time.monotonic() + timeout_s
        while len(self.channels) < n and time.monotonic() < until:
            self.poll(0.1)

    def subscribe_all(self) -> None:
        """Subscribe to every advertised channel (subscription id = channel id)."""
        subs = [{"id": cid, "channelId": cid} for cid in self.channels]
        self.subscriptions.update({cid: cid for cid in self.channels})
        self._send(_TEXT, json.dumps({"op": "subscribe", "subscriptions": subs}).encode())

    def topic_messages(self, topic: str) -> list[tuple[int, dict[str, Any]]]:
        """``(log time ns, decoded JSON)`` of every message received on ``topic``."""
        ids = {cid for cid, c in self.channels.items() if c["topic"] == topic}
        return [(t, json.loads(p)) for cid, t, p in self.messages if cid in ids]

    def close(self) -> None:
        self.sock.close()
