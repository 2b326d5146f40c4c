"""``use_sim_time``, the parameter rclpy declares on every node: fixed at start, on every node.

rclpy lets anyone with access to the ROS domain set ``use_sim_time`` on a running node
(``ros2 param set /rfl_plant use_sim_time true``); the node's clock then follows ``/clock`` from
that moment. No node of the bench changes its time base mid-run:

- **At run time** a change of ``use_sim_time`` is refused on every node, with the reason
  (``ros2 param set`` prints it): it applies at start (command line or parameter file).
- **At start**, ``use_sim_time: true`` is taken by the nodes that follow a clock: the recorder
  (each message's log time from ``/clock``, as ``rfl hil`` runs it in lock-step), the reference
  node, the controller and the live view (the stamps of their diagnostics and logs). It is
  refused, as bad input, by the nodes that *are* the clock: the plant (its sample clock
  publishes ``/clock`` in lock-step) and the player (it publishes the bag's ``/clock``). A node
  that followed its own ``/clock`` would wait on itself.

:func:`fix_use_sim_time` does both for one node; every node calls it once its parameters are
declared. This module imports rclpy only inside it.
"""

from __future__ import annotations

from typing import Any

from rfl_plant_sim.common.parameters import ParameterError

__all__ = ["RUN_TIME_REFUSAL", "USE_SIM_TIME", "fix_use_sim_time"]

#: The parameter's name.
USE_SIM_TIME = "use_sim_time"
#: The reason a run-time change is refused with.
RUN_TIME_REFUSAL = (
    "parameter use_sim_time is read-only: it applies at start (command line or parameter file); "
    "a running node does not change its time base (docs/conventions.md, Parameters)"
)


def fix_use_sim_time(node: Any, owns_clock: bool) -> None:
    """Check ``node``'s ``use_sim_time`` at start and refuse any change of it afterwards.

    Parameters
    ----------
    node
        An rclpy node whose parameters are declared.
    owns_clock
        Whether the node is the run's clock (publishes ``/clock``): then ``use_sim_time`` must
        be false.

    Raises
    ------
    ParameterError
        ``owns_clock`` and ``use_sim_time`` is true: one line naming the node.
    """
    if owns_clock and bool(node.get_parameter(USE_SIM_TIME).value):
        raise ParameterError(
            f"parameter use_sim_time of {node.get_name()} must be false: this node is the "
            "clock (it publishes /clock), it cannot follow one (docs/conventions.md, Parameters)"
        )

    def refuse_change(parameters: list[Any]) -> Any:
        from rcl_interfaces.msg import SetParametersResult

        if any(p.name == USE_SIM_TIME for p in parameters):
            return SetParametersResult(successful=False, reason=RUN_TIME_REFUSAL)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(refuse_change)
