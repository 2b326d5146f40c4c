"""A plant run on plain numbers: its counts and what commands and ticks do, as the node uses it."""

from __future__ import annotations

import math

import numpy as np

from rfl_plant_sim.plant.limits import SATURATION_V
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_plant_sim.plant.run import PlantRun
from rfl_plant_sim.plant.simulator import PlantSimulator
from rfl_plant_sim.plant.supervisor import PlantSupervisor

DT_NS = 2_000_000
T0 = 1000.0  # a hand-driven monotonic clock, s


def make_run(mode: str, n_samples: int = 0) -> PlantRun:
    sim = PlantSimulator(load_model_file(paper_model_path()))
    return PlantRun(sim, PlantSupervisor(mode, DT_NS, SATURATION_V), n_samples)


def test_a_lockstep_run_steps_once_per_command_and_ends_after_its_samples() -> None:
    run = make_run("lockstep", n_samples=3)
    assert run.samples_published == 0 and not run.running
    first = run.start()
    assert first.k == 0 and run.running and run.samples_published == 1
    reference = PlantSimulator(load_model_file(paper_model_path()))
    for k, volts in enumerate([1.0, -2.0]):
        decision = run.command(volts, T0 + k * 0.002)
        assert decision.voltage_v == volts  # lock-step: the node steps with it
        sample = run.advance(decision.voltage_v)
        reference.step(volts)
        assert sample.k == k + 1 and sample.theta_deg == reference.measure().theta_deg
    assert run.advance(0.5) is None  # the third step was the run's last sample
    assert run.samples_published == 3
    assert run.end() and not run.end()  # ended once
    assert not run.running and run.commands_received == 2 and run.fault is None
    assert run.refuse_excess() and not run.refuse_excess()  # the first is the one to log
    assert run.excess_commands == 2


def test_realtime_holds_the_newest_command_and_counts_late_ticks() -> None:
    run = make_run("realtime")
    run.start()
    run.command(1.0, T0)
    run.command(2.0, T0 + 0.0005)  # a second command for the same sample replaces the first
    assert run.excess_commands == 1 and run.latest_command_v == 2.0 and run.command_fresh
    assert run.tick(T0 + 0.002).voltage_v == 2.0
    assert run.late_commands == 0 and not run.command_fresh
    assert run.tick(T0 + 0.004).voltage_v == 2.0  # no command came: held, and late
    assert run.late_commands == 1
    decision = run.command(math.nan, T0 + 0.005)  # refused: the last good one stays held
    assert decision.voltage_v is None and run.latest_command_v == 2.0
    assert run.commands_received == 3


def test_an_ended_run_keeps_its_fault_and_counts_after_it_is_forgotten() -> None:
    run = make_run("realtime")
    run.ignore()
    run.start()
    assert run.end("alpha limit", "alpha_limit")
    run.forget()
    assert not run.started and not run.finished and run.ignored_commands == 1
    counts = run.supervision()
    assert counts["fault"] == "alpha limit" and counts["fault_kind"] == "alpha_limit"
    assert np.isfinite(counts["safe_voltage_v"])


def test_the_state_line_and_the_end_line_follow_the_run() -> None:
    run = make_run("lockstep", n_samples=0)
    assert run.state_text(active=False) == "inactive"
    assert run.state_text(active=True) == "waiting for peers"
    run.start()
    run.advance(run.command(1.0, T0).voltage_v)
    assert run.state_text(active=True) == "running, sample 1"
    run.end("watchdog: silent", "watchdog")
    assert run.state_text(active=True) == "finished after 1 samples (watchdog)"
    assert run.summary_line().startswith("finished after 1 samples; late commands 0, ")
    counts = run.supervision()
    assert counts["excess_commands"] == 0 and counts["saturated_commands"] == 0
