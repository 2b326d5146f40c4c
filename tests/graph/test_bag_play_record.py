"""``rfl bag play``'s flags with a real player process, the recorder's discovered topics, and the
self-describing bags of ``rfl hil`` runs (stamps, QoS, provenance), read back by rosbags and mcap.

Each test runs on its own random ROS_DOMAIN_ID (conftest.py) and ends every process it starts.
"""

from __future__ import annotations

import importlib.metadata
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from node_processes import START_TIMEOUT_S, STOP_TIMEOUT_S, Proc, node
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from spun_node import SpunNode

from rfl_msgs_tools.bag import BagWriter, bag_info, read_run
from rfl_msgs_tools.bag.provenance import file_sha256
from rfl_plant_sim.common.exit_codes import EXIT_INTERRUPTED

pytestmark = pytest.mark.graph

STORE = get_typestore(Stores.ROS2_KILTED)
#: The distribution of this venv's rclpy wheels (they set no ROS_DISTRO): 7.x Jazzy, 9.x Kilted.
RCLPY_DISTRO = {"7": "jazzy", "9": "kilted"}[importlib.metadata.version("rclpy").split(".")[0]]
T0_NS = 1_797_000_000 * 10**9
#: The bag's own /clock values: far from its log times, so a replayed one is recognised.
BAG_CLOCK_S = 777
N = 500  # 1 s at 500 Hz
TOPICS = {"/rfl/joint_states": "sensor_msgs/msg/JointState",
          "/rfl/voltage": "std_msgs/msg/Float64", "/clock": "rosgraph_msgs/msg/Clock"}
RFL = [sys.executable, "-m", "rfl_msgs_tools.cli.main"]
PLAY_TIMEOUT_S = 60.0


def _stamp(t_ns: int) -> object:
    return STORE.types["builtin_interfaces/msg/Time"](sec=t_ns // 10**9, nanosec=t_ns % 10**9)


@pytest.fixture(scope="module")
def one_second_bag(tmp_path_factory) -> Path:
    """1 s of joint states and voltages at 500 Hz, and a /clock at 777 s, from T0."""
    JointState = STORE.types["sensor_msgs/msg/JointState"]
    Header = STORE.types["std_msgs/msg/Header"]
    Float64 = STORE.types["std_msgs/msg/Float64"]
    Clock = STORE.types["rosgraph_msgs/msg/Clock"]
    path = tmp_path_factory.mktemp("play") / "bag"
    with BagWriter(path, TOPICS) as writer:
        for k in range(N):
            t_ns = T0_NS + k * 2_000_000
            state = JointState(header=Header(stamp=_stamp(t_ns), frame_id=""),
                               name=["base", "tip"], position=np.array([0.001 * k, 0.0]),
                               velocity=np.zeros(2), effort=np.zeros(2))
            writer.write("/rfl/joint_states", t_ns,
                         STORE.serialize_cdr(state, TOPICS["/rfl/joint_states"]))
            writer.write("/rfl/voltage", t_ns + 1000,
                         STORE.serialize_cdr(Float64(data=float(k)), TOPICS["/rfl/voltage"]))
            if k % 50 == 0:
                writer.write("/clock", t_ns, STORE.serialize_cdr(
                    Clock(clock=_stamp(BAG_CLOCK_S * 10**9 + k)), TOPICS["/clock"]))
    return path


class Listener(SpunNode):
    """Subscriptions in the test process: per topic (receive time, message), spun in a thread."""

    def __init__(self) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64

        from rfl_plant_sim.common.qos import rfl_qos

        super().__init__("rfl_test_listener", spin_timeout_s=0.02)
        self.got: dict[str, list[tuple[float, object]]] = {t: [] for t in TOPICS}
        for topic, cls, qos in (
            ("/rfl/joint_states", JointState, rfl_qos(False)),
            ("/rfl/voltage", Float64, rfl_qos(False)),
            ("/clock", Clock, QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)),
        ):
            self.node.create_subscription(
                cls, topic, lambda m, t=topic: self.got[t].append((time.monotonic(), m)), qos)
        self.start()


    def wait(self, topic: str, n: int, timeout: float = PLAY_TIMEOUT_S) -> None:
        deadline = time.monotonic() + timeout
        while len(self.got[topic]) < n:
            assert time.monotonic() < deadline, f"{len(self.got[topic])} of {n} on {topic}"
            time.sleep(0.01)



@pytest.fixture
def listener():
    sub = Listener()
    yield sub
    sub.close()


#: How long a test's player waits for the listener to match, s: a hang detector (a loaded
#: host takes longer than the player's default to discover a subscriber).
MATCH_TIMEOUT_S = 60.0


def _play(bag: Path, *flags: str) -> Proc:
    return Proc([*RFL, "bag", "play", str(bag), "--wait-for-subscribers", str(MATCH_TIMEOUT_S),
                 *flags])


def _played(player: Proc) -> int:
    assert player.p.wait(PLAY_TIMEOUT_S) == 0, player.log
    return int(player.wait_for("played").split("played ")[1].split()[0])


def _stamps(messages) -> np.ndarray:
    return np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _t, m in messages])


@pytest.mark.parametrize("rate", [1.0, 4.0])
def test_rate_scales_the_recorded_timing(one_second_bag, listener, rate) -> None:
    """The player's clock (bag time = start + wall time x rate) is tested offline
    (tests/rfl_msgs_tools/bag/test_playback.py); here the process plays every message and
    never faster than the recorded 0.998 s / rate (how much slower depends on the load).
    """
    started = time.monotonic()
    player = _play(one_second_bag, "--rate", str(rate), "--topics", "/rfl/joint_states")
    try:
        assert _played(player) == N
        took_s = time.monotonic() - started
        listener.wait("/rfl/joint_states", N)
    finally:
        player.stop()
    times = [t for t, _m in listener.got["/rfl/joint_states"]]
    print(f"--rate {rate}: {N} messages over {times[-1] - times[0]:.3f} s at the listener, "
          f"the player's process {took_s:.3f} s (recorded 0.998 s)")
    assert took_s >= 0.998 / rate
    assert listener.got["/rfl/voltage"] == []  # --topics: only the one asked for


def test_topics_chooses_what_plays(one_second_bag, listener) -> None:
    player = _play(one_second_bag, "--rate", "10", "--topics", "/rfl/voltage")
    try:
        assert _played(player) == N
        listener.wait("/rfl/voltage", N)
    finally:
        player.stop()
    assert [m.data for _t, m in listener.got["/rfl/voltage"]] == [float(k) for k in range(N)]
    assert listener.got["/rfl/joint_states"] == [] and listener.got["/clock"] == []


def test_start_offset_starts_into_the_bag(one_second_bag, listener) -> None:
    player = _play(one_second_bag, "--rate", "10", "--start-offset", "0.5",
                   "--topics", "/rfl/joint_states")
    try:
        assert _played(player) == N // 2
        listener.wait("/rfl/joint_states", N // 2)
    finally:
        player.stop()
    stamps = _stamps(listener.got["/rfl/joint_states"])
    assert stamps[0] == T0_NS + 500_000_000 and len(stamps) == N // 2


def test_clock_publishes_the_playback_clock(one_second_bag, listener) -> None:
    player = _play(one_second_bag, "--clock", "100")
    try:
        assert _played(player) == 2 * N  # joint states and voltages; the bag's /clock is not
        listener.wait("/rfl/voltage", N)
    finally:
        player.stop()
    clocks = np.array([m.clock.sec * 10**9 + m.clock.nanosec for _t, m in listener.got["/clock"]])
    print(f"--clock 100: {clocks.size} /clock messages over 1 s of bag")
    # 100 Hz of wall time over the 1 s of playback: how many a loaded host lets out is a rate,
    # so only that the clock goes forward through the bag's time is asserted
    assert clocks.size >= 2 and clocks[-1] > clocks[0]
    assert np.all(np.diff(clocks) >= 0)
    assert np.all((clocks >= T0_NS) & (clocks <= T0_NS + 1_100_000_000))  # bag time
    assert not np.any(clocks // 10**9 == BAG_CLOCK_S)  # the recorded /clock stays out


def test_loop_plays_again_until_stopped(one_second_bag, listener) -> None:
    player = _play(one_second_bag, "--rate", "10", "--loop", "--topics", "/rfl/joint_states")
    try:
        listener.wait("/rfl/joint_states", 3 * N)
        player.p.send_signal(signal.SIGINT)
        assert player.p.wait(STOP_TIMEOUT_S) == EXIT_INTERRUPTED
    finally:
        player.stop()
    stamps = _stamps(listener.got["/rfl/joint_states"])
    assert np.count_nonzero(stamps == T0_NS) >= 3  # the bag started over, from its start
    assert player.grep("stopped after")


def test_an_outsiders_use_sim_time_is_refused_and_the_player_plays_on(one_second_bag,
                                                                      listener) -> None:
    """``ros2 param set /rfl_player use_sim_time true`` while it plays: refused with the reason
    (the player is the clock, and no node changes its time base mid-run); it crashed with
    ``AttributeError: 'PlaybackClock' object has no attribute 'now'``, exit 1.
    """
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    player = _play(one_second_bag, "--rate", "10", "--loop", "--topics", "/rfl/joint_states")
    try:
        listener.wait("/rfl/joint_states", N)
        client = AsyncParameterClient(listener.node, "/rfl_player")
        assert client.wait_for_services(timeout_sec=PLAY_TIMEOUT_S)
        future = client.set_parameters([Parameter("use_sim_time", value=True)])
        deadline = time.monotonic() + PLAY_TIMEOUT_S
        while not future.done():
            assert time.monotonic() < deadline, "no answer from rfl_player"
            time.sleep(0.01)
        (result,) = future.result().results
        assert not result.successful and "use_sim_time is read-only" in result.reason
        played = len(listener.got["/rfl/joint_states"])
        listener.wait("/rfl/joint_states", played + N)  # it plays on
        player.p.send_signal(signal.SIGINT)
        assert player.p.wait(STOP_TIMEOUT_S) == EXIT_INTERRUPTED, player.log
    finally:
        player.stop()
    assert not player.grep("Traceback")


def test_recorder_records_diagnostics_and_extra_topics(tmp_path) -> None:
    """/diagnostics and an extra topic are recorded once published, with their publishers'
    QoS, and the provenance parameters land in custom_data.
    """
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from std_msgs.msg import String

    from rfl_inverse_controller.policy.exported import resolve_controller

    bag = tmp_path / "bag"
    recorder = Proc(node("recorder_node", f"output:={bag}", "extra_topics:=['/rfl/extra']",
                         "controller:=lqr", "scenario:=step"))
    context = rclpy.Context()
    rclpy.init(context=context)
    pub_node = rclpy.create_node("rfl_test_publisher", context=context)
    try:
        diagnostics = pub_node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        extra = pub_node.create_publisher(String, "/rfl/extra", 10)
        recorder.wait_for("recording /diagnostics")
        recorder.wait_for("recording /rfl/extra")
        deadline = time.monotonic() + START_TIMEOUT_S  # discovery: slow on a loaded host
        while diagnostics.get_subscription_count() < 1 or extra.get_subscription_count() < 1:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        for k in range(5):
            diagnostics.publish(DiagnosticArray(status=[DiagnosticStatus(
                level=DiagnosticStatus.WARN, name="rfl_plant: loop", message=f"late {k}")]))
            extra.publish(String(data=f"extra {k}"))
            time.sleep(0.05)
        acked = rclpy.duration.Duration(seconds=START_TIMEOUT_S)
        assert diagnostics.wait_for_all_acked(acked) and extra.wait_for_all_acked(acked)
        time.sleep(0.3)
    finally:
        assert recorder.stop() == 0 or recorder.ended_by_teardown_deadline(), recorder.log
        pub_node.destroy_node()
        rclpy.try_shutdown(context=context)
    info = bag_info(bag)
    assert info.topics["/diagnostics"]["type"] == "diagnostic_msgs/msg/DiagnosticArray"
    assert info.topics["/diagnostics"]["count"] == 5
    extra_topic = info.topics["/rfl/extra"]
    assert (extra_topic["type"], extra_topic["count"]) == ("std_msgs/msg/String", 5)
    (offer,) = info.topics["/diagnostics"]["offered_qos_profiles"]  # rclpy's default publisher
    assert (offer["reliability"], offer["durability"]) == ("reliable", "volatile")
    sidecar = resolve_controller("lqr")
    assert info.custom_data["controller"] == "lqr" and info.custom_data["scenario"] == "step"
    assert info.custom_data["controller_sidecar_sha256"] == file_sha256(sidecar)
    assert info.custom_data["mode"] == "realtime" and info.damage is None
    with next(bag.glob("*.mcap")).open("rb") as fh:
        decoded = [m for _s, _c, _m, m in make_reader(
            fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                topics=["/diagnostics"])]
    assert [d.status[0].message for d in decoded] == [f"late {k}" for k in range(5)]


def _log_and_stamps(bag: Path, topic: str) -> np.ndarray:
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        rows = []
        for conn, t_ns, raw in reader.messages(conns):
            msg = reader.deserialize(raw, conn.msgtype)
            rows.append((t_ns, msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec))
    return np.array(rows, dtype=np.int64)


def test_hil_bags_describe_themselves(tmp_path) -> None:
    """Real time: stamps are ROS time and agree with the log times; lock-step: simulated time
    equal to them. Both carry their publishers' QoS, ros_distro and the run's provenance; an
    extra topic asked with --record-topic is recorded.
    """
    from rfl_inverse_controller.policy.exported import Sidecar, resolve_controller
    from rfl_msgs_tools.hil.request import HilRequest
    from rfl_msgs_tools.hil.runner import run_hil

    realtime, lockstep = tmp_path / "rt", tmp_path / "ls"
    started = time.time_ns()
    run_hil(HilRequest("lqr", "step", "realtime", realtime, duration_s=1.0,
                       record_topics=("/rfl/loop_stats",)))
    run_ms = (time.time_ns() - started) / 1e6
    run_hil(HilRequest("lqr", "step", "lockstep", lockstep, duration_s=1.0))
    rt = _log_and_stamps(realtime, "/rfl/joint_states")
    lag_ms = (rt[:, 0] - rt[:, 1]) / 1e6
    print(f"real time: log time - stamp {lag_ms.min():.2f}..{lag_ms.max():.2f} ms, "
          f"median {np.median(lag_ms):.2f} ms")
    assert rt[0, 1] >= started // 2_000_000 * 2_000_000  # ROS time, not 1970
    assert np.all(np.diff(rt[:, 1]) == 2_000_000)  # one sample per period: k recoverable
    # The same time base: a stamp is never after its log time, and the log time trails it by
    # the latency plus the plant's lateness on its deadlines (tens of ms on a loaded machine,
    # seconds on an overloaded one): never more than the whole run took.
    assert np.all(lag_ms >= 0) and lag_ms.max() < run_ms, (lag_ms.max(), run_ms)
    ref = _log_and_stamps(realtime, "/rfl/reference")
    assert ref[0, 1] == rt[0, 1]  # the reference is stamped on the same time base
    ls = _log_and_stamps(lockstep, "/rfl/joint_states")
    assert ls[0, 1] == 0 and np.array_equal(ls[:, 0], ls[:, 1])  # simulated time, both
    assert read_run(realtime).n_samples == read_run(lockstep).n_samples == 500
    sidecar = resolve_controller("lqr")
    for bag, mode in ((realtime, "realtime"), (lockstep, "lockstep")):
        info = bag_info(bag)
        assert info.ros_distro == RCLPY_DISTRO and info.damage is None
        custom = info.custom_data
        assert (custom["controller"], custom["scenario"], custom["mode"]) == ("lqr", "step", mode)
        assert custom["controller_sidecar_sha256"] == file_sha256(sidecar)
        onnx = sidecar.parent / Sidecar.read(sidecar).onnx_file
        assert custom["controller_onnx_sha256"] == file_sha256(onnx)
        assert custom["model_file"] == "paper_model.yaml" and len(custom["model_sha256"]) == 64
        assert custom["project_version"] == "0.1.0"
        states = info.topics["/rfl/joint_states"]["offered_qos_profiles"]
        durability = "transient_local" if mode == "lockstep" else "volatile"
        assert [(q["reliability"], q["durability"]) for q in states] == [("reliable",
                                                                          durability)]
        with next(bag.glob("*.mcap")).open("rb") as fh:
            summary = make_reader(fh).get_summary()
        channel = next(c for c in summary.channels.values() if c.topic == "/rfl/joint_states")
        assert yaml.safe_load(channel.metadata["offered_qos_profiles"]) == states
    stats = bag_info(realtime).topics["/rfl/loop_stats"]
    assert stats["type"] == "std_msgs/msg/String" and stats["count"] >= 1
