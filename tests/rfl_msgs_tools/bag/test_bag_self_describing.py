"""A bag describes itself as rosbag2 does: offered QoS, type hashes, ros_distro, custom_data,
in metadata.yaml and in the MCAP file, read back by rosbags and by mcap.
"""

from __future__ import annotations

import importlib.metadata
from types import SimpleNamespace

import numpy as np
import yaml
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import StreamReader
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from rfl_msgs_tools.bag import BagWriter, bag_info
from rfl_msgs_tools.bag.provenance import file_sha256, provenance, ros_distro
from rfl_msgs_tools.bag.qos import (
    adapt_offer_to_recorded,
    adapt_request_to_offers,
    dump_profiles,
    load_profiles,
    profile_from_endpoint,
)

STORE = get_typestore(Stores.ROS2_KILTED)
#: The distribution of this venv's rclpy wheels (they set no ROS_DISTRO): 7.x Jazzy, 9.x Kilted.
RCLPY_DISTRO = {"7": "jazzy", "9": "kilted"}[importlib.metadata.version("rclpy").split(".")[0]]
Float64 = STORE.types["std_msgs/msg/Float64"]
DiagnosticArray = STORE.types["diagnostic_msgs/msg/DiagnosticArray"]
DiagnosticStatus = STORE.types["diagnostic_msgs/msg/DiagnosticStatus"]
KeyValue = STORE.types["diagnostic_msgs/msg/KeyValue"]
Header = STORE.types["std_msgs/msg/Header"]
Time = STORE.types["builtin_interfaces/msg/Time"]
INFINITE = SimpleNamespace(nanoseconds=2**63 - 1)


def _endpoint_qos(reliability: str, durability: str) -> SimpleNamespace:
    """What rclpy's get_publishers_info_by_topic reports for a publisher (Fast DDS)."""
    return SimpleNamespace(
        history=SimpleNamespace(name="UNKNOWN"), depth=0,
        reliability=SimpleNamespace(name=reliability.upper()),
        durability=SimpleNamespace(name=durability.upper()),
        deadline=INFINITE, lifespan=INFINITE, liveliness=SimpleNamespace(name="AUTOMATIC"),
        liveliness_lease_duration=INFINITE, avoid_ros_namespace_conventions=False,
    )


def _diagnostics(k: int) -> object:
    status = DiagnosticStatus(level=0, name="rfl_plant: loop", message="ok",
                              hardware_id="rfl", values=[KeyValue(key="late", value=str(k))])
    return DiagnosticArray(header=Header(stamp=Time(sec=k, nanosec=0), frame_id=""),
                           status=[status])


def _bag(tmp_path):
    custom = provenance(controller="lqr", scenario="step", mode="realtime")
    offered = [profile_from_endpoint(_endpoint_qos("reliable", "volatile"))]
    topics = {"/rfl/voltage": "std_msgs/msg/Float64",
              "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
              "/quiet": "std_msgs/msg/Float64"}
    with BagWriter(tmp_path / "bag", topics, custom_data=custom, distro="kilted") as writer:
        writer.set_offered_qos("/rfl/voltage", offered)
        writer.set_offered_qos("/diagnostics", offered * 2)
        for k in range(20):
            writer.write("/rfl/voltage", 10**9 + k * 2_000_000,
                         STORE.serialize_cdr(Float64(data=0.1 * k), "std_msgs/msg/Float64"))
            if k % 10 == 0:
                writer.write("/diagnostics", 10**9 + k * 2_000_000 + 1,
                             STORE.serialize_cdr(_diagnostics(k), topics["/diagnostics"]))
        assert not writer.set_offered_qos("/rfl/voltage", [])  # its channel is written
    return tmp_path / "bag", custom, offered


def test_metadata_yaml_is_rosbag2_version_9(tmp_path) -> None:
    bag, custom, offered = _bag(tmp_path)
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["ros_distro"] == "kilted" and info["custom_data"] == custom
    assert info["relative_file_paths"] == ["bag_0.mcap"] and info["message_count"] == 22
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    voltage = topics["/rfl/voltage"]["topic_metadata"]
    assert voltage["offered_qos_profiles"] == offered
    assert offered[0]["reliability"] == "reliable" and offered[0]["durability"] == "volatile"
    assert offered[0]["deadline"] == {"sec": 9223372036, "nsec": 854775807}  # infinite
    assert voltage["type_description_hash"] == STORE.hash_rihs01("std_msgs/msg/Float64")
    assert topics["/quiet"]["message_count"] == 0  # listed although it got no message
    # rosbags reads it all back, QoS and provenance included
    with AnyReader([bag]) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert len(conns["/diagnostics"].ext.offered_qos_profiles) == 2
        assert conns["/rfl/voltage"].ext.offered_qos_profiles[0].reliability.name == "RELIABLE"
        assert sum(1 for _ in reader.messages([conns["/diagnostics"]])) == 2
        assert reader.readers[0].ros_distro == "kilted"  # as _bag writes it
        assert reader.readers[0].storage.metadata.custom == custom


def test_mcap_is_written_as_rosbag2s_mcap_plugin_writes_it(tmp_path) -> None:
    bag, custom, offered = _bag(tmp_path)
    mcap = bag / "bag_0.mcap"
    with mcap.open("rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        schemas = {s.name: s for s in summary.schemas.values()}
        assert {s.encoding for s in schemas.values()} == {"ros2msg"}
        assert "DiagnosticStatus[] status" in schemas[
            "diagnostic_msgs/msg/DiagnosticArray"].data.decode()
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            assert set(channel.metadata) == {"offered_qos_profiles", "topic_type_hash"}
            msgtype = summary.schemas[channel.schema_id].name
            assert channel.metadata["topic_type_hash"] == STORE.hash_rihs01(msgtype)
        voltage = next(c for c in summary.channels.values() if c.topic == "/rfl/voltage")
        assert load_profiles(voltage.metadata["offered_qos_profiles"]) == offered
        record = next(m for m in reader.iter_metadata() if m.name == "rosbag2")
        document = yaml.safe_load(record.metadata["serialized_metadata"])
        assert document["custom_data"] == custom and document["ros_distro"] == "kilted"
        assert len(list(reader.iter_messages())) == 22  # every chunk CRC checked on the way
    with mcap.open("rb") as fh:
        chunks = [r for r in StreamReader(fh, emit_chunks=True).records
                  if isinstance(r, Chunk)]
    assert chunks and all(c.uncompressed_crc != 0 for c in chunks)  # rosbags wrote 0


def test_bag_info_shows_qos_provenance_and_integrity(tmp_path) -> None:
    bag, custom, offered = _bag(tmp_path)
    info = bag_info(bag)
    assert info.ros_distro == "kilted" and info.custom_data == custom
    assert info.topics["/rfl/voltage"]["offered_qos_profiles"] == offered
    assert info.topics["/diagnostics"]["type"] == "diagnostic_msgs/msg/DiagnosticArray"
    (check,) = info.integrity()
    assert check["summary_crc"] == check["data_crc"] == "ok" and not check["damaged"]
    assert info.damage is None


def test_ros_distro_fallbacks() -> None:
    assert ros_distro({"ROS_DISTRO": "jazzy"}) == "jazzy"
    assert ros_distro({}) == RCLPY_DISTRO  # the pip wheels set no ROS_DISTRO


def test_provenance_hashes_the_files(tmp_path) -> None:
    sidecar, onnx, model = (tmp_path / n for n in ("c.json", "c.onnx", "m.yaml"))
    for i, f in enumerate((sidecar, onnx, model)):
        f.write_bytes(bytes([i]) * 10)
    data = provenance(controller="c", sidecar=sidecar, onnx=onnx, scenario="step",
                      mode="lockstep", model_file=model, profile="nominal")
    assert data["controller_sidecar_sha256"] == file_sha256(sidecar) != file_sha256(onnx)
    assert data["model_sha256"] == file_sha256(model) and data["model_file"] == "m.yaml"
    assert data["profile"] == "nominal" and "profile_sha256" not in data
    assert data["project_version"] and all(isinstance(v, str) for v in data.values())


def test_qos_rules_are_rosbag2s() -> None:
    reliable = profile_from_endpoint(_endpoint_qos("reliable", "transient_local"))
    best = profile_from_endpoint(_endpoint_qos("best_effort", "volatile"))
    assert load_profiles(dump_profiles([reliable, best])) == [reliable, best]
    assert load_profiles("") == [] and dump_profiles([]) == "[]"
    assert adapt_request_to_offers([reliable]) == {"reliability": "reliable",
                                                   "durability": "transient_local"}
    assert adapt_request_to_offers([reliable, best]) == {"reliability": "best_effort",
                                                         "durability": "volatile"}
    assert adapt_offer_to_recorded([reliable, dict(reliable, depth=7)]) == reliable
    assert adapt_offer_to_recorded([reliable, best]) is None
    assert adapt_offer_to_recorded([]) is None
    np.testing.assert_equal(reliable["depth"], 0)


def test_rfl_bag_info_flags_follow_ros2_bag_info(tmp_path, capsys) -> None:
    import json

    from rfl_msgs_tools.cli import main as cli

    bag, custom, _ = _bag(tmp_path)
    assert cli.main(["bag", "info", str(bag), "-t", "--sort", "count"]) == 0
    assert capsys.readouterr().out.split() == ["/quiet", "/diagnostics", "/rfl/voltage"]
    out = tmp_path / "info.json"
    assert cli.main(["bag", "info", str(bag), "-v", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "ROS Distro:        kilted" in text and "Custom data:       controller: lqr" in text
    assert "/rfl/voltage offered QoS: reliable, volatile, unknown depth 0" in text
    data = json.loads(out.read_text())
    assert data["custom_data"] == custom and data["integrity"][0]["chunks_verified"] >= 1
