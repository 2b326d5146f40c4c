"""One run of the plant, without ROS: its state, its command counts and what a command or a
real-time tick does to it.

:class:`PlantRun` holds the simulator and the supervisor of one run (from configure to the
next cleanup) and decides, on plain numbers, what the node then publishes: the node
(:mod:`rfl_plant_sim.plant_node`) converts the messages, calls these methods and publishes the
samples they return. The counts are the run summary's (docs/realtime.md, docs/guarantees.md):

- ``commands_received``: commands taken (each went to the supervisor);
- ``ignored_commands``: commands before the start or after the end of the run;
- ``excess_commands``: commands beyond one per sample (lock-step: refused, never applied;
  real time: the newest of a sample's commands replaced an earlier one);
- ``late_commands``: real-time ticks that came before their sample's command.
"""

from __future__ import annotations

from rfl_plant_sim.plant.simulator import PlantSample, PlantSimulator
from rfl_plant_sim.plant.supervisor import Decision, PlantSupervisor

__all__ = ["PlantRun"]


class PlantRun:
    """The run of ``sim`` under ``supervisor``, ``n_samples`` long (0: until it is ended).

    Parameters
    ----------
    sim
        The run's plant, at sample 0.
    supervisor
        Its fault handling (its mode is the run's).
    n_samples
        Samples the run publishes (0 = unlimited).
    """

    def __init__(self, sim: PlantSimulator, supervisor: PlantSupervisor, n_samples: int) -> None:
        self.sim = sim
        self.supervisor = supervisor
        self.lockstep = supervisor.lockstep
        self.n_samples = n_samples
        self.started = False
        self.finished = False
        #: What ended the run early (a line) and its kind; None for a run that was not.
        self.fault: str | None = None
        self.fault_kind: str | None = None
        #: Real time: the voltage held until the next tick, V, and whether it came for the
        #: current sample.
        self.latest_command_v = 0.0
        self.command_fresh = False
        self.commands_received = 0
        self.ignored_commands = 0
        self.excess_commands = 0
        self.late_commands = 0

    @property
    def running(self) -> bool:
        """Started and not ended: commands and ticks act on it."""
        return self.started and not self.finished

    @property
    def samples_published(self) -> int:
        """Samples published so far (0 .. k, or 0 .. N-1 once the last was stepped)."""
        if not self.started:
            return 0
        if self.n_samples and self.sim.k >= self.n_samples:
            return self.n_samples
        return self.sim.k + 1

    def start(self) -> PlantSample:
        """Start the run: sample 0, to publish."""
        self.started = True
        return self.sim.measure()

    def ignore(self) -> None:
        """Count a command that came while the run is not running."""
        self.ignored_commands += 1

    def refuse_excess(self) -> bool:
        """Count a lock-step command beyond one per sample; True for the first (to log)."""
        self.excess_commands += 1
        return self.excess_commands == 1

    def command(self, value_v: float, now_s: float) -> Decision:
        """Take a command of ``value_v`` V at monotonic time ``now_s`` s: the supervisor's
        decision (its ``voltage_v`` is None for a refused value). In real time the voltage it
        decides is held until the next tick; lock-step steps with it (:meth:`advance`).
        """
        self.commands_received += 1
        decision = self.supervisor.command(value_v, now_s, self.sim.k)
        if decision.voltage_v is not None and not self.lockstep:
            if self.command_fresh:  # one command per sample: the newest replaces this one
                self.excess_commands += 1
            self.latest_command_v = decision.voltage_v
            self.command_fresh = True
        return decision

    def tick(self, now_s: float) -> Decision:
        """The real-time tick at monotonic time ``now_s`` s: the supervisor's decision on the
        held voltage (step with its ``voltage_v``); a tick before its command is late.
        """
        if not self.command_fresh:
            self.late_commands += 1
        self.command_fresh = False
        return self.supervisor.tick(self.latest_command_v, now_s, self.sim.k)

    def advance(self, voltage_v: float) -> PlantSample | None:
        """Step the plant one sample with ``voltage_v`` V (through the supervisor's last
        check): the new sample to publish, or None when the run's last sample was stepped
        (the run is then over: :meth:`end`).
        """
        self.sim.step(self.supervisor.step_voltage(voltage_v))
        if self.n_samples and self.sim.k >= self.n_samples:
            return None
        return self.sim.measure()

    def end(self, fault: str | None = None, kind: str | None = None) -> bool:
        """End the run (with the ``fault`` that ended it, if any): True if it was running."""
        if self.finished:
            return False
        self.finished = True
        if fault is not None:
            self.fault, self.fault_kind = fault, kind
        return True

    def forget(self) -> None:
        """Nothing runs any more (the node cleaned up); the counts stay for the summary."""
        self.started = self.finished = False

    def supervision(self) -> dict:
        """The fault, the supervisor's counters and settings, the excess and the saturated
        commands (JSON-ready).
        """
        return {"fault": self.fault, "fault_kind": self.fault_kind, **self.supervisor.counts(),
                "excess_commands": self.excess_commands,
                "saturated_commands": self.sim.saturated_commands}

    def summary_line(self) -> str:
        """The run's end in one line: samples, late and non-finite commands, watchdog."""
        sup = self.supervisor
        return (f"finished after {self.sim.k} samples; late commands {self.late_commands}, "
                f"non-finite commands {sup.non_finite_commands}, watchdog trips "
                f"{sup.watchdog_trips} ({sup.watchdog_samples} samples at the safe voltage)")

    def state_text(self, active: bool) -> str:
        """Where the run stands, for a status line (``active``: the node is active)."""
        if self.finished:
            return f"finished after {self.sim.k} samples" + (
                f" ({self.fault_kind})" if self.fault else "")
        if self.started:
            return f"running, sample {self.sim.k}"
        return "waiting for peers" if active else "inactive"
