"""rfl_plant_sim.common.rclpy_compat against the installed rclpy (7.1 Jazzy or 9.1 Kilted).

Each feature of ``SINCE`` is looked for in rclpy itself, so the table is checked on every
distribution whose venv runs this (CI runs it on both), and the calls the nodes make that
both releases share are made here on real nodes: both executors, message-info callbacks, a
lifecycle node's transitions and parameter callbacks, the QoS event handlers.
"""

from __future__ import annotations

import importlib.metadata
import inspect
import time
from collections.abc import Iterator
from typing import Any

import pytest

from rfl_plant_sim.common import rclpy_compat
from rfl_plant_sim.common.publisher_binding import PublisherBinding, bound_callback
from rfl_plant_sim.common.realtime import EXECUTORS, make_executor

pytestmark = pytest.mark.graph
#: Upper bound for a message to reach a subscription of the same node, s.
DELIVERY_TIMEOUT_S = 10.0


@pytest.fixture
def context() -> Iterator[Any]:
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


def test_the_installed_rclpy_is_a_supported_distribution() -> None:
    major = int(importlib.metadata.version("rclpy").split(".")[0])
    assert rclpy_compat.rclpy_major() == major
    assert rclpy_compat.rclpy_distro() == {7: "jazzy", 9: "kilted"}[major]


def test_an_unknown_feature_is_an_error() -> None:
    with pytest.raises(KeyError):
        rclpy_compat.has("nonesuch")


def test_the_signatures_match_the_table() -> None:
    import rclpy
    import rclpy.timer
    from rclpy.node import Node

    assert rclpy_compat.has("try_shutdown_uninstall_handlers") == (
        "uninstall_handlers" in inspect.signature(rclpy.try_shutdown).parameters)
    assert rclpy_compat.has("timer_info_callbacks") == hasattr(rclpy.timer, "TimerInfo")
    assert rclpy_compat.has("subscription_content_filter") == (
        "content_filter_options" in inspect.signature(Node.create_subscription).parameters)


def test_init_returns_a_context_manager_as_the_table_says() -> None:
    import rclpy

    ctx = rclpy.Context()
    returned = rclpy.init(context=ctx)
    try:
        assert rclpy_compat.has("init_context_manager") == hasattr(returned, "__exit__")
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize("kind", EXECUTORS)
def test_message_info_has_a_publisher_gid_as_the_table_says(context: Any, kind: str) -> None:
    """Both executors hand a bound callback the message and its info; only rclpy 9 puts the
    publisher's GID in it, and only then is a second publisher refused.
    """
    import rclpy
    from std_msgs.msg import Float64

    node = rclpy.create_node("rfl_compat_probe", context=context)
    executor = make_executor(kind, context)
    executor.add_node(node)
    try:
        infos: list[dict[str, Any]] = []
        values: list[float] = []
        reports: list[str] = []
        binding = PublisherBinding("/rfl_compat", reports.append)

        def keep_info(*args: Any) -> None:  # what bound_callback unpacks
            infos.append((args if len(args) == 2 else args[0])[1])

        keep_info.__signature__ = inspect.Signature([  # type: ignore[attr-defined]
            inspect.Parameter(n, inspect.Parameter.POSITIONAL_ONLY) for n in ("msg", "info")])
        node.create_subscription(Float64, "/rfl_compat", keep_info, 10)
        node.create_subscription(Float64, "/rfl_compat",
                                 bound_callback(binding, lambda m: values.append(m.data)), 10)
        first = node.create_publisher(Float64, "/rfl_compat", 10)
        second = node.create_publisher(Float64, "/rfl_compat", 10)
        deadline = time.monotonic() + DELIVERY_TIMEOUT_S
        while len(values) < 3 and time.monotonic() < deadline:
            first.publish(Float64(data=1.0))
            executor.spin_once(timeout_sec=0.05)
        assert values[:3] == [1.0, 1.0, 1.0], "no message of the first publisher arrived"
        assert "source_timestamp" in infos[0] and "publication_sequence_number" in infos[0]
        gid = rclpy_compat.has("message_info_publisher_gid")
        assert ("publisher_gid" in infos[0]) == gid
        before = len(values)
        deadline = time.monotonic() + DELIVERY_TIMEOUT_S
        while len(infos) < 200 and time.monotonic() < deadline:
            second.publish(Float64(data=2.0))
            executor.spin_once(timeout_sec=0.05)
            if binding.foreign_messages or 2.0 in values:
                break
        # with GIDs the second publisher is refused and counted; without, it is admitted
        assert (2.0 not in values[before:]) == gid
        assert (binding.foreign_messages > 0) == gid and (len(reports) == 1) == gid
    finally:
        executor.shutdown()
        node.destroy_node()


def test_lifecycle_parameters_and_qos_events_work_alike(context: Any) -> None:
    """The lifecycle, parameter and QoS event calls the nodes make, on this rclpy."""
    from rcl_interfaces.msg import SetParametersResult
    from rclpy.event_handler import SubscriptionEventCallbacks
    from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64

    class Probe(LifecycleNode):
        def __init__(self) -> None:
            super().__init__("rfl_compat_lifecycle", context=context)
            self.seen: list[str] = []

        def on_configure(self, state: Any) -> TransitionCallbackReturn:
            self.seen.append("configure")
            return TransitionCallbackReturn.SUCCESS

        def on_activate(self, state: Any) -> TransitionCallbackReturn:
            self.seen.append("activate")
            return super().on_activate(state)

    node = Probe()
    try:
        node.declare_parameter("watchdog_s", 0.1)
        refused: list[Any] = []

        def on_set(params: list[Parameter]) -> SetParametersResult:
            ok = all(p.value > 0 for p in params)
            if not ok:
                refused.append(params)
            return SetParametersResult(successful=ok, reason="" if ok else "must be > 0")

        node.add_on_set_parameters_callback(on_set)
        assert node.set_parameters([Parameter("watchdog_s", value=0.2)])[0].successful
        assert not node.set_parameters([Parameter("watchdog_s", value=-1.0)])[0].successful
        assert node.get_parameter("watchdog_s").value == 0.2 and len(refused) == 1
        node.create_subscription(Float64, "/rfl_compat_events", lambda _m: None, 10,
                                 event_callbacks=SubscriptionEventCallbacks(
                                     incompatible_qos=lambda _e: None))
        publisher = node.create_lifecycle_publisher(Float64, "/rfl_compat_events", 10)
        assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert node.trigger_activate() == TransitionCallbackReturn.SUCCESS
        assert node.seen == ["configure", "activate"]
        publisher.publish(Float64(data=1.0))
        assert node.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
    finally:
        node.destroy_node()
