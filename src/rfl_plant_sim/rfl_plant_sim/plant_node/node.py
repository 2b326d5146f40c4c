"""ROS 2 node simulating the rotary flexible link (hardware in the loop).

Publishes ``/rfl/joint_states`` (and ``/clock`` in lock-step), subscribes ``/rfl/voltage``
(relative names: the node's namespace applies, rfl_plant_sim.common.wire).
The stepping rule is :class:`~rfl_plant_sim.plant.simulator.PlantSimulator`'s, every fault
decision (watchdog, non-finite commands, the alpha limit) and the real-time deadlines are
:mod:`rfl_plant_sim.plant.supervisor`'s, and the run's state and counts, with what a command or
a tick does to it, are :class:`~rfl_plant_sim.plant.run.PlantRun`'s; this node converts
messages and calls them.

Modes
-----
realtime
    The plant advances at ``rate_hz`` on wall-clock time with the latest command held
    (zero-order hold). Late or missing commands are counted, never waited for. The tick comes
    from absolute ``time.perf_counter`` deadlines (``tick_source: loop``, default; the node's
    main or ``rfl hil`` drives it, :func:`rfl_plant_sim.common.realtime.drive_plant`) or from an
    rclpy wall timer (``tick_source: timer``). Loop statistics (rate, period deviation, round
    trip, late and missing commands, the controller's compute time) go out as JSON on
    ``/rfl/loop_stats`` every ``stats_period_s`` and once more, final, at the end
    (:mod:`rfl_plant_sim.common.loop_stats`; docs/realtime.md). ``rt_priority`` > 0 asks for
    SCHED_FIFO. With ``autostart: false`` a message on ``/rfl/plant_start`` starts the plant.
lockstep
    The plant advances one sample only after the command for the current sample arrived, and
    publishes ``/clock`` before each sample; the run is deterministic (docs/conventions.md,
    Lock-step protocol). A command sent before the current sample was published answers an
    earlier one: it is refused and counted (``excess_commands``;
    :mod:`rfl_plant_sim.common.send_order`).

The plant
---------
The model file (``model_file``) with a plant profile on it (``profile``: amplifier limit,
deadzone, friction, delays, quantisation, noise, factors on the model; docs/profiles.md).
``profile_seed`` seeds the noise and draws the plant of a random profile; the node logs the
profile's values and the seed at start, so a run with a fresh seed can be repeated.

Lifecycle (:class:`~rfl_plant_sim.common.managed_node.ManagedNode`; docs/conventions.md)
----------------------------------------------------------------------------------------
configure
    builds the plant of one run (model, profile, supervisor, topics) from the parameters;
activate
    starts the run: unmanaged (``managed: false``, the default; it activates itself) as
    ``autostart`` says, managed at once, in both cases once the peers are connected;
deactivate
    ends the run as the alpha limit does, without a fault: one more sample stepped with
    ``safe_voltage_v``, then no stepping (a run does not resume: ``cleanup`` and ``configure``
    make a new one);
cleanup, shutdown
    forget the run; ``shutdown`` also ends the process.

``watchdog_s``, ``safe_voltage_v`` and ``alpha_limit_rad`` apply at run time (``ros2 param
set``); every other parameter is read-only. While the run is active (from activate until it
ends) the two limits may only be tightened and the safe voltage only moved toward 0 V
(``while_running`` in the table; :meth:`PlantNode.in_force` reads a value as the limit it
means). ``/diagnostics`` carries the loop statistics and the
fault counts with their levels (:mod:`rfl_plant_sim.common.diagnostics`, docs/diagnostics.md).
"""

from __future__ import annotations

import json
import math
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String

from rfl_plant_sim.common.bad_messages import BadMessages
from rfl_plant_sim.common.cdr import JointStateEncoder
from rfl_plant_sim.common.diagnostics import (
    PLANT_CHECKS,
    DiagnosticsSchedule,
    SaturationWindow,
    evaluate,
    plant_values,
    to_message,
)
from rfl_plant_sim.common.loop_stats import LoopStats
from rfl_plant_sim.common.managed_node import ManagedNode, TransitionRefused
from rfl_plant_sim.common.node_main import destroyed_on_error, run_node
from rfl_plant_sim.common.publisher_binding import (
    PublisherBinding,
    bound_callback,
    endpoint_nodes,
    owner_lookup,
    refused_summary,
)
from rfl_plant_sim.common.qos import (
    command_qos,
    diagnostics_qos,
    loop_qos,
    start_qos,
    stats_qos,
)
from rfl_plant_sim.common.send_order import sent_before
from rfl_plant_sim.common.sim_time import fix_use_sim_time
from rfl_plant_sim.common.wire import (
    CLOCK_TOPIC,
    CONTROLLER_STATS_TOPIC,
    DIAGNOSTICS_TOPIC,
    JOINT_NAMES,
    JOINT_STATES_TOPIC,
    LOOP_STATS_TOPIC,
    NS_PER_S,
    PLANT_START_TOPIC,
    VOLTAGE_TOPIC,
    deg_to_rad,
    relative,
)
from rfl_plant_sim.plant.profile import load_profile, run_seed
from rfl_plant_sim.plant.run import PlantRun
from rfl_plant_sim.plant.simulator import PlantSample, PlantSimulator
from rfl_plant_sim.plant.supervisor import (
    FAULT_FOREIGN_PUBLISHER,
    LOCKSTEP,
    REALTIME,
    WARNING,
    DeadlineSchedule,
    LogLine,
    PlantSupervisor,
    limit_in_force,
)
from rfl_plant_sim.plant_node.parameters import PARAMETERS, S_PER_US

__all__ = ["PlantNode", "main"]

#: The longest controller statistics message the plant parses, characters.
CONTROLLER_STATS_MAX_CHARS = 65536
#: How often (s) a lock-step plant checks whether its peers are connected before it starts.
START_POLL_S = 0.01


class PlantNode(ManagedNode):
    """The simulated RFL; see the module docstring for the two modes and the lifecycle."""

    @destroyed_on_error
    def __init__(self, **kwargs: object) -> None:
        # Before configure (a managed plant waits unconfigured): no run, nothing to tick.
        self.run: PlantRun | None = None
        self.supervisor: PlantSupervisor | None = None
        #: The final loop statistics of the last run (kept after cleanup and shutdown).
        self.final_stats: dict | None = None
        self._timer = self._watchdog_timer = self._start_timer = None
        super().__init__("rfl_plant", PARAMETERS, **kwargs)
        fix_use_sim_time(self, owns_clock=True)  # its sample clock is the run's /clock
        self.start_unless_managed()

    def configure(self) -> None:
        """Build the plant from the parameters: model, profile, supervisor, topics, timers."""
        self._build_plant()
        self._new_run_state()
        self._build_topics()
        self._encoder = JointStateEncoder(JOINT_NAMES, 2, 2, 2)
        self._alpha_rad = 0.0  # the last published alpha, for the supervisor
        self._timer = None
        self._watchdog_timer = None
        self._arm_lockstep_watchdog()
        self._start_timer = None
        self.get_logger().info(
            f"plant '{self.model.name}' in {self.mode} mode, dt={self.dt_ns / NS_PER_S:g} s, "
            f"integrator={self.sim.integrator}, "
            f"{self.n_samples or 'unlimited'} samples"
        )
        self.get_logger().info(f"plant {self.profile.describe()}; profile_seed {self.profile_seed}")

    def _build_plant(self) -> None:
        """The model with its profile drawn, the simulator, the supervisor and the schedule,
        and the run's settings, from the parameters.
        """
        p = self._parameter
        profile = load_profile(str(p("profile")))
        base = profile.load_model(str(p("model_file")) or None)
        self.mode = str(p("mode"))
        x0 = list(p("initial_state"))
        self.profile_seed = run_seed(int(p("profile_seed")))
        self.profile, spec = profile.realise(
            base, self.profile_seed,
            initial_state=np.array(x0) if len(x0) == base.order else None,
            integrator=str(p("integrator")) or None,
        )
        self.sim = PlantSimulator.from_spec(spec)
        self.model = self.sim.model
        rate = float(p("rate_hz")) or 1.0 / self.model.dt
        self.dt_ns = int(round(NS_PER_S / rate))
        duration = float(p("duration_s"))
        self.n_samples = int(round(duration * NS_PER_S / self.dt_ns)) if duration > 0 else 0
        self.min_subscribers = int(p("min_subscribers"))
        self.shutdown_when_done = bool(p("shutdown_when_done"))
        self.autostart = bool(p("autostart"))
        self.supervisor = PlantSupervisor(
            self.mode, self.dt_ns, self.sim.saturation_v,
            watchdog_s=float(p("watchdog_s")),
            safe_voltage_v=float(p("safe_voltage_v")),
            alpha_limit_rad=float(p("alpha_limit_rad")),
        )
        self.schedule = DeadlineSchedule(self.dt_ns, float(p("catch_up_period_fraction")))
        self.tick_source = str(p("tick_source"))
        self.executor_kind = str(p("executor"))
        self.rt_priority = int(p("rt_priority"))
        self.busy_wait_s = max(0.0, float(p("busy_wait_us")) * S_PER_US)
        self.stats_period_s = float(p("stats_period_s"))

    def _new_run_state(self) -> None:
        """The run that has not started, and the node's side of it."""
        self.run = PlantRun(self.sim, self.supervisor, self.n_samples)
        # Stamp of sample 0, ns: 0 in lock-step (simulated time); in real time the ROS time at
        # start, down to a whole period (sample k is stamped stamp_origin_ns + k * dt_ns).
        self.stamp_origin_ns = 0
        self.sample_sent_ns = 0  # system clock, ns, when the current sample went out
        self._said_commanders = False
        self.command_source = PublisherBinding(
            VOLTAGE_TOPIC, self._on_foreign_command, owner_lookup(self, relative(VOLTAGE_TOPIC)))
        self.bad = BadMessages(self.get_logger().warning)

    # -- the run's state (rfl_plant_sim.plant.run; nothing before configure) ----------------
    @property
    def started(self) -> bool:
        """The run published its sample 0."""
        return self.run is not None and self.run.started

    @property
    def finished(self) -> bool:
        """The run ended (its last sample, a fault, a deactivate or a halt)."""
        return self.run is not None and self.run.finished

    @property
    def fault(self) -> str | None:
        """What ended the run early, one line (the node's main exits 1 on it); else None."""
        return None if self.run is None else self.run.fault

    @property
    def command_fresh(self) -> bool:
        """Real time: the current sample's command came (what the deadline loop waits for,
        rfl_plant_sim.common.realtime).
        """
        return self.run is not None and self.run.command_fresh

    def _build_topics(self) -> None:
        """The publishers, subscriptions and timers of the run (relative names: the namespace
        applies), and its loop statistics.
        """
        p = self._parameter
        lockstep = self.mode == LOCKSTEP
        self.loop_stats = LoopStats(self.dt_ns / NS_PER_S)
        self._stats_due = math.inf
        if self.stats_period_s > 0:
            self._stats_due = time.perf_counter() + self.stats_period_s
        self._clock_msg = Clock()
        own = self.own
        self.pub_stats = own(self.create_publisher(String, relative(LOOP_STATS_TOPIC),
                                                   stats_qos()))
        self.finished_future = Future()
        own(self.create_subscription(String, relative(PLANT_START_TOPIC), self._on_start_request,
                                     start_qos()))
        own(self.create_subscription(
            String, relative(CONTROLLER_STATS_TOPIC), self._on_controller_stats, stats_qos()
        ))
        reliability = str(p("reliability"))
        qos = loop_qos(reliability, lockstep)
        self.pub_state = own(self.create_publisher(JointState, relative(JOINT_STATES_TOPIC), qos))
        self.pub_clock = (
            own(self.create_publisher(Clock, relative(CLOCK_TOPIC), qos)) if lockstep else None
        )
        # Volatile: any controller's publisher matches, rclpy's default QoS included.
        self.sub_voltage = own(self.create_subscription(
            Float64, relative(VOLTAGE_TOPIC),
            bound_callback(self.command_source, self._on_voltage, with_info=True),
            command_qos(reliability, lockstep)
        ))
        self.pub_diagnostics = own(self.create_publisher(
            DiagnosticArray, relative(DIAGNOSTICS_TOPIC), diagnostics_qos()))
        self.diagnostics = DiagnosticsSchedule(self.stats_period_s or 1.0)
        self._saturation = SaturationWindow()
        if self.stats_period_s > 0:
            own(self.create_timer(self.stats_period_s, self._on_diagnostics_timer,
                                  clock=RosClock(clock_type=ClockType.STEADY_TIME)))

    def activate(self) -> None:
        """Let the run start: unmanaged, as ``autostart`` says (once the peers are connected,
        or on ``/rfl/plant_start``); managed, activating is the start request itself.

        Raises
        ------
        TransitionRefused
            The run already ended (a deactivated or finished plant): ``cleanup`` and
            ``configure`` make a new one.
        """
        if self.finished:
            raise TransitionRefused(
                f"the run ended after {self.sim.k} samples: cleanup, then configure, for a new "
                "run")
        if self.managed or self.autostart:  # unmanaged: from the first poll, as it always did
            self._request_start(at_once=self.managed)

    def deactivate(self) -> None:
        """Stop the run as the alpha limit does, without a fault: one more sample stepped with
        ``safe_voltage_v`` and published (its ``effort[0]`` shows it), then no more stepping;
        later commands are ignored (counted). A plant that has not started only stops waiting.
        """
        if self._start_timer is not None:
            self.release(self._start_timer)
            self._start_timer = None
        if not self.started or self.finished:
            return
        safe = self.supervisor.safe_voltage_v
        self.get_logger().info(
            f"deactivated at sample {self.sim.k}: stepping once with the safe voltage {safe:g} V, "
            "then stopping")
        self._advance(safe)
        if not self.finished:
            self._finish()

    def cleanup(self) -> None:
        """Forget the run (final statistics first if it still ran)."""
        self.halt()
        if self.run is not None:
            self.run.forget()
        self._timer = self._watchdog_timer = self._start_timer = None

    def apply_live_parameters(self, values: dict[str, object]) -> None:
        """``watchdog_s``, ``safe_voltage_v`` and ``alpha_limit_rad`` apply from the next
        sample (:meth:`PlantSupervisor.apply_live`); before configure they are only stored,
        and configure reads them.
        """
        if self.supervisor is None:
            return
        self.supervisor.apply_live(values)
        for name, value in values.items():
            self.get_logger().info(f"parameter {name} = {value} applies from now")
        if "watchdog_s" in values:
            self._arm_lockstep_watchdog()

    def run_active(self) -> bool:
        """The run is active from activate until it ends (also while it waits for peers)."""
        return self.active and not self.finished

    def in_force(self, name: str, value: object) -> float:
        """The limit a parameter value means (:func:`limit_in_force`)."""
        return limit_in_force(self.mode, name, float(value))  # type: ignore[arg-type]

    def _arm_lockstep_watchdog(self) -> None:
        """(Re)create the lock-step silence check at the supervisor's period (none when off)."""
        if self._watchdog_timer is not None:
            self.release(self._watchdog_timer)
            self._watchdog_timer = None
        check_period = self.supervisor.silence_check_period_s
        if check_period is not None and not self.finished:
            self._watchdog_timer = self.own(self.create_timer(
                check_period, self._check_lockstep_watchdog,
                clock=RosClock(clock_type=ClockType.STEADY_TIME),
            ))

    def _parameter(self, name: str) -> object:
        return self.get_parameter(name).value

    def _log(self, lines: tuple[LogLine, ...]) -> None:
        # One call per severity: rclpy's logger refuses one call site with two severities.
        logger = self.get_logger()
        for line in lines:
            if line.level == WARNING:
                logger.warning(line.text)
            else:
                logger.info(line.text)

    # -- start and stop ------------------------------------------------------------------
    def peers_ready(self) -> bool:
        """True when enough subscribers listen and one controller's commands can arrive.

        Both counts are matches of this node's own endpoints: its joint_states publisher with
        ``min_subscribers`` subscriptions, its voltage subscription with exactly one publisher
        (this node's side of that match; docs/conventions.md, Lock-step protocol). With
        several the plant waits and says so once: it takes the commands of one controller.
        """
        commanders = self.sub_voltage.get_publisher_count()
        if commanders > 1 and not self._said_commanders:  # one controller at a time
            self._said_commanders = True
            nodes = endpoint_nodes(self.get_publishers_info_by_topic(relative(VOLTAGE_TOPIC)))
            self.get_logger().warning(
                f"waiting to start: {commanders} publishers on {VOLTAGE_TOPIC} ({nodes}); the "
                "plant takes the commands of one controller")
        return (
            self.pub_state.get_subscription_count() >= self.min_subscribers
            and commanders == 1
        )

    def _try_autostart(self) -> None:
        if self.peers_ready():
            self.start()

    def _on_start_request(self, _msg: String) -> None:
        """``/rfl/plant_start``: start a plant that waits (``autostart: false``; an inactive
        plant ignores it).
        """
        if not self.active or self.started or self._start_timer is not None:
            return
        self.get_logger().info(
            f"start requested on {PLANT_START_TOPIC}: starting once the peers are connected"
        )
        self._request_start(at_once=True)

    def _request_start(self, at_once: bool = True) -> None:
        """Start now (``at_once``) if the peers are connected, else once they are: the plant's
        own view of the graph decides (:meth:`peers_ready`, polled every
        :data:`START_POLL_S`).
        """
        if at_once and self.peers_ready():
            self.start()
        elif self._start_timer is None and not self.started:
            self._start_timer = self.own(self.create_timer(START_POLL_S, self._try_autostart))

    def start(self) -> None:
        """Publish sample 0 and, in real time, start the wall-clock timer."""
        if self.started:
            return
        sample = self.run.start()
        if self._start_timer is not None:
            self._start_timer.cancel()
        # One controller: bound now to the sole publisher (else to the first command's).
        self.command_source.bind_sole(self.get_publishers_info_by_topic(relative(VOLTAGE_TOPIC)))
        self.schedule.start(time.perf_counter())
        if self.mode == REALTIME:
            self.stamp_origin_ns = self.get_clock().now().nanoseconds // self.dt_ns * self.dt_ns
        self._publish(sample)
        if self.mode == REALTIME and self.tick_source == "timer":
            self._timer = self.own(self.create_timer(self.dt_ns / NS_PER_S, self._on_tick))

    def _finish(self) -> None:
        self.run.end()
        self.done = self.shutdown_when_done
        if self._timer is not None:
            self._timer.cancel()
        self.publish_loop_stats(final=True)
        if not self.finished_future.done():
            self.finished_future.set_result(True)
        self.get_logger().info(self.run.summary_line())

    def stop_run(self, reason: str, kind: str = "stopped") -> None:
        """End the run now with ``fault = reason`` (logged as an error); idempotent."""
        if self.finished:
            return
        self.run.end(reason, kind)
        self.get_logger().error(reason)
        self._finish()
        if self._watchdog_timer is not None:
            self._watchdog_timer.cancel()

    def halt(self) -> None:
        """Stop stepping now without a fault (``rfl hil`` after SIGINT/SIGTERM); idempotent."""
        if self.started and not self.finished:
            self._finish()
        if self._watchdog_timer is not None:
            self._watchdog_timer.cancel()

    def close(self) -> None:
        """The node's main calls this at shutdown (SIGINT/SIGTERM): log the final counts."""
        if not self.configured:
            return
        self.halt()
        for line in (self.bad.summary(), refused_summary([self.command_source])):
            if line is not None:
                self.get_logger().warning(line)

    # -- stepping ------------------------------------------------------------------------
    def _publish(self, sample: PlantSample) -> None:
        # Before anything goes out: a lock-step command sent before this moment answers an
        # earlier sample (common.send_order).
        self.sample_sent_ns = time.time_ns()
        t_ns = self.stamp_origin_ns + sample.k * self.dt_ns
        sec, nanosec = divmod(t_ns, NS_PER_S)
        if self.pub_clock is not None:
            stamp = self._clock_msg.clock
            stamp.sec, stamp.nanosec = sec, nanosec
            self.pub_clock.publish(self._clock_msg)
        self._alpha_rad = deg_to_rad(sample.alpha_deg)
        data = self._encoder.encode(  # CDR bytes: rclpy publishes them as they are (common.cdr)
            sec, nanosec, (deg_to_rad(sample.theta_deg), self._alpha_rad),
            (deg_to_rad(sample.theta_rate_deg_s), deg_to_rad(sample.alpha_rate_deg_s)),
            (sample.u_prev_v, 0.0))
        now = time.perf_counter()
        self.loop_stats.published(sample.k, now)
        self.pub_state.publish(data)
        # Real time: the statistics go out with a command (_on_voltage); here only when no
        # command did for a whole extra period (a silent controller).
        slack = self.stats_period_s if self.mode == REALTIME else 0.0
        if now >= self._stats_due + slack:
            self.publish_loop_stats()

    def _advance(self, command_v: float) -> None:
        sample = self.run.advance(command_v)
        if sample is None:  # the run's last sample was stepped
            self._finish()
            return
        self._publish(sample)
        fault = self.supervisor.published(self._alpha_rad, self.sim.k)
        if fault is not None:
            self.stop_run(fault.reason, kind=fault.kind)

    def _on_foreign_command(self, line: str) -> None:
        """A second publisher's first command: logged; in lock-step the run ends, since its
        commands would step the plant (the run would no longer be this controller's).
        """
        self.get_logger().warning(line)
        if self.mode == LOCKSTEP and self.started:
            source = self.command_source
            self.stop_run(
                f"lock-step needs exactly one controller: a second publisher, "
                f"{source.who(source.first_foreign or b'')}, sent a command on "
                f"{VOLTAGE_TOPIC} at sample {self.sim.k}; run stopped",
                kind=FAULT_FOREIGN_PUBLISHER)

    def _on_voltage(self, msg: Float64, info: dict | None = None) -> None:
        run = self.run  # made at configure, before this subscription
        if not run.running:
            run.ignore()
            return
        if run.lockstep and sent_before(info, self.sample_sent_ns):
            # sent before the current sample was published: a second command for an earlier
            # sample, refused and counted; it neither steps the plant nor feeds its watchdog
            self._refuse_excess()
            return
        self.loop_stats.command(time.perf_counter())
        decision = run.command(float(msg.data), time.monotonic())
        self._log(decision.log)
        if decision.voltage_v is None:  # non-finite, real time: the last good one stays held
            return
        if run.lockstep:
            self._advance(decision.voltage_v)
        elif time.perf_counter() >= self._stats_due:
            # The periodic statistics (0.3-0.6 ms of work) go out here, where the period has the
            # most slack left: the sample's command is in and the next tick is ~1.7 ms away.
            self.publish_loop_stats()

    def _refuse_excess(self) -> None:
        """Count a lock-step command beyond one per sample; log the first."""
        if self.run.refuse_excess():
            self.get_logger().warning(
                f"lock-step: a second command for sample {self.sim.k - 1} or before (sent "
                f"before sample {self.sim.k} was published) refused; such commands are counted "
                "(excess_commands), never applied")

    def _on_tick(self) -> None:
        if self.finished or not self.started:  # ended, or cleaned up since the tick was due
            return
        self.loop_stats.tick(self.sim.k)
        decision = self.run.tick(time.monotonic())
        self._log(decision.log)
        self._advance(decision.voltage_v)

    def _check_lockstep_watchdog(self) -> None:
        if not self.started or self.finished:
            return
        fault = self.supervisor.check_silence(time.monotonic(), self.sim.k)
        if fault is not None:
            self.stop_run(fault.reason, kind=fault.kind)

    # -- real-time loop (docs/realtime.md) -----------------------------------------------
    def next_deadline(self) -> float | None:
        """perf_counter time at which the next real-time tick is due (None: not loop-driven).

        :class:`~rfl_plant_sim.plant.supervisor.DeadlineSchedule` decides; a re-anchor is
        counted in ``deadline_resyncs`` and shifts the loop statistics' schedule.
        """
        if self.mode != REALTIME or self.tick_source != "loop" or not self.started:
            return None
        deadline = self.schedule.next_deadline(
            self.sim.k, time.perf_counter(), self.loop_stats.last_t
        )
        if deadline.resync_s is not None:
            self.loop_stats.reanchor(deadline.resync_s)
        return deadline.due

    def on_deadline(self) -> None:
        """The real-time tick, called by :func:`rfl_plant_sim.common.realtime.drive_plant`."""
        self._on_tick()

    # -- statistics ----------------------------------------------------------------------
    def _on_controller_stats(self, msg: String) -> None:
        if len(msg.data) > CONTROLLER_STATS_MAX_CHARS:  # not a controller's statistics
            self.bad.add(CONTROLLER_STATS_TOPIC,
                         f"longer than {CONTROLLER_STATS_MAX_CHARS} characters")
            return
        try:
            self.loop_stats.controller = json.loads(msg.data)
        except (ValueError, RecursionError):  # malformed, or nested beyond the parser
            self.bad.add(CONTROLLER_STATS_TOPIC, "not JSON")

    @property
    def samples_published(self) -> int:
        """``/rfl/joint_states`` messages published so far (samples 0 .. k, or 0 .. N-1)."""
        return 0 if self.run is None else self.run.samples_published

    def fault_counts(self) -> dict:
        """The fault, the supervisor's counters and settings, the saturated commands and the
        bad messages (JSON-ready).
        """
        source = self.command_source
        return {**self.run.supervision(),
                "foreign_commands": source.foreign_messages,
                "foreign_command_publishers": source.foreign_publishers,
                "command_publisher": source.to_dict()["bound_publisher"],
                "bad_messages": self.bad.to_dict()}

    def loop_summary(self, final: bool = False) -> dict:
        """The loop statistics so far (see :mod:`rfl_plant_sim.common.loop_stats`)."""
        out = self.loop_stats.summary(final=final)
        out.update(mode=self.mode, tick_source=self.tick_source, executor=self.executor_kind,
                   deadline_resyncs=self.schedule.resyncs, final=final,
                   changes=list(self.changes), stopped_by=self.stopped_by)
        out["faults"] = self.fault_counts()
        return out

    def publish_loop_stats(self, final: bool = False) -> None:
        """Publish the statistics (JSON in std_msgs/String) on ``/rfl/loop_stats``."""
        if final:
            data = self.loop_summary(final=True)
            data["final"] = True
            self.final_stats = data
        else:
            data = self.loop_stats.snapshot()
            data.update(mode=self.mode, tick_source=self.tick_source, final=False)
        self._stats_due = time.perf_counter() + self.stats_period_s
        out = String()
        out.data = json.dumps(data)
        self.pub_stats.publish(out)
        self.publish_diagnostics(data)

    # -- /diagnostics (docs/diagnostics.md) ------------------------------------------------
    def publish_diagnostics(self, stats: dict | None = None) -> None:
        """Publish the plant's statuses on ``/diagnostics``, from ``stats`` (a loop statistics
        message) or from the cumulative statistics.
        """
        sup = self.supervisor
        faults = self.fault_counts()
        saturation = self._saturation.update(self.sim.saturated_commands, self.sim.k)
        values = plant_values(stats or self.loop_stats.summary(), faults, saturation,
                              self.bad.total, sup.watchdog_active)
        values.update(self.change_values())
        context = {"mode": self.mode, "samples": self.samples_published,
                   "watchdog_s": faults["watchdog_s"], "safe_voltage_v": sup.safe_voltage_v,
                   "alpha_limit_rad": sup.alpha_limit_rad, "profile": self.profile.name,
                   **self.change_context()}
        statuses = evaluate(self.get_name(), PLANT_CHECKS, values, self.mode == REALTIME,
                            context, self.run.state_text(self.active))
        self.pub_diagnostics.publish(
            to_message(statuses, self.get_clock().now().nanoseconds, self.model.name))
        self.diagnostics.published()

    def _on_diagnostics_timer(self) -> None:
        """While the statistics do not go out (not started, finished, a stalled lock-step)."""
        if self.diagnostics.idle_due():
            self.publish_diagnostics()


def main(args: list[str] | None = None) -> None:
    """``ros2 run rfl_plant_sim plant_node``."""
    run_node(PlantNode, args)

