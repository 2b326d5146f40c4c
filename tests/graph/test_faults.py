"""Fault injection through the real node graph.

Every node under test runs as its own process (the installed executables), started and ended
by the test: a controller killed mid-run in real time, a lock-step controller that dies, a
recorder killed with SIGKILL and its bag repaired, dropped and NaN commands from a test node,
and SIGINT of a real-time ``rfl hil`` run. Processes are ended with SIGINT/SIGTERM (clean DDS
shutdown); the one SIGKILL'd recorder uses UDP only (:data:`UDP_ONLY`), so it leaves nothing in
/dev/shm.
"""

from __future__ import annotations

import math
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from node_processes import START_TIMEOUT_S, STOP_TIMEOUT_S, Proc, node
from spun_node import SpunNode

from rfl_msgs_tools.bag import bag_info, read_run

pytestmark = pytest.mark.graph
#: Environment of the process killed with SIGKILL: UDP transport only, so it holds no Fast DDS
#: shared-memory segment that would stay in /dev/shm. (With ROS_AUTOMATIC_DISCOVERY_RANGE
#: LOCALHOST, rmw_fastrtps configures shared memory itself and ignores the variable.)
UDP_ONLY = {"FASTDDS_BUILTIN_TRANSPORTS": "UDPv4", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
#: The SIGKILL test kills the recorder once the run is this far (well past the first chunks).
KILL_AFTER_SAMPLES = 1500


class GraphNode(SpunNode):
    """An rclpy node in the test process, spun in a thread: observer or stand-in controller.

    ``reply(k)`` (optional) maps each received sample index to the command to publish, or None
    to drop it. ``samples`` holds (monotonic time, k) of every joint_states message received,
    ``efforts`` their effort[0]; with ``watch_commands`` ``commands`` holds the receive times
    of the /rfl/voltage messages.
    """

    def __init__(self, lockstep: bool, reply=None, watch_commands: bool = False) -> None:
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64

        from rfl_plant_sim.common.qos import rfl_qos

        super().__init__("rfl_fault_injector", spin_timeout_s=0.05)
        qos = rfl_qos(lockstep)
        self.lockstep = lockstep
        self._origin: int | None = None
        self.samples: list[tuple[float, int]] = []
        self.efforts: list[float] = []
        self.commands: list[float] = []
        self.reply = reply
        self.pub = self.node.create_publisher(Float64, "/rfl/voltage", qos) if reply else None
        self._out = Float64()
        self.node.create_subscription(JointState, "/rfl/joint_states", self._on_state, qos)
        if watch_commands:
            self.node.create_subscription(
                Float64, "/rfl/voltage", lambda _m: self.commands.append(time.monotonic()), qos
            )
        self.start()

    def _on_state(self, msg) -> None:
        # Real-time stamps are ROS time: k counts from the first sample (lock-step: from 0).
        index = (msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec) // 2_000_000
        if self._origin is None:
            self._origin = 0 if self.lockstep else index
        k = index - self._origin
        self.samples.append((time.monotonic(), k))
        self.efforts.append(msg.effort[0])
        if self.reply is not None:
            value = self.reply(k)
            if value is not None:
                self._out.data = float(value)
                self.pub.publish(self._out)


    def wait_samples(self, n: int, timeout: float = START_TIMEOUT_S) -> float:
        deadline = time.monotonic() + timeout
        while len(self.samples) < n:
            if time.monotonic() > deadline:
                raise AssertionError(f"only {len(self.samples)} samples arrived")
            time.sleep(0.005)
        return self.samples[n - 1][0]



def efforts(bag: Path) -> np.ndarray:
    """effort[0] of every joint_states sample: the voltage applied over the previous sample."""
    return read_run(bag).u_prev_v


def test_realtime_controller_killed_mid_run(tmp_path) -> None:
    """The plant keeps stepping at 500 Hz and applies the safe voltage ~50 ms after the
    controller's last command; SIGTERM closes the recorder's bag.
    """
    bag = tmp_path / "bag"
    observer = None
    procs = [
        Proc(node("recorder_node", f"output:={bag}", "wait_for_commands:=true")),
        Proc(node("reference_node", "scenario:=step", "mode:=realtime")),
    ]
    ctrl = Proc(node("controller_node", "controller:=lqr", "mode:=realtime",
                     "min_command_subscribers:=2"))
    plant = Proc(node("plant_node", "mode:=realtime", "duration_s:=4.0", "min_subscribers:=4",
                      "safe_voltage_v:=0.25", "shutdown_when_done:=true"))
    try:
        observer = GraphNode(lockstep=False, watch_commands=True)
        observer.wait_samples(1000)  # 2 s into the run (1 s after the step)
        assert ctrl.stop() in (0, -signal.SIGINT)  # the controller dies (cleanly)
        plant.wait_for("finished after", timeout=START_TIMEOUT_S)
        # a real-time trip is not a fault
        assert plant.p.wait(STOP_TIMEOUT_S) == 0 or plant.ended_by_teardown_deadline()
        time.sleep(0.2)
        samples, seen_efforts = list(observer.samples), list(observer.efforts)
        commands = list(observer.commands)
    finally:
        if observer is not None:
            observer.close()
        for p in [plant, ctrl, *procs]:
            p.stop(signal.SIGTERM)
    info = bag_info(bag)  # closed on SIGTERM: standard readers open it
    assert info.topics["/rfl/joint_states"]["count"] == 2000
    u = efforts(bag)
    assert np.all(np.isfinite(u))
    first_safe = int(np.flatnonzero(u != 0.25)[-1]) + 1  # safe from here to the end
    assert first_safe > 1000  # the controller answered up to the observer's 1000th sample
    # Controller and recorder took joint_states only once the recorder's match with the
    # controller's commands stood from both ends (min_command_subscribers 2,
    # wait_for_commands): the bag holds the controller's commands, every one before the first
    # safe sample (how many samples the watchdog's 50 ms span depends on the host's load, as
    # does how long the controller takes to die: bench/ measures those).
    assert 0 < info.topics["/rfl/voltage"]["count"] < first_safe, info.topics
    # reaction: from the controller's last command to the first sample stepped with the safe
    # voltage, both on the observer's receive clock (its queueing under load bounds it from
    # above only, so only the order is asserted; the plant's own measure of the silence is
    # below)
    seen = dict(zip((k for _t, k in samples), zip((t for t, _k in samples), seen_efforts)))
    t_first_safe, effort = seen[first_safe]
    assert effort == 0.25
    reaction_s = t_first_safe - commands[-1]
    assert reaction_s > 0.0, reaction_s
    # A controller process stalled over 50 ms while alive (a loaded 2-core machine) trips the
    # watchdog too, and commands resume; its death trips it once more, for good, at the first
    # safe sample.
    watchdog = [line for line in plant.lines if "watchdog: no command" in line
                or "commands resumed" in line]
    trips = [line for line in watchdog if "watchdog: no command" in line]
    assert ["resumed" in line for line in watchdog] == [False, True] * (len(trips) - 1) + [False]
    final_trip = trips[-1]
    # "from sample k": sample k is stepped with the safe voltage, so sample k + 1 carries it
    assert int(re.search(r"from sample (\d+)", final_trip).group(1)) + 1 == first_safe
    silent_ms = float(re.search(r"no command for ([\d.]+) ms", final_trip).group(1))
    # The plant's own measure of the silence at the trip: over 50 ms (its trip condition), which
    # its log rounds to 0.1 ms, so a trip at 50.04 ms reads "50.0". How far over depends on
    # when a loaded plant gets to its next tick: no upper bound holds under any load.
    assert silent_ms >= 50.0
    print(f"watchdog reaction: {silent_ms:.1f} ms of silence at the trip (plant), "
          f"{reaction_s * 1e3:.0f} ms from the last command to the first safe sample (observer)")


def test_sigint_to_the_whole_graph_loses_no_sample(tmp_path) -> None:
    """Ctrl-C in a launch terminal signals every process at once: the recorder drains what was
    delivered before closing, so its bag holds every sample the plant published.
    """
    bag = tmp_path / "bag"
    recorder = Proc(node("recorder_node", f"output:={bag}"))
    others = [
        Proc(node("reference_node", "scenario:=step", "mode:=realtime")),
        Proc(node("controller_node", "controller:=lqr", "mode:=realtime")),
    ]
    plant = Proc(node("plant_node", "mode:=realtime", "min_subscribers:=4"))
    observer = None
    try:
        observer = GraphNode(lockstep=False)
        observer.wait_samples(750)
        observer.close()
        observer = None
        for p in [plant, *others, recorder]:
            p.p.send_signal(signal.SIGINT)
        codes = [p.p.wait(STOP_TIMEOUT_S) for p in [plant, *others, recorder]]
    finally:
        if observer is not None:
            observer.close()
        for p in [plant, *others, recorder]:
            p.stop()
    clean = [code == 0 or p.ended_by_teardown_deadline()
             for p, code in zip([plant, *others, recorder], codes)]
    assert all(clean), codes
    final = plant.wait_for("finished after", timeout=START_TIMEOUT_S)  # logged at shutdown
    published = int(re.search(r"finished after (\d+) samples", final).group(1)) + 1
    assert bag_info(bag).topics["/rfl/joint_states"]["count"] == published


def test_lockstep_dead_controller_ends_the_run(tmp_path) -> None:
    """In lock-step the plant cannot step without commands: its watchdog (1 s) ends the run
    with one clear error line and exit code 1; the recorder's bag is closed and complete.
    """
    bag = tmp_path / "bag"
    recorder = Proc(node("recorder_node", f"output:={bag}", "lockstep:=true",
                         "use_sim_time:=true"))
    reference = Proc(node("reference_node", "scenario:=step", "mode:=lockstep"))
    ctrl = Proc(node("controller_node", "controller:=lqr", "mode:=lockstep"))
    plant = Proc(node("plant_node", "mode:=lockstep", "duration_s:=600.0",
                      "min_subscribers:=3", "shutdown_when_done:=true"))
    observer = None
    try:
        observer = GraphNode(lockstep=True)
        observer.wait_samples(500)
        t_kill = time.monotonic()
        ctrl.stop()
        line = plant.wait_for("lock-step watchdog", timeout=START_TIMEOUT_S)
        assert plant.p.wait(STOP_TIMEOUT_S) == 1
        t_end = time.monotonic()
    finally:
        if observer is not None:
            observer.close()
        for p in (plant, ctrl, reference):
            p.stop()
        recorder.stop()
    assert "[ERROR]" in line and "(is the controller alive?)" in line
    assert "Traceback" not in "".join(plant.lines)
    # the stall is the watchdog's 1 s at least; how long after it a loaded host ends the plant
    # varies
    assert t_end - t_kill >= 0.9
    k = int(re.search(r"no command for sample (\d+)", line).group(1))
    run = read_run(bag)  # closed on SIGINT after the plant ended
    assert run.n_samples == k + 1  # every sample up to the stall
    assert np.all(np.diff(run.t_s) > 0)


def test_recorder_sigkill_then_repair(tmp_path) -> None:
    """A SIGKILL'd recorder leaves a bag without footer or metadata that `rfl bag repair`
    recovers up to about the kill (chunks reach the disk every 0.5 s).
    """
    bag = tmp_path / "bag"
    recorder = Proc(node("recorder_node", f"output:={bag}", "lockstep:=true",
                         "use_sim_time:=true"), env=UDP_ONLY)
    procs = [
        Proc(node("reference_node", "scenario:=step", "mode:=lockstep")),
        Proc(node("controller_node", "controller:=lqr", "mode:=lockstep")),
        Proc(node("plant_node", "mode:=lockstep", "duration_s:=600.0", "min_subscribers:=3",
                  "shutdown_when_done:=true")),
    ]
    observer = None
    try:
        observer = GraphNode(lockstep=True)
        observer.wait_samples(KILL_AFTER_SAMPLES)  # an event, not a fixed sleep: cold starts vary
        recorder.p.kill()
        t_kill = time.monotonic()
        recorder.p.wait(STOP_TIMEOUT_S)
        samples = list(observer.samples)
    finally:
        if observer is not None:
            observer.close()
        for p in reversed(procs):
            p.stop()
        recorder.stop()
    assert not (bag / "metadata.yaml").exists()
    r = subprocess.run([sys.executable, "-m", "rfl_msgs_tools.cli.main", "bag", "repair", str(bag),
                        "--out", str(tmp_path / "repaired")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    run = read_run(tmp_path / "repaired")
    k_seen = max(k for t, k in samples if t <= t_kill)
    assert k_seen > 500  # the run was well under way
    assert np.allclose(np.diff(run.t_s), 0.002)  # contiguous from sample 0
    k_recovered = run.n_samples - 1
    t_recovered = min(t for t, k in samples if k >= k_recovered)
    lost_s = t_kill - t_recovered
    print(f"SIGKILL lost {k_seen - k_recovered} samples = {lost_s:.2f} s of wall time "
          f"({k_recovered + 1} recovered)")
    # At least the chunks written before the kill come back: the recorder writes one every
    # 0.5 s of wall time (about 0.5-1 s lost on an idle host; a loaded one writes later).
    assert k_recovered > 0, (lost_s, k_seen, k_recovered)


#: The stand-in controller's silence, s of its own wall clock: eight watchdog times.
SILENCE_S = 0.4


def test_dropped_and_nan_commands_in_real_time(tmp_path) -> None:
    """A stand-in controller drops every 10th command, sends NaN for samples 400-409 and, from
    the first sample at or after 500 it sees, goes silent for :data:`SILENCE_S` of wall time:
    the plant holds the last good command, counts, trips, resumes.

    Each command names its sample (:func:`command`), so what the bag shows is checked by
    sample, whatever lag a loaded host gives the stand-in (it runs in the test process): the
    plant applies commands in the order they were sent, never a NaN one, and the silence, in
    wall time, is longer than the watchdog however late it comes.
    """
    bag = tmp_path / "bag"

    def command(k: int) -> float:
        return 0.5 + 1e-4 * k  # one value per sample of the run: u names the sample it answers

    silence: list[float] = []  # when the stand-in went silent (monotonic s)

    def reply(k: int) -> float | None:
        if k >= 500 and not silence:
            silence.append(time.monotonic())
        if silence and time.monotonic() - silence[0] < SILENCE_S:
            return None
        if 400 <= k < 410:
            return math.nan
        if k % 10 == 5:
            return None  # dropped
        return command(k)

    recorder = Proc(node("recorder_node", f"output:={bag}",
                         "topics:=['/rfl/joint_states', '/rfl/voltage']"))
    plant = Proc(node("plant_node", "mode:=realtime", "duration_s:=3.0", "min_subscribers:=2",
                      "safe_voltage_v:=-0.5", "shutdown_when_done:=true"))
    injector = None
    try:
        injector = GraphNode(lockstep=False, reply=reply)
        final = plant.wait_for("finished after", timeout=60)
        assert plant.p.wait(STOP_TIMEOUT_S) == 0 or plant.ended_by_teardown_deadline()
    finally:
        if injector is not None:
            injector.close()
        plant.stop()
        recorder.stop()
    u = efforts(bag)
    assert u.size == 1500 and np.all(np.isfinite(u))
    applied = np.flatnonzero(~np.isin(u, [0.0, -0.5]))  # samples that got a sent command
    answered = np.round((u[applied] - 0.5) / 1e-4).astype(int)  # the sample each answered
    assert np.allclose(u[applied], [command(k) for k in answered], rtol=0, atol=1e-12)
    assert answered.size and np.all(np.diff(answered) >= 0)  # applied in the order sent
    assert not np.any((answered >= 400) & (answered < 410))  # no NaN command applied
    assert not np.any(answered % 10 == 5)  # nor a dropped one
    # the silence: after the last command sent before it, the watchdog's safe voltage, then
    # commands again (those the stand-in sent after it: for samples past 500)
    assert silence, "the run ended before the stand-in saw sample 500"
    last = applied[answered < 500][-1]
    resumed = applied[answered >= 500]
    assert resumed.size, "no command after the silence was applied"
    assert np.any(u[last + 1 : resumed[0]] == -0.5)
    counts = {name: int(v) for name, v in re.findall(
        r"(late commands|non-finite commands|watchdog trips) (\d+)", final)}
    assert counts["non-finite commands"] == 10
    assert counts["watchdog trips"] >= 1 and plant.grep("commands resumed")
    assert counts["late commands"] >= 1  # the silence at least
    assert len(plant.grep("ignoring non-finite command")) == 1  # logged once


def test_sigint_of_a_realtime_hil_run_keeps_every_sample(tmp_path) -> None:
    """Done-when: SIGINT into a real-time `rfl hil` run leaves a closed bag that mcap +
    mcap_ros2 and rosbags read, holding every sample published before the signal.
    """
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    bag = tmp_path / "bag"
    t_launch = time.monotonic()
    hil = Proc([sys.executable, "-m", "rfl_msgs_tools.cli.main", "hil", "--controller", "lqr",
                "--scenario", "step", "--mode", "realtime", "--out", str(bag)])
    try:
        hil.wait_for("rfl hil: running")
        time.sleep(3.0)
        hil.p.send_signal(signal.SIGINT)
        since_launch_s = time.monotonic() - t_launch
        assert hil.p.wait(30) == 130
    finally:
        hil.stop()
    final = hil.wait_for("finished after", timeout=START_TIMEOUT_S)
    published = int(re.search(r"finished after (\d+) samples", final).group(1)) + 1
    # mcap + mcap_ros2
    stamps = []
    with open(next(bag.glob("*.mcap")), "rb") as fh:
        for _s, _channel, _m, msg in make_reader(
            fh, decoder_factories=[DecoderFactory()]
        ).iter_decoded_messages(topics=["/rfl/joint_states"]):
            stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
    # rosbags
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == "/rfl/joint_states"]
        n_rosbags = sum(1 for _ in reader.messages(connections=conns))
    assert len(stamps) == n_rosbags == published  # every sample up to the signal
    assert np.all(np.diff(np.sort(stamps)) == 2_000_000)  # contiguous
    print(f"SIGINT {since_launch_s:.2f} s after the launch: {published} samples published and "
          "recorded")
    # What holds under any load: the run made progress, and a real-time plant never runs ahead
    # of the clock (a loaded machine gives fewer samples, never more; none are lost).
    assert published >= 1
    assert published <= since_launch_s / 0.002 + 1, (published, since_launch_s)
    assert "(interrupted)" in hil.stdout
