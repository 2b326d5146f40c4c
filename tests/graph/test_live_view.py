"""``rfl hil --live``: a Foxglove client sees the lock-step run while it runs.

A short lock-step step run with the live view on a free port, in each layout; a stdlib
WebSocket client (:mod:`foxglove_client`) subscribes to every advertised channel as soon as the
server is up and checks what arrives: the five channels with their JSON schemas, θ rising
towards the 20 deg step, the applied voltage within the ±10 V amplifier, log times equal to the
samples' stamps and in order, and the loop statistics.

Misbehaving clients (docs/live_view.md, Clients; docs/faults.md): a TCP client that never sends
its WebSocket handshake, five subscribers that never read, 201 raw connections. Each is held
against a long run stopped by SIGINT mid-run: the process exits (130) within
:data:`HANG_BOUND_S` of the signal, a hang detector on a loaded machine, not the guarantee, and
its summary counts what the view did with the clients.
"""

from __future__ import annotations

import json
import re
import signal
import socket
import subprocess
import threading
import time

import pytest
from foxglove_client import FoxgloveClient
from node_processes import end_group, finish_rfl, start_rfl

from rfl_msgs_tools.live.channels import LIVE_CHANNELS
from rfl_msgs_tools.live.guard import GuardLimits
from rfl_plant_sim.common.exit_codes import EXIT_INTERRUPTED

pytestmark = pytest.mark.graph

#: Simulated run length, s: seconds of wall clock, so a client connected at start-up joins it
#: well before its end. The run does not wait for the client: what it misses of the start
#: depends on the host's load, and the test asserts only what holds whatever it missed.
DURATION_S = 20.0
#: Sample period of the paper model, s.
DT_S = 0.002
#: Upper bound of one run on a loaded 2-core machine, s.
RUN_TIMEOUT_S = 120.0
#: Simulated length of a run stopped by SIGINT: far longer than the test.
LONG_DURATION_S = 600.0
#: Exit within this long of SIGINT, s: a hang detector (measured: well under 2 s).
HANG_BOUND_S = 30.0
#: Length of a real-time run that ends by itself with clients connected, s.
ENDING_RUN_S = 8.0
#: Up to the plant's start, s (a loaded 2-core machine).
START_TIMEOUT_S = 90.0
#: Run time after the start before SIGINT, s, for the clients' part to happen.
RUN_BEFORE_SIGINT_S = 3.0
#: The view's default client bounds (what ``rfl hil --live`` uses).
LIMITS = GuardLimits()
#: A slow reader's TCP: a 4 KiB receive window and 536-byte segments (the server's send
#: buffer then stays near its initial size, tens of kB, instead of growing to MiB on loopback).
SLOW_WINDOW_BYTES, SLOW_SEGMENT_BYTES = 4096, 536
#: Bytes each slow reader is sent before SIGINT: beyond what its socket buffers and a
#: WebSocket server's write buffer hold, so a server that waits for such a client to take its
#: close frame waits for good.
SLOW_READER_BYTES = 2**20


def _payload_bytes(client: FoxgloveClient) -> int:
    """Bytes of the messages ``client`` received."""
    return sum(len(payload) for _, _, payload in client.messages)


def end_rfl(proc: subprocess.Popen) -> None:
    """End what is left of a :func:`start_rfl` process group (nothing, normally)."""
    if proc.poll() is None:
        end_group(proc.pid)
    for pipe in (proc.stdout, proc.stderr):
        if pipe is not None:
            pipe.close()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.parametrize("layout", ["single", "multi"])
def test_live_view_streams_a_lockstep_run(tmp_path, layout: str) -> None:
    port = _free_port()
    summary_path = tmp_path / "summary.json"
    proc = start_rfl(["hil", "--controller", "lqr", "--scenario", "step", "--duration",
                      str(DURATION_S), "--out", tmp_path / "bag", "--layout", layout,
                      "--live", "--live-port", str(port), "--summary-json", summary_path])
    client = None
    try:
        client = FoxgloveClient("127.0.0.1", port, timeout_s=60.0)
        until = time.monotonic() + START_TIMEOUT_S
        while len(client.channels) < len(LIVE_CHANNELS) and time.monotonic() < until:
            client.poll(0.1)
        client.subscribe_all()
        while proc.poll() is None:
            client.poll(0.2)
        client.poll(RUN_TIMEOUT_S)  # what is still in the socket, until the server's close
    finally:
        run = finish_rfl(proc, RUN_TIMEOUT_S)
        if client is not None:
            client.close()
    assert run.returncode == 0, run.stderr[-3000:]
    assert f"lqr/step lockstep: {int(DURATION_S / DT_S)} samples" in run.stdout
    view = json.loads(summary_path.read_text())["live_view"]

    assert client.server_info is not None and client.server_info["name"] == "rfl-hil live view"
    advertised = {c["topic"]: c for c in client.channels.values()}
    assert set(advertised) == {c.topic for c in LIVE_CHANNELS}
    for channel in LIVE_CHANNELS:
        assert advertised[channel.topic]["encoding"] == "json"
        assert advertised[channel.topic]["schemaName"] == channel.schema_name

    states = client.topic_messages("/rfl/joint_states")
    assert states, "the client saw no sample of the run"
    times = [t for t, _ in states]
    assert times == sorted(times) and len(set(times)) == len(times)
    dt_ns = int(DT_S * 1e9)
    if view["dropped_messages"] == 0:  # from its first sample on: every one, once, in order
        assert times == list(range(times[0], times[0] + dt_ns * len(times), dt_ns)), view
    for t, msg in states:
        assert t == round(msg["t_s"] * 1e9)  # log time = header stamp (simulated time)
        assert abs(msg["alpha_deg"]) < 10.0
    assert 15.0 < states[-1][1]["theta_deg"] < 25.0  # tracking the 20 deg step
    last_ns = int(DURATION_S / DT_S - 1) * dt_ns
    assert states[-1][0] <= last_ns
    # a client that took all that was queued for it, and lost nothing to the slow-reader
    # bound, has the last sample; one the view's close aborted may not (docs/live_view.md)
    if view["open_at_close"] == 0 and view["dropped_messages"] == 0:
        assert states[-1][0] == last_ns, view

    volts = client.topic_messages("/rfl/voltage")
    assert volts
    assert all(m["voltage_v"] is not None for _, m in volts)  # finite commands
    assert all(-10.0 <= m["u_prev_v"] <= 10.0 for _, m in states)  # applied: saturated
    assert max(abs(m["voltage_v"]) for _, m in volts) > 0.5  # the step was commanded
    assert [t for t, _ in volts] == sorted(t for t, _ in volts)

    refs = client.topic_messages("/rfl/reference")
    assert refs and refs[-1][1]["theta_ref_deg"] == pytest.approx(20.0)

    stats = [m for _, m in client.topic_messages("/rfl/loop_stats")]
    assert stats, "no loop statistics"  # 1 Hz of wall clock: at least one in a run
    counts = [m["samples"] for m in stats]
    assert counts == sorted(counts) and 0 < counts[-1] <= DURATION_S / DT_S
    assert all(m["mode"] == "lockstep" and m["late_commands"] == 0 for m in stats)
    assert not any(m["final"] for m in stats[:-1])
    if stats[-1]["final"]:  # what a client gets in the close's grace depends on the host's load
        assert counts[-1] == DURATION_S / DT_S, stats[-1]
    if layout == "single":  # the view takes the plant's final statistics before it closes
        assert view["final_stats"] is True


class _Run:
    """A long ``rfl hil --live`` run with a summary JSON; its stderr read as it comes."""

    def __init__(self, tmp_path, mode: str, layout: str = "single",
                 duration_s: float = LONG_DURATION_S) -> None:
        self.port = _free_port()
        self.summary_path = tmp_path / "summary.json"
        self.proc = start_rfl(["hil", "--controller", "lqr", "--scenario", "step", "--mode", mode,
                               "--layout", layout, "--duration", str(duration_s),
                               "--out", tmp_path / "bag",
                               "--live", "--live-port", str(self.port),
                               "--summary-json", self.summary_path])
        self.stderr: list[str] = []
        self.started = threading.Event()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stderr:
            self.stderr.append(line)
            if line.startswith("rfl hil: running"):
                self.started.set()

    def connect_raw(self) -> socket.socket:
        """A TCP connection to the view's port, once it listens."""
        deadline = time.monotonic() + START_TIMEOUT_S
        while True:
            try:
                return socket.create_connection(("127.0.0.1", self.port), timeout=1.0)
            except OSError:
                assert self.proc.poll() is None, "".join(self.stderr)[-3000:]
                assert time.monotonic() < deadline, "the live view did not listen"
                time.sleep(0.05)

    def join_stderr(self) -> None:
        """Once the process has exited: wait until its stderr is read to the end."""
        self._reader.join(HANG_BOUND_S)
        assert not self._reader.is_alive(), "stderr still open after the exit"

    def wait_started(self) -> None:
        deadline = time.monotonic() + START_TIMEOUT_S
        while not self.started.wait(0.2):
            assert self.proc.poll() is None and time.monotonic() < deadline, (
                f"exit code {self.proc.poll()}, no start:\n{''.join(self.stderr)[-3000:]}")

    def interrupt(self, sig: signal.Signals = signal.SIGINT,
                  ) -> tuple[subprocess.CompletedProcess, dict]:
        """``sig`` (SIGINT or SIGTERM); the exit (within HANG_BOUND_S, else the group is ended
        and the test fails) and the summary JSON.
        """
        self.proc.send_signal(sig)
        try:
            self.proc.wait(HANG_BOUND_S)
        except subprocess.TimeoutExpired:
            end_group(self.proc.pid)
            raise AssertionError(f"rfl hil --live still running {HANG_BOUND_S:g} s after "
                                 f"{sig.name}:\n{''.join(self.stderr)[-3000:]}") from None
        self.join_stderr()
        run = subprocess.CompletedProcess(self.proc.args, self.proc.returncode,
                                          self.proc.stdout.read(), "".join(self.stderr))
        err = run.stderr[-3000:]
        assert run.returncode == EXIT_INTERRUPTED, err
        assert "(interrupted)" in run.stdout, err
        summary = json.loads(self.summary_path.read_text())
        assert summary["interrupted"] is True and summary["samples"] > 0
        return run, summary


def _handshaking_only(counts: dict) -> None:
    """No client got through the handshake; every accepted one is accounted for."""
    assert counts["connected"] == 0 and counts["dropped_messages"] == 0
    assert counts["accepted"] == (counts["handshake_timeouts"] + counts["bad_handshakes"]
                                  + counts["open_at_close"])
    assert counts["stop_timed_out"] is False


@pytest.mark.parametrize(("mode", "layout", "sig"),
                         [("lockstep", "single", signal.SIGINT),
                          ("realtime", "single", signal.SIGTERM),
                          ("lockstep", "multi", signal.SIGTERM)])
def test_idle_tcp_client_cannot_hold_the_run(tmp_path, mode: str, layout: str,
                                             sig: signal.Signals) -> None:
    """A client that connects and never sends its WebSocket handshake (with ``--layout multi``
    the view is a process of its own, which hands its counts to the launcher), the run ended
    by SIGINT or SIGTERM.
    """
    run = _Run(tmp_path, mode, layout)
    idle = None
    try:
        idle = run.connect_raw()
        run.wait_started()
        time.sleep(RUN_BEFORE_SIGINT_S)
        _, summary = run.interrupt(sig)
    finally:
        if idle is not None:
            idle.close()
        end_rfl(run.proc)
    counts = summary["live_view"]
    assert counts["accepted"] == 1 and counts["refused"] == 0
    assert counts["handshake_timeouts"] + counts["open_at_close"] == 1
    _handshaking_only(counts)


def test_subscribers_that_never_read_cannot_hold_the_run(tmp_path) -> None:
    """Five clients subscribe to every channel and never read again; a sixth reads on. The
    slow ones lose their oldest messages (counted), the reader is served, SIGINT ends it.
    """
    run = _Run(tmp_path, "lockstep")
    slow: list[FoxgloveClient] = []
    reader = None
    try:
        run.connect_raw().close()  # the port listens
        for _ in range(5):
            client = FoxgloveClient("127.0.0.1", run.port, timeout_s=START_TIMEOUT_S,
                                    recv_buffer=SLOW_WINDOW_BYTES,
                                    max_segment=SLOW_SEGMENT_BYTES)
            client.poll_until_advertised(len(LIVE_CHANNELS), START_TIMEOUT_S)
            client.subscribe_all()
            slow.append(client)
        reader = FoxgloveClient("127.0.0.1", run.port, timeout_s=START_TIMEOUT_S)
        reader.poll_until_advertised(len(LIVE_CHANNELS), START_TIMEOUT_S)
        reader.subscribe_all()
        run.wait_started()
        # SIGINT once each slow one was sent more than any socket buffers and the view's queue
        # hold: what the reader got
        until = time.monotonic() + START_TIMEOUT_S
        while (_payload_bytes(reader) < SLOW_READER_BYTES
               and time.monotonic() < until and run.proc.poll() is None):
            reader.poll(0.2)
        received = len(reader.messages)
        assert _payload_bytes(reader) >= SLOW_READER_BYTES, "".join(run.stderr)[-3000:]
        _, summary = run.interrupt()
    finally:
        for client in [*slow, *([reader] if reader else [])]:
            client.close()
        end_rfl(run.proc)
    counts = summary["live_view"]
    assert counts["accepted"] == 7 and counts["connected"] == 6  # the probe, 5 slow, reader
    assert counts["refused"] == 0 and counts["slow_clients_closed"] == 0
    assert counts["dropped_messages"] > 0
    assert 5 <= counts["open_at_close"] <= 6  # the slow ones at least: aborted at the end
    assert counts["stop_timed_out"] is False
    assert counts["sent"]["/rfl/joint_states"] >= received / len(LIVE_CHANNELS)


def test_201_raw_connections_cannot_hold_the_run(tmp_path) -> None:
    """201 TCP connections at once, none handshaking: the cap refuses those beyond it."""
    run = _Run(tmp_path, "lockstep")
    conns: list[socket.socket] = []
    try:
        run.connect_raw().close()
        for _ in range(201):
            s = socket.socket()
            s.setblocking(False)
            s.connect_ex(("127.0.0.1", run.port))
            conns.append(s)
        run.wait_started()
        time.sleep(RUN_BEFORE_SIGINT_S)
        _, summary = run.interrupt()
    finally:
        for s in conns:
            s.close()
        end_rfl(run.proc)
    counts = summary["live_view"]
    assert counts["refused"] > 0
    assert counts["open_at_close"] <= LIMITS.max_clients
    assert counts["accepted"] + counts["refused"] <= 202  # the probe and the 201
    _handshaking_only(counts)


def test_clients_cannot_hold_a_run_past_its_end(tmp_path) -> None:
    """A real-time run that ends by itself, with an idle TCP client and a subscriber that never
    reads still connected (both join at start-up, seconds before the run's end): the process
    exits (0) with every sample the plant stepped in its summary.
    """
    run = _Run(tmp_path, "realtime", duration_s=ENDING_RUN_S)
    slow = idle = None
    try:
        idle = run.connect_raw()
        slow = FoxgloveClient("127.0.0.1", run.port, timeout_s=START_TIMEOUT_S,
                              recv_buffer=SLOW_WINDOW_BYTES, max_segment=SLOW_SEGMENT_BYTES)
        slow.poll_until_advertised(len(LIVE_CHANNELS), START_TIMEOUT_S)
        slow.subscribe_all()
        try:
            run.proc.wait(ENDING_RUN_S + START_TIMEOUT_S + HANG_BOUND_S)
        except subprocess.TimeoutExpired:
            raise AssertionError("rfl hil --live outlived its run:\n"
                                 + "".join(run.stderr)[-3000:]) from None
        run.join_stderr()
    finally:
        for client in (slow, idle):
            if client is not None:
                client.close()
        end_rfl(run.proc)
    assert run.proc.returncode == 0, "".join(run.stderr)[-3000:]
    summary = json.loads(run.summary_path.read_text())
    assert summary["interrupted"] is False
    # every sample the plant stepped is in the bag (a busy host steps fewer in the 8 s)
    (finished,) = re.findall(r"finished after (\d+) samples", "".join(run.stderr))
    assert summary["samples"] == int(finished) > 0
    counts = summary["live_view"]
    assert counts["accepted"] == 2 and counts["connected"] == 1  # idle, slow
    assert counts["stop_timed_out"] is False
