"""PublisherBinding: the first publisher of a topic is its publisher; the others are refused."""

from __future__ import annotations

from rfl_plant_sim.common.publisher_binding import (
    PublisherBinding,
    bound_callback,
    format_gid,
    refused_summary,
)

A = bytes(range(16))
B = bytes(range(1, 17))


def _info(gid: bytes | None) -> dict:
    return {"publisher_gid": None if gid is None else {"implementation_identifier": "x",
                                                         "data": gid}}


def test_binds_the_first_publisher_and_refuses_the_others_once_reported() -> None:
    lines: list[str] = []
    binding = PublisherBinding("/rfl/voltage", lines.append, lambda gid: "/rig/intruder")
    assert binding.admit(_info(A)) and binding.admit(_info(A))
    assert not binding.admit(_info(B)) and not binding.admit(_info(B))
    assert binding.admit(_info(A))
    assert binding.foreign_messages == 2 and binding.foreign_publishers == 1
    assert binding.first_foreign == B
    assert len(lines) == 1  # reported once per publisher
    assert lines[0] == (f"/rfl/voltage: refusing the messages of a second publisher, gid "
                        f"{format_gid(B)} (node /rig/intruder); the topic is bound to its "
                        f"first publisher, gid {format_gid(A)} (counted)")
    assert binding.to_dict() == {"bound_publisher": format_gid(A), "foreign_messages": 2,
                                 "foreign_publishers": 1}
    assert refused_summary([binding]) == ("refused 2 messages of other publishers: "
                                          "/rfl/voltage 2")


def test_a_message_without_a_gid_is_admitted() -> None:
    binding = PublisherBinding("/rfl/voltage", lambda _line: None)
    assert binding.admit(_info(None)) and binding.admit(None) and binding.admit({})
    assert binding.bound is None and refused_summary([binding]) is None


def test_format_gid_is_ros2_topic_info_s() -> None:
    assert format_gid([1, 15, 120, 253]) == "01.0f.78.fd"


def test_bound_callback_takes_both_calling_conventions() -> None:
    """Rclpy's executors call it with (msg, info); its EventsExecutor with ((msg, info),)."""
    import inspect

    got: list[str] = []
    binding = PublisherBinding("/rfl/reference", lambda _line: None)
    callback = bound_callback(binding, got.append)
    assert len(inspect.signature(callback).parameters) == 2  # rclpy then passes the info
    callback("a", _info(A))
    callback(("b", _info(A)))
    callback("c", _info(B))
    callback(("d", _info(B)))
    assert got == ["a", "b"] and binding.foreign_messages == 2


def test_endpoint_nodes_names_a_node_the_graph_has_not_named_yet() -> None:
    import types

    from rfl_plant_sim.common.publisher_binding import endpoint_nodes

    infos = [types.SimpleNamespace(node_name="rfl_intruder", node_namespace="/"),
             types.SimpleNamespace(node_name="_NODE_NAME_UNKNOWN_",
                                   node_namespace="_NODE_NAMESPACE_UNKNOWN_"),
             types.SimpleNamespace(node_name="rfl_controller", node_namespace="/rig1")]
    assert endpoint_nodes(infos) == "/rfl_intruder, /rig1/rfl_controller, a node not named yet"
