"""ROS 2 node simulating the rotary flexible link (hardware in the loop).

Publishes ``/rfl/joint_states`` (and ``/clock`` in lock-step), subscribes ``/rfl/voltage``.

Modes
-----
realtime
    The plant advances at ``rate_hz`` on wall-clock time with the latest command held
    (zero-order hold). Late or missing commands are counted, never waited for. The tick comes
    from absolute ``time.perf_counter`` deadlines (``tick_source: loop``, default; the node's
    main or ``rfl hil`` drives it, :func:`rfl_plant_sim.common.realtime.drive_plant`) or from an rclpy
    wall timer (``tick_source: timer``). Loop statistics (rate, period deviation, round trip,
    late and missing commands, the controller's compute time) go out as JSON on
    ``/rfl/loop_stats`` every ``stats_period_s`` and once more, final, at the end
    (:mod:`rfl_plant_sim.common.loop_stats`; docs/realtime.md). ``rt_priority`` > 0 asks for SCHED_FIFO.
    With ``autostart: false`` a message on ``/rfl/plant_start`` starts the plant.
lockstep
    The plant advances one sample only after the command for the current sample arrived, and
    publishes ``/clock`` before each sample; the run is deterministic.

Faults (issue 6; parameters ``watchdog_s``, ``safe_voltage_v``, ``alpha_limit_rad``)
-------------------------------------------------------------------------------------
controller-silence watchdog
    ``watchdog_s`` (0: the mode's default, 0.05 s in real time and 1 s in lock-step; < 0
    disables). In real time, a tick that finds no command for longer than that (and for at
    least as many samples, so a stall of the plant's own process does not count) applies
    ``safe_voltage_v`` (default 0 V) instead of the held command, logs once, counts the trip
    (``watchdog_trips``) and the samples (``watchdog_samples``), and resumes the controller's
    commands as soon as they return. Before the first command (DDS discovery at start-up can
    lose the first samples) the plant applies ``safe_voltage_v`` and the watchdog is not armed.
    In lock-step the plant cannot step without a command: once the first command arrived, the
    watchdog ends the run (``fault``, the process exits 1, ``rfl hil`` fails with one line).
non-finite commands
    are ignored and counted (``non_finite_commands``, logged once): in real time the last good
    command stays held (and the watchdog keeps running); in lock-step the sample is stepped with
    the last good command (0 V before the first), so the run goes on deterministically.
alpha limit
    ``alpha_limit_rad`` (default 0.15 rad = 8.6 deg, paper eq. 17; 0 disables): when a published
    |alpha| exceeds it, the next sample is stepped with ``safe_voltage_v`` whatever the
    command, published (its ``effort[0]`` shows the safe voltage) and the run stops with
    ``fault`` set; ``rfl hil`` reports it.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String

from rfl_plant_sim.common.loop_stats import LoopStats
from rfl_plant_sim.common.realtime import (
    CATCH_UP_PERIOD_FRACTION,
    DEFAULT_BUSY_WAIT_S,
    EXECUTORS,
    MAX_CATCH_UP_PERIODS,
    TICK_SOURCES,
    loop_qos,
    run_realtime_node,
)
from rfl_plant_sim.common.wire import (
    CLOCK_TOPIC,
    CONTROLLER_STATS_TOPIC,
    JOINT_NAMES,
    JOINT_STATES_TOPIC,
    LOOP_STATS_TOPIC,
    PLANT_START_TOPIC,
    VOLTAGE_TOPIC,
    deg_to_rad,
)
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_plant_sim.plant.simulator import PlantSample, PlantSimulator

__all__ = ["PlantNode", "main"]

MODES = ("realtime", "lockstep")
#: Controller-silence watchdog per mode when ``watchdog_s`` is 0, s (issue 6).
WATCHDOG_DEFAULT_S = {"realtime": 0.05, "lockstep": 1.0}
#: Default alpha safety limit, rad (paper eq. 17: |alpha| < 8.6 deg).
ALPHA_LIMIT_RAD = 0.15
#: Watchdog trips logged individually; later ones are only counted.
MAX_LOGGED_TRIPS = 10
#: How often (s) a lock-step plant checks whether its peers are connected before it starts.
START_POLL_S = 0.01


class PlantNode(Node):
    """The simulated RFL; see the module docstring for the two modes."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("rfl_plant", **kwargs)
        self.declare_parameter("model_file", "")
        self.declare_parameter("mode", "realtime")
        self.declare_parameter("rate_hz", 0.0)
        self.declare_parameter("initial_state", [0.0])
        self.declare_parameter("saturation_v", 10.0)
        self.declare_parameter("noise_std_deg", 0.0)
        self.declare_parameter("noise_seed", -1)
        self.declare_parameter("quantization_deg", 0.0)
        self.declare_parameter("integrator", "")
        self.declare_parameter("duration_s", 0.0)
        self.declare_parameter("autostart", True)
        self.declare_parameter("min_subscribers", 1)
        self.declare_parameter("shutdown_when_done", False)

        p = self.get_parameter
        model_file = p("model_file").value or str(paper_model_path())
        self.model = load_model_file(model_file)
        self.mode = str(p("mode").value)
        if self.mode not in MODES:
            raise ValueError(f"parameter mode must be one of {MODES}, got {self.mode!r}")
        x0 = list(p("initial_state").value)
        seed = int(p("noise_seed").value)
        self.sim = PlantSimulator(
            self.model,
            saturation_v=float(p("saturation_v").value),
            initial_state=np.array(x0) if len(x0) == self.model.order else None,
            noise_std_deg=float(p("noise_std_deg").value),
            noise_seed=seed if seed >= 0 else None,
            quantization_deg=float(p("quantization_deg").value),
            integrator=str(p("integrator").value) or None,
        )
        rate = float(p("rate_hz").value) or 1.0 / self.model.dt
        self.dt_ns = int(round(1e9 / rate))
        duration = float(p("duration_s").value)
        self.n_samples = int(round(duration * 1e9 / self.dt_ns)) if duration > 0 else 0
        self.min_subscribers = int(p("min_subscribers").value)
        self.shutdown_when_done = bool(p("shutdown_when_done").value)
        self.done = False

        lockstep = self.mode == "lockstep"
        qos = self._init_realtime(lockstep)
        self.pub_state = self.create_publisher(JointState, JOINT_STATES_TOPIC, qos)
        self.pub_clock = self.create_publisher(Clock, CLOCK_TOPIC, qos) if lockstep else None
        self.create_subscription(Float64, VOLTAGE_TOPIC, self._on_voltage, qos)

        self.started = False
        self.finished = False
        self.latest_command_v = 0.0
        self.command_fresh = False
        self.commands_received = 0
        self.late_commands = 0
        self.ignored_commands = 0
        self._init_faults()
        self._msg = JointState()
        self._msg.name = list(JOINT_NAMES)
        self._timer = None
        self._start_timer = None
        if bool(p("autostart").value):
            self._start_timer = self.create_timer(START_POLL_S, self._try_autostart)
        self.get_logger().info(
            f"plant '{self.model.name}' in {self.mode} mode, dt={self.dt_ns / 1e9:g} s, "
            f"integrator={self.sim.integrator}, "
            f"{self.n_samples or 'unlimited'} samples"
        )

    # -- start and stop ------------------------------------------------------------------
    def peers_ready(self) -> bool:
        """True when enough subscribers listen and a controller publishes commands."""
        return (
            self.pub_state.get_subscription_count() >= self.min_subscribers
            and self.count_publishers(VOLTAGE_TOPIC) >= 1
        )

    def _try_autostart(self) -> None:
        if self.peers_ready():
            self.start()

    def start(self) -> None:
        """Publish sample 0 and, in real time, start the wall-clock timer."""
        if self.started:
            return
        self.started = True
        if self._start_timer is not None:
            self._start_timer.cancel()
        self.t_start = time.perf_counter()
        self._publish(self.sim.measure())
        if self.mode == "realtime" and self.tick_source == "timer":
            self._timer = self.create_timer(self.dt_ns / 1e9, self._on_tick)

    def _finish(self) -> None:
        self.finished = True
        self.done = self.shutdown_when_done
        if self._timer is not None:
            self._timer.cancel()
        self.publish_loop_stats(final=True)
        if not self.finished_future.done():
            self.finished_future.set_result(True)
        self.get_logger().info(
            f"finished after {self.sim.k} samples; late commands {self.late_commands}, "
            f"non-finite commands {self.non_finite_commands}, watchdog trips "
            f"{self.watchdog_trips} ({self.watchdog_samples} samples at the safe voltage)"
        )

    # -- stepping ------------------------------------------------------------------------
    def _publish(self, sample: PlantSample) -> None:
        t_ns = sample.k * self.dt_ns
        sec, nanosec = divmod(t_ns, 1_000_000_000)
        if self.pub_clock is not None:
            stamp = self._clock_msg.clock
            stamp.sec, stamp.nanosec = sec, nanosec
            self.pub_clock.publish(self._clock_msg)
        msg = self._msg
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
        msg.position = [deg_to_rad(sample.theta_deg), deg_to_rad(sample.alpha_deg)]
        msg.velocity = [deg_to_rad(sample.theta_rate_deg_s), deg_to_rad(sample.alpha_rate_deg_s)]
        msg.effort = [sample.u_prev_v, 0.0]
        now = time.perf_counter()
        self.loop_stats.published(sample.k, now)
        self.pub_state.publish(msg)
        # Real time: the statistics go out with a command (_on_voltage); here only when no
        # command did for a whole extra period (a silent controller).
        slack = self.stats_period_s if self.mode == "realtime" else 0.0
        if now >= self._stats_due + slack:
            self.publish_loop_stats()

    def _advance(self, command_v: float) -> None:
        self.sim.step(self._alpha_limit_command(command_v))
        if self.n_samples and self.sim.k >= self.n_samples:
            self._finish()
            return
        self._publish(self.sim.measure())
        self._check_alpha_limit()

    def _on_voltage(self, msg: Float64) -> None:
        if not self.started or self.finished:
            self.ignored_commands += 1
            return
        self.loop_stats.command(time.perf_counter())
        self.commands_received += 1
        command = self._accept_command(float(msg.data))
        if command is None:  # non-finite, real time: ignored, the last good command stays held
            return
        if self.mode == "lockstep":
            self._advance(command)
        else:
            self.latest_command_v = command
            self.command_fresh = True
            # The periodic statistics (0.3-0.6 ms of work) go out here, where the period has the
            # most slack left: the sample's command is in and the next tick is ~1.7 ms away.
            if time.perf_counter() >= self._stats_due:
                self.publish_loop_stats()

    def _on_tick(self) -> None:
        if self.finished:
            return
        self.loop_stats.tick(self.sim.k)
        if not self.command_fresh:
            self.late_commands += 1
        self.command_fresh = False
        self._advance(self._watchdog_command(self.latest_command_v))


    # -- faults: watchdog, non-finite commands, alpha limit (issue 6) ---------------------
    def _init_faults(self) -> None:
        """Declare the fault parameters and counters (see the module docstring)."""
        self.declare_parameter("watchdog_s", 0.0)
        self.declare_parameter("safe_voltage_v", 0.0)
        self.declare_parameter("alpha_limit_rad", ALPHA_LIMIT_RAD)
        p = self.get_parameter
        watchdog = float(p("watchdog_s").value)
        if watchdog == 0.0:
            watchdog = WATCHDOG_DEFAULT_S[self.mode]
        self.watchdog_s = watchdog if watchdog > 0 else math.inf
        self.safe_voltage_v = float(p("safe_voltage_v").value)
        if not abs(self.safe_voltage_v) <= self.sim.saturation_v:
            raise ValueError(
                f"parameter safe_voltage_v must lie within +-saturation_v "
                f"({self.sim.saturation_v:g} V), got {self.safe_voltage_v}"
            )
        self.alpha_limit_rad = float(p("alpha_limit_rad").value)
        if not (math.isfinite(self.alpha_limit_rad) and self.alpha_limit_rad >= 0):
            raise ValueError(
                f"parameter alpha_limit_rad must be >= 0 (0 disables), got {self.alpha_limit_rad}"
            )
        self.fault: str | None = None
        self.fault_kind: str | None = None
        self.non_finite_commands = 0
        self.watchdog_trips = 0
        self.watchdog_samples = 0
        self.watchdog_active = False
        self.last_good_command_v = 0.0
        self._last_command_t: float | None = None
        self._ticks_without_command = 0
        self._watchdog_ticks = (
            math.ceil(self.watchdog_s * 1e9 / self.dt_ns - 1e-9)
            if math.isfinite(self.watchdog_s) else 0
        )
        self._alpha_tripped = False
        self._watchdog_timer = None
        if self.mode == "lockstep" and math.isfinite(self.watchdog_s):
            period = min(max(self.watchdog_s / 5, 0.01), 0.2)
            self._watchdog_timer = self.create_timer(
                period, self._check_lockstep_watchdog,
                clock=RosClock(clock_type=ClockType.STEADY_TIME),
            )

    def _accept_command(self, value: float) -> float | None:
        """A received command: the voltage to use, or None to ignore it (real time, non-finite)."""
        if not math.isfinite(value):
            self.non_finite_commands += 1
            if self.non_finite_commands == 1:
                self.get_logger().warning(
                    f"ignoring non-finite command {value!r} at sample {self.sim.k} (counted; "
                    f"holding the last good command {self.last_good_command_v:g} V)"
                )
            if self.mode != "lockstep":
                return None
            self._last_command_t = time.monotonic()  # the plant steps: the watchdog is fed
            return self.last_good_command_v
        self._last_command_t = time.monotonic()
        self._ticks_without_command = 0
        self.last_good_command_v = value
        if self.watchdog_active:
            self.watchdog_active = False
            if self.watchdog_trips <= MAX_LOGGED_TRIPS:
                self.get_logger().info(
                    f"commands resumed at sample {self.sim.k} after {self.watchdog_samples} "
                    f"samples at the safe voltage (trip {self.watchdog_trips})"
                )
        return value

    def _watchdog_command(self, held_v: float) -> float:
        """Real-time tick: the held command, or the safe voltage when the controller is silent."""
        if self._last_command_t is None:  # no good command yet (the controller still connects)
            return self.safe_voltage_v  # the watchdog arms with the first one
        now = time.monotonic()
        self._ticks_without_command += 1
        silent = now - self._last_command_t
        # Silent for watchdog_s of wall time *and* for as many plant samples: a stall of the
        # whole process (the plant did not tick either, then catches up) is not the controller's.
        if silent <= self.watchdog_s or self._ticks_without_command < self._watchdog_ticks:
            return held_v
        if not self.watchdog_active:
            self.watchdog_active = True
            self.watchdog_trips += 1
            if self.watchdog_trips <= MAX_LOGGED_TRIPS:
                self.get_logger().warning(
                    f"watchdog: no command for {silent * 1e3:.1f} ms (limit "
                    f"{self.watchdog_s * 1e3:g} ms): applying the safe voltage "
                    f"{self.safe_voltage_v:g} V from sample {self.sim.k}"
                    + ("; further trips are counted, not logged"
                       if self.watchdog_trips == MAX_LOGGED_TRIPS else "")
                )
        self.watchdog_samples += 1
        return self.safe_voltage_v

    def _check_lockstep_watchdog(self) -> None:
        if not self.started or self.finished:
            return
        now = time.monotonic()
        if self._last_command_t is None:
            # Armed by the first command, as in real time: a cold controller process may take
            # longer than watchdog_s to answer sample 0 (imports, first-call set-up).
            return
        silent = now - self._last_command_t
        if silent > self.watchdog_s:
            self.watchdog_trips += 1
            self.stop_run(
                f"lock-step watchdog: no command for sample {self.sim.k} within "
                f"{self.watchdog_s:g} s (is the controller alive?); run ended",
                kind="watchdog",
            )

    def _alpha_limit_command(self, command_v: float) -> float:
        """The voltage to step with: the safe voltage once the alpha limit tripped."""
        return self.safe_voltage_v if self._alpha_tripped else command_v

    def _check_alpha_limit(self) -> None:
        """After publishing a sample: stop after the safe step, or trip on |alpha| > limit."""
        if self._alpha_tripped:
            self.stop_run(self._alpha_message, kind="alpha_limit")
            return
        alpha = self._msg.position[1]
        if self.alpha_limit_rad > 0 and not abs(alpha) <= self.alpha_limit_rad:
            self._alpha_tripped = True
            self._alpha_message = (
                f"alpha limit: |alpha| = {abs(alpha):.4f} rad > {self.alpha_limit_rad:g} rad "
                f"at t = {self.sim.k * self.dt_ns / 1e9:.3f} s (sample {self.sim.k}); "
                f"applied the safe voltage {self.safe_voltage_v:g} V and stopped the run"
            )

    def stop_run(self, reason: str, kind: str = "stopped") -> None:
        """End the run now with ``fault = reason`` (logged as an error); idempotent."""
        if self.finished:
            return
        self.fault, self.fault_kind = reason, kind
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
        self.halt()

    @property
    def samples_published(self) -> int:
        """``/rfl/joint_states`` messages published so far (samples 0 .. k, or 0 .. N-1)."""
        if not self.started:
            return 0
        if self.n_samples and self.sim.k >= self.n_samples:
            return self.n_samples
        return self.sim.k + 1

    def fault_counts(self) -> dict:
        """The fault counters and the fault (JSON-ready)."""
        return {
            "fault": self.fault, "fault_kind": self.fault_kind,
            "non_finite_commands": self.non_finite_commands,
            "watchdog_trips": self.watchdog_trips, "watchdog_samples": self.watchdog_samples,
            "watchdog_s": self.watchdog_s if math.isfinite(self.watchdog_s) else None,
            "safe_voltage_v": self.safe_voltage_v, "alpha_limit_rad": self.alpha_limit_rad,
        }

    # -- real-time loop and statistics (issue 5; docs/realtime.md) -------------------------
    def _init_realtime(self, lockstep: bool) -> QoSProfile:
        """Declare the loop parameters, create the statistics; returns the loop topics' QoS."""
        self.declare_parameter("tick_source", "loop")
        self.declare_parameter("executor", "events")
        self.declare_parameter("reliability", "reliable")
        self.declare_parameter("rt_priority", 0)
        self.declare_parameter("busy_wait_us", round(DEFAULT_BUSY_WAIT_S * 1e6, 3))
        self.declare_parameter("stats_period_s", 1.0)
        self.declare_parameter("catch_up_period_fraction", CATCH_UP_PERIOD_FRACTION)
        p = self.get_parameter
        self.tick_source = str(p("tick_source").value)
        if self.tick_source not in TICK_SOURCES:
            raise ValueError(
                f"parameter tick_source must be one of {TICK_SOURCES}, got {self.tick_source!r}"
            )
        self.executor_kind = str(p("executor").value)
        if self.executor_kind not in EXECUTORS:
            raise ValueError(
                f"parameter executor must be one of {EXECUTORS}, got {self.executor_kind!r}"
            )
        self.rt_priority = int(p("rt_priority").value)
        self.busy_wait_s = max(0.0, float(p("busy_wait_us").value) * 1e-6)
        self.stats_period_s = float(p("stats_period_s").value)
        self.catch_up_period_fraction = float(p("catch_up_period_fraction").value)
        if not 0.0 <= self.catch_up_period_fraction <= 1.0:
            raise ValueError(
                "parameter catch_up_period_fraction must be in [0, 1], got "
                f"{self.catch_up_period_fraction}"
            )
        self.t_start = math.nan
        self._deadline_offset = 0.0
        self.deadline_resyncs = 0
        self.loop_stats = LoopStats(self.dt_ns / 1e9)
        self._stats_due = math.inf
        if self.stats_period_s > 0:
            self._stats_due = time.perf_counter() + self.stats_period_s
        self._clock_msg = Clock()
        stats_qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=5, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
        self.pub_stats = self.create_publisher(String, LOOP_STATS_TOPIC, stats_qos)
        self.finished_future = Future()
        self.create_subscription(String, PLANT_START_TOPIC, self._on_start_request, 10)
        self.create_subscription(
            String, CONTROLLER_STATS_TOPIC, self._on_controller_stats, stats_qos
        )
        return loop_qos(str(p("reliability").value), lockstep)

    def _on_start_request(self, _msg: String) -> None:
        """``/rfl/plant_start``: start a plant that waits (``autostart: false``)."""
        if self.started or self._start_timer is not None:
            return
        self.get_logger().info(
            f"start requested on {PLANT_START_TOPIC}: starting once the peers are connected"
        )
        if self.peers_ready():
            self.start()
        else:  # the plant's own view of the graph decides, as with autostart
            self._start_timer = self.create_timer(START_POLL_S, self._try_autostart)

    def _on_controller_stats(self, msg: String) -> None:
        try:
            self.loop_stats.controller = json.loads(msg.data)
        except ValueError:
            pass

    def loop_summary(self, final: bool = False) -> dict:
        """The loop statistics so far (see :mod:`rfl_plant_sim.common.loop_stats`)."""
        out = self.loop_stats.summary(final=final)
        out.update(mode=self.mode, tick_source=self.tick_source, executor=self.executor_kind,
                   deadline_resyncs=self.deadline_resyncs, final=final)
        fault_counts = getattr(self, "fault_counts", None)
        if callable(fault_counts):
            out["faults"] = fault_counts()
        return out

    def publish_loop_stats(self, final: bool = False) -> None:
        """Publish the statistics (JSON in std_msgs/String) on ``/rfl/loop_stats``."""
        if final:
            data = self.loop_summary(final=True)
            data["final"] = True
        else:
            data = self.loop_stats.snapshot()
            data.update(mode=self.mode, tick_source=self.tick_source, final=False)
        self._stats_due = time.perf_counter() + self.stats_period_s
        out = String()
        out.data = json.dumps(data)
        self.pub_stats.publish(out)

    def next_deadline(self) -> float | None:
        """perf_counter time at which the next real-time tick is due (None: not loop-driven).

        Sample k is due at ``t_start + k dt``. Behind schedule (after a stall of the process)
        the plant catches up, but ticks no sooner than ``catch_up_period_fraction`` · dt after
        its previous tick: with the default 0.9 a 30 ms stall (14 periods behind) is made up over
        the next 140 samples, each period 10 % short, instead of a burst of 14 back-to-back
        ticks the controller cannot answer (0 restores the burst). More than
        :data:`~rfl_plant_sim.common.realtime.MAX_CATCH_UP_PERIODS` behind, it re-anchors its
        deadlines (counted in ``deadline_resyncs``) instead.
        """
        if self.mode != "realtime" or self.tick_source != "loop" or not self.started:
            return None
        dt = self.dt_ns / 1e9
        due = self.t_start + self._deadline_offset + (self.sim.k + 1) * dt
        now = time.perf_counter()
        if now - due > MAX_CATCH_UP_PERIODS * dt:
            self._deadline_offset += now - due
            self.loop_stats.reanchor(now - due)
            self.deadline_resyncs += 1
            return now
        last = self.loop_stats.last_t  # the previous tick's publish time (nan before it)
        if math.isfinite(last):
            due = max(due, last + self.catch_up_period_fraction * dt)
        return due

    def on_deadline(self) -> None:
        """The real-time tick, called by :func:`rfl_plant_sim.common.realtime.drive_plant`."""
        self._on_tick()


def main(args: list[str] | None = None) -> None:
    """``ros2 run rfl_plant_sim plant_node``."""
    run_realtime_node(PlantNode, args)


if __name__ == "__main__":
    main()
