"""The managed (lifecycle) node under the plant and the controller.

:class:`ManagedNode` is an rclpy ``LifecycleNode``: ``ros2 lifecycle set /rfl_plant configure``
(``activate``, ``deactivate``, ``cleanup``, ``shutdown``) and ``ros2 lifecycle get`` work on
it. A subclass fills in four steps, called by the transitions:

``configure()``
    read the parameters, build the core, create the publishers, subscriptions and timers
    (each through :meth:`ManagedNode.own`, so that ``cleanup`` destroys them);
``activate()``
    start taking samples and commanding (the plant: start stepping once its peers are
    connected);
``deactivate()``
    stop, leaving the safe voltage applied (the node's docstring says how);
``cleanup()``
    forget the run; the owned entities are destroyed afterwards.

With the ``managed`` parameter false (the default) the node configures and activates itself
at start (:meth:`ManagedNode.start_unless_managed`), so ``ros2 run`` and ``rfl hil`` work as
before, and a configure error is raised out of the constructor (the node main prints it as
one line and exits 2). With ``managed`` true the node waits, unconfigured, for a manager
(``ros2 lifecycle``, ``rfl hil --managed``, ``hil.launch.py managed:=true``); a failed
configure is logged as one line and leaves it unconfigured (the process exits 2 if it is still
so when it ends). ``shutdown`` also ends the node's process. docs/conventions.md, Lifecycle,
has the states and the commands.

The parameters whose spec is not read-only apply at run time, in any state, through
:meth:`ManagedNode.apply_live_parameters`
(:func:`~rfl_plant_sim.common.parameters.live_parameter_callback`). While the node's run is
active (:meth:`ManagedNode.run_active`) a safety limit may only be tightened and a safe voltage
only moved toward 0 V (each spec's ``while_running``; the node says what a value means through
:meth:`ManagedNode.in_force`); a refused change is logged as a warning with its reason.

What changed the node during its run is kept: every parameter change accepted and every
transition made while the run is active, whoever asked for it (:attr:`ManagedNode.changes`,
reported on ``/diagnostics``: :meth:`ManagedNode.change_values`,
:meth:`ManagedNode.change_context`). ROS 2 itself publishes them on ``/parameter_events`` and
``~/transition_event``, which the recorder records.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.publisher import Publisher
from rclpy.subscription import Subscription
from rclpy.timer import Timer

from rfl_plant_sim.common.errors import RflError
from rfl_plant_sim.common.node_main import START_ERRORS
from rfl_plant_sim.common.parameters import (
    ParameterSpec,
    declare_parameters,
    live_parameter_callback,
)

__all__ = ["MANAGED_PARAMETER", "ManagedNode", "TransitionRefused"]

#: The ``managed`` parameter of the plant and the controller.
MANAGED_PARAMETER = ParameterSpec(
    "managed", False,
    "Lifecycle: false = configure and activate by itself at start (ros2 run, rfl hil); true = "
    "wait unconfigured for a manager: ros2 lifecycle set NODE configure, then activate "
    "(rfl hil --managed and hil.launch.py managed:=true drive them; docs/conventions.md, "
    "Lifecycle)",
)

SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE
ERROR = TransitionCallbackReturn.ERROR


class TransitionRefused(RflError):
    """A transition the node's state does not allow (e.g. activating a plant whose run ended)."""


class ManagedNode(LifecycleNode):
    """A lifecycle node that builds itself in ``configure`` (see the module docstring).

    Parameters
    ----------
    node_name
        The node's name.
    parameters
        Its parameter table (it must hold :data:`MANAGED_PARAMETER`); declared here.
    **kwargs
        rclpy's node arguments (context, parameter_overrides, namespace ...).

    Attributes
    ----------
    managed
        The ``managed`` parameter.
    configured, active
        Whether the node is configured (inactive or active), and active.
    start_error
        The error of the last failed configure (None after a successful one): the node main
        then exits 2.
    done
        True after ``shutdown``: the node main ends the process.
    changes
        One line per parameter change accepted and per transition made while the run was
        active (``parameter safe_voltage_v = 0.0``, ``deactivate``), in order; emptied by
        ``configure`` (a new run).
    stopped_by
        The transition that ended the node's run (``deactivate``, ``shutdown``), else None.
    """

    def __init__(self, node_name: str, parameters: Sequence[ParameterSpec],
                 **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        declare_parameters(self, parameters)
        self.parameter_table = tuple(parameters)
        self.managed = bool(self.get_parameter(MANAGED_PARAMETER.name).value)
        self.configured = False
        self.active = False
        self.done = False
        self.start_error: BaseException | None = None
        self._last_error: BaseException | None = None
        self._owned: list[Any] = []
        self.changes: list[str] = []
        self.stopped_by: str | None = None
        self._check_parameters = live_parameter_callback(
            self.parameter_table, self.apply_live_parameters, running=self.run_active,
            in_force=self.in_force, current=lambda name: self.get_parameter(name).value)
        self.add_on_set_parameters_callback(self._on_set_parameters)

    # -- what a subclass fills in --------------------------------------------------------------
    def configure(self) -> None:
        """Build the node from its parameters (may raise a start error)."""

    def activate(self) -> None:
        """Start working (may raise :class:`TransitionRefused`)."""

    def deactivate(self) -> None:
        """Stop working, leaving the safe voltage applied."""

    def cleanup(self) -> None:
        """Forget the run; the owned entities are destroyed after this."""

    def apply_live_parameters(self, values: dict[str, Any]) -> None:
        """Apply run-time parameter changes, checked against the table already; raise an
        :class:`~rfl_plant_sim.common.errors.RflError` (before changing anything) to refuse.
        """

    def run_active(self) -> bool:
        """Whether the node's run is active (the ``while_running`` policies apply): by default
        while the node is active.
        """
        return self.active

    def in_force(self, name: str, value: Any) -> float:
        """What ``value`` of live parameter ``name`` means, as its ``while_running`` policy
        compares it: the limit (``math.inf`` when it switches the limit off) or the voltage.
        By default the value itself.
        """
        return float(value)

    # -- what changed the run -------------------------------------------------------------
    def _on_set_parameters(self, parameters: list[Any]) -> Any:
        """The table's checks (:func:`live_parameter_callback`); a refusal is logged, a change
        accepted during the run is kept in :attr:`changes`.
        """
        result = self._check_parameters(parameters)
        asked = ", ".join(f"{p.name} = {p.value!r}" for p in parameters)
        if not result.successful:
            self.get_logger().warning(f"refused parameter change {asked}: {result.reason}")
        elif self.run_active():
            self._note_change(f"parameter {asked}")
        return result

    def _note_change(self, text: str, stops: bool = False) -> None:
        if stops and self.stopped_by is None:
            self.stopped_by = text
        self.changes.append(text)
        self.get_logger().warning(f"changed during the run: {text}")

    def change_values(self) -> dict[str, float]:
        """The ``changes_during_run`` check of ``/diagnostics`` (WARN above 0,
        :mod:`rfl_plant_sim.common.diagnostics`).
        """
        return {"changes_during_run": float(len(self.changes))}

    def change_context(self) -> dict[str, Any]:
        """The ``loop`` status's ``last_change`` on ``/diagnostics`` ("" for none)."""
        return {"last_change": self.changes[-1] if self.changes else ""}

    # -- helpers ------------------------------------------------------------------------------
    def own(self, entity: Any) -> Any:
        """Destroy ``entity`` (a publisher, subscription or timer) at ``cleanup``; returns it."""
        if entity is not None:
            self._owned.append(entity)
        return entity

    def release(self, entity: Any) -> None:
        """Destroy one owned entity now (a subscription the node drops on ``deactivate``)."""
        if entity in self._owned:
            self._owned.remove(entity)
        self._destroy(entity)

    def _destroy(self, entity: Any) -> None:
        if isinstance(entity, Timer):
            entity.cancel()
            self.destroy_timer(entity)
        elif isinstance(entity, Publisher):
            self.destroy_publisher(entity)
        elif isinstance(entity, Subscription):
            self.destroy_subscription(entity)

    def _release_all(self) -> None:
        while self._owned:
            self._destroy(self._owned.pop())

    def start_unless_managed(self) -> None:
        """Unless ``managed``: configure and activate now, raising the error of a failed step
        (the node main reports a start error as one line). Called at the end of the subclass's
        constructor.
        """
        if self.managed:
            self.get_logger().info(
                f"managed: waiting for 'ros2 lifecycle set {self.get_fully_qualified_name()} "
                "configure'")
            return
        for trigger in (self.trigger_configure, self.trigger_activate):
            if trigger() != SUCCESS:
                error = self._last_error
                self._last_error = None
                if error is not None:
                    raise error
                raise RuntimeError(f"{self.get_name()}: the {trigger.__name__} step failed")

    def _failed(self, step: str, exc: BaseException) -> TransitionCallbackReturn:
        """Keep ``exc`` for :meth:`start_unless_managed`; a managed node logs it as one line."""
        self._last_error = exc
        bad_input = isinstance(exc, START_ERRORS)
        if self.managed:
            text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            self.get_logger().error(f"cannot {step}: {text}")
        return FAILURE if bad_input else ERROR

    def _log_transition(self, text: str) -> None:
        if self.managed:
            self.get_logger().info(text)

    # -- the transitions (rclpy calls these) --------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Build the node (:meth:`configure`); a failure destroys what it built."""
        try:
            self.configure()
        except Exception as exc:  # noqa: BLE001 - rclpy would swallow it without a word
            self._release_all()
            if isinstance(exc, START_ERRORS):
                self.start_error = exc
            return self._failed("configure", exc)
        self.start_error = None
        self.configured = True
        self.changes, self.stopped_by = [], None  # a new run: nothing changed it yet
        self._log_transition("configured (inactive)")
        return SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Start working (:meth:`activate`)."""
        try:
            self.activate()
        except RflError as exc:
            return self._failed("activate", exc)
        self.active = True
        self._log_transition("activated")
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop working (:meth:`deactivate`)."""
        if self.run_active():
            self._note_change("deactivate", stops=True)
        self.active = False
        self.deactivate()
        self._log_transition("deactivated (inactive)")
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Forget the run and destroy what ``configure`` built."""
        self._unconfigure()
        self._log_transition("cleaned up (unconfigured)")
        return SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Deactivate and clean up as needed; the node main then ends the process."""
        if self.run_active():
            self._note_change("shutdown", stops=True)
        if self.active:
            self.active = False
            self.deactivate()
        self._unconfigure()
        self.done = True
        self._log_transition("shut down (finalized)")
        return SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """After an unexpected error in a transition: back to unconfigured, nothing built."""
        self.active = False
        self._unconfigure()
        return SUCCESS

    def _unconfigure(self) -> None:
        if self.configured:
            self.cleanup()
        self._release_all()
        self.configured = False
