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
                                 "foreign_publishers": 1, "rebinds": 0}
    assert refused_summary([binding]) == ("refused 2 messages of other publishers: "
                                          "/rfl/voltage 2")


class Graph:
    """The publishers the graph lists: GID -> node."""

    def __init__(self, **nodes: bytes) -> None:
        self.nodes = {gid: f"/{name}" for name, gid in nodes.items()}
        self.queries = 0

    def owner_of(self, gid: bytes) -> str | None:
        self.queries += 1
        return self.nodes.get(gid)


def test_the_binding_follows_its_publisher_back_with_a_new_gid() -> None:
    """A managed plant cleaned up and configured again publishes with a new GID: the same
    node, once the graph no longer lists its old GID.
    """
    lines: list[str] = []
    rebound: list[bool] = []
    graph = Graph(rfl_plant=A)
    binding = PublisherBinding("/rfl/joint_states", lines.append, graph.owner_of,
                               on_rebind=lambda: rebound.append(True))
    assert binding.admit(_info(A))
    graph.nodes = {A: "/rfl_plant", B: "/rfl_plant"}  # the new one listed before the old goes
    assert not binding.admit(_info(B))
    graph.nodes = {B: "/rfl_plant"}
    assert binding.admit(_info(B)) and binding.admit(_info(B))  # the 2nd message follows it
    assert binding.bound == B and binding.rebinds == 1 and rebound == [True]
    assert not binding.admit(_info(A))  # the old GID is a stranger now
    assert binding.foreign_messages == 2
    assert lines[1] == (f"/rfl/joint_states: its publisher /rfl_plant came back with a new gid "
                        f"{format_gid(B)} (was {format_gid(A)}); following it")


def test_another_node_or_a_bound_publisher_still_listed_is_not_followed() -> None:
    graph = Graph(rfl_plant=A, rfl_intruder=B)
    binding = PublisherBinding("/rfl/joint_states", lambda _line: None, graph.owner_of)
    assert binding.admit(_info(A))
    assert not binding.admit(_info(B))  # another node, the bound one still there
    graph.nodes = {B: "/rfl_intruder"}  # the plant gone: still another node
    for _ in range(1000):
        assert not binding.admit(_info(B))
    graph.nodes = {A: "/rfl_plant", B: "/rfl_plant"}  # same name, but the bound GID is listed
    assert not binding.admit(_info(B))
    assert binding.bound == A and binding.rebinds == 0
    # a flood is checked on its 1st, 2nd, 4th, ... message only
    assert graph.queries < 60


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
