"""How ``rfl hil`` runs: its two modes, its two layouts and the parts of its loop.

Modes
-----
``lockstep``
    The plant waits for each command before the next sample and publishes ``/clock``: the run is
    deterministic and as fast as the handshake allows (docs/conventions.md, Lock-step protocol).
``realtime``
    The plant ticks at its sample rate on wall-clock deadlines (docs/realtime.md).

Layouts
-------
``single``
    Plant, reference, controller and recorder in the ``rfl hil`` process on one executor
    (rclpy's EventsExecutor by default). The plant's tick runs from the same loop that spins the
    executor (absolute ``perf_counter`` deadlines), so nothing competes for the GIL.
``multi``
    The plant and the controller run as their own processes (``python -m
    rfl_plant_sim.plant_node`` and ``python -m rfl_inverse_controller.controller_node``, the
    executables ``ros2 run`` starts); reference and recorder stay in the ``rfl hil`` process.
    Each process has its own interpreter and GIL, so the recorder's bag writes cannot delay
    the plant's tick. Lock-step works the same way (the handshake runs over DDS).

docs/realtime.md holds the measurements behind the defaults.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from rfl_msgs_tools.hil.errors import HilError
from rfl_msgs_tools.hil.node_parameters import CONTROLLER, PLANT, RECORDER, REFERENCE

__all__ = [
    "LAYOUTS",
    "LAYOUT_MULTI",
    "LAYOUT_SINGLE",
    "MAX_RT_PRIORITY",
    "MODES",
    "MODE_LOCKSTEP",
    "MODE_REALTIME",
    "LoopOptions",
]

MODE_LOCKSTEP = "lockstep"
MODE_REALTIME = "realtime"
MODES = (MODE_LOCKSTEP, MODE_REALTIME)
LAYOUT_SINGLE = "single"
LAYOUT_MULTI = "multi"
LAYOUTS = (LAYOUT_SINGLE, LAYOUT_MULTI)
#: The highest SCHED_FIFO priority (0 turns SCHED_FIFO off).
MAX_RT_PRIORITY = 99


@dataclass(frozen=True)
class LoopOptions:
    """How ``rfl hil`` runs the loop; ``None`` leaves a node parameter to its file or default.

    Attributes
    ----------
    layout
        ``single`` or ``multi`` (see the module docstring).
    executor
        ``events`` or ``single`` (rclpy SingleThreadedExecutor), for every executor of the run.
    tick_source
        ``loop`` (absolute perf_counter deadlines) or ``timer`` (an rclpy wall timer).
    reliability
        QoS reliability of joint_states/voltage in real time: ``reliable`` or ``best_effort``.
    rt_priority
        SCHED_FIFO priority (0: off) of the ``rfl hil`` process and, in ``multi``, of the plant
        and controller processes; falls back with one log line.
    backend
        Controller inference: ``auto``, ``onnxruntime`` or ``numpy`` (the same ONNX weights).
    """

    layout: str = LAYOUT_SINGLE
    executor: str = "events"
    tick_source: str | None = None
    reliability: str | None = None
    rt_priority: int = 0
    backend: str | None = None

    def check(self) -> None:
        """Raise :class:`HilError` (a ValueError) on an unknown choice."""
        from rfl_inverse_controller.policy.numpy_eval import BACKENDS
        from rfl_plant_sim.common.qos import RELIABILITIES
        from rfl_plant_sim.common.realtime import EXECUTORS, TICK_SOURCES

        for name, value, allowed in (
            ("layout", self.layout, LAYOUTS),
            ("executor", self.executor, EXECUTORS),
            ("tick_source", self.tick_source, (None, *TICK_SOURCES)),
            ("reliability", self.reliability, (None, *RELIABILITIES)),
            ("backend", self.backend, (None, *BACKENDS)),
        ):
            if value not in allowed:
                choices = [a for a in allowed if a]
                raise HilError(f"{name} must be one of {choices}, got {value!r}")
        if not 0 <= int(self.rt_priority) <= MAX_RT_PRIORITY:
            raise HilError(f"rt_priority must be 0..{MAX_RT_PRIORITY}, got {self.rt_priority}")

    def apply(self, files: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
        """``files`` (node -> parameters) with these options set on the nodes they concern."""
        out = {node: dict(params) for node, params in files.items()}

        def put(node: str, **params: Any) -> None:
            given = {k: v for k, v in params.items() if v is not None}
            if given:
                out.setdefault(node, {}).update(given)

        put(PLANT, executor=self.executor, tick_source=self.tick_source,
            reliability=self.reliability, rt_priority=self.rt_priority or None)
        put(CONTROLLER, executor=self.executor, reliability=self.reliability,
            backend=self.backend, rt_priority=self.rt_priority or None)
        put(REFERENCE, reliability=self.reliability)
        put(RECORDER, reliability=self.reliability)
        return out
