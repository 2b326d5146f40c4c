"""The player's options and clock (no ROS), and how ``rfl bag play`` maps ros2 bag play's flags."""

from __future__ import annotations

import pytest

from rfl_msgs_tools.bag import BagError
from rfl_msgs_tools.bag.playback import PlaybackClock, PlaybackOptions
from rfl_msgs_tools.cli import bag as cli_bag
from rfl_msgs_tools.cli.main import build_parser
from rfl_msgs_tools.player_node import PARAMETERS


def test_options_choose_topics_like_ros2_bag_play() -> None:
    bag = ["/rfl/joint_states", "/rfl/voltage", "/clock"]
    assert PlaybackOptions().select(bag) == bag
    assert PlaybackOptions(topics=("/rfl/voltage",)).select(bag) == ["/rfl/voltage"]
    assert PlaybackOptions(exclude_topics=("/clock",)).select(bag) == bag[:2]
    assert PlaybackOptions(clock_hz=40.0).select(bag) == bag[:2]  # --clock drops the bag's


def test_window_and_clock() -> None:
    options = PlaybackOptions(rate=2.0, start_offset_s=0.5, playback_duration_s=1.0)
    assert options.window(10**9, 5 * 10**9) == (1_500_000_000, 2_500_000_001)
    assert PlaybackOptions().window(0, 10) == (0, 11)
    clock = PlaybackClock(1_500_000_000, 2.0, wall_start_s=100.0)
    assert clock.due_s(2_500_000_000) == pytest.approx(100.5)  # 1 s of bag at rate 2
    assert clock.now_ns(100.25) == 2_000_000_000 and clock.now_ns(99.0) == 1_500_000_000


@pytest.mark.parametrize(
    ("options", "name"),
    [({"rate": 0.0}, "rate"), ({"clock_hz": -1.0}, "clock"),
     ({"start_offset_s": -0.1}, "start_offset"), ({"delay_s": -1.0}, "delay")],
)
def test_bad_options_name_themselves(options, name) -> None:
    with pytest.raises(BagError, match=f"playback option {name} must be"):
        PlaybackOptions(**options).check()


def test_rfl_bag_play_flags_map_to_the_player_parameters() -> None:
    args = build_parser().parse_args(
        ["bag", "play", "b", "-r", "2", "--loop", "--clock", "--topics", "/a", "/b",
         "--start-offset", "1.5", "-d", "0.2", "--wait-for-all-acked", "0",
         "--wait-for-subscribers", "30"])
    params = cli_bag._player_parameters(args)
    assert params == {
        "bag": "b", "rate": 2.0, "topics": ["/a", "/b"], "exclude_topics": [""], "loop": True,
        "clock_hz": cli_bag.DEFAULT_CLOCK_HZ, "start_offset_s": 1.5, "delay_s": 0.2,
        "playback_duration_s": -1.0, "wait_for_acked_s": cli_bag.FOREVER_S,
        "wait_for_subscribers_s": 30.0,
    }
    assert set(params) <= {spec.name for spec in PARAMETERS}
    defaults = cli_bag._player_parameters(build_parser().parse_args(["bag", "play", "b"]))
    assert defaults["clock_hz"] == 0.0 and defaults["loop"] is False
    assert defaults["wait_for_acked_s"] == cli_bag.DEFAULT_WAIT_FOR_ACKED_MS / 1000
    assert "wait_for_subscribers_s" not in defaults  # the node's own default


@pytest.mark.parametrize("argv, needle", [
    (["-r", "0"], "--rate must be above 0"),
    (["--start-offset", "-1"], "--start-offset must be at least 0 s"),
    (["--clock", "0"], "--clock must be above 0 Hz"),
    (["--wait-for-subscribers", "-1"], "--wait-for-subscribers must be at least 0 s"),
])
def test_rfl_bag_play_refuses_what_ros2_bag_play_refuses(argv, needle, capsys) -> None:
    """Checked with every option's stated limit before any work (no bag is opened)."""
    from rfl_msgs_tools.cli.main import main

    assert main(["bag", "play", "does-not-exist", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"rfl: error: {needle} (docs/conventions.md, Limits)"), err


def test_the_player_offers_the_recorded_qos() -> None:
    from types import SimpleNamespace

    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    from rfl_msgs_tools.player_node import _publisher_qos
    from rfl_plant_sim.common.wire import QOS_DEPTH

    def recorded(*offers: tuple[str, str]) -> SimpleNamespace:
        def qos(reliability: str, durability: str) -> SimpleNamespace:
            forever = SimpleNamespace(sec=9223372036, nsec=854775807)
            return SimpleNamespace(
                history=SimpleNamespace(name="UNKNOWN"), depth=0,
                reliability=SimpleNamespace(name=reliability),
                durability=SimpleNamespace(name=durability), deadline=forever,
                lifespan=forever, liveliness=SimpleNamespace(name="AUTOMATIC"),
                liveliness_lease_duration=forever, avoid_ros_namespace_conventions=False)
        return SimpleNamespace(ext=SimpleNamespace(offered_qos_profiles=[qos(*o) for o in offers]))

    latched = _publisher_qos(recorded(("RELIABLE", "TRANSIENT_LOCAL")))
    assert latched.durability == DurabilityPolicy.TRANSIENT_LOCAL and latched.depth == QOS_DEPTH
    best = _publisher_qos(recorded(("BEST_EFFORT", "VOLATILE")))
    assert best.reliability == ReliabilityPolicy.BEST_EFFORT
    mixed = _publisher_qos(recorded(("BEST_EFFORT", "VOLATILE"), ("RELIABLE", "VOLATILE")))
    assert mixed.reliability == ReliabilityPolicy.RELIABLE  # no agreement: the default
    assert _publisher_qos(recorded()).durability == DurabilityPolicy.VOLATILE
