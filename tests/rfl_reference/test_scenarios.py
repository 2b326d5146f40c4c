"""Reference scenarios (the paper's three, section 3.5) and scenario files."""

from __future__ import annotations

import pytest

from rfl_reference.scenarios import ScenarioError, load_scenario, load_scenarios, parse_scenario

DT = 0.002


def test_shipped_scenarios_match_the_spec() -> None:
    s = load_scenarios()
    assert {n: sc.duration_s for n, sc in s.items()} == {
        "step": 20.0,
        "variable_periodic_step": 31.0,
        "constant_periodic_step": 61.0,
    }
    step = s["step"].sample(10_000, DT)
    assert step[499] == 0.0 and step[500] == 20.0 and step[-1] == 20.0
    var = s["variable_periodic_step"]
    levels = [var.value_at_ns(int((1.0 + 5.0 * i + 2.5) * 1e9)) for i in range(6)]
    assert levels == [10.0, -10.0, 20.0, -5.0, 15.0, -15.0]
    const = s["constant_periodic_step"]
    assert [const.value_at_ns(int(t * 1e9)) for t in (0.5, 1.0, 5.99, 6.0, 11.0, 60.9)] == [
        0.0, 20.0, 20.0, 0.0, 20.0, 0.0
    ]


def test_values_hold_after_the_end_and_before_the_start() -> None:
    step = load_scenario("step")
    assert step.value_at_ns(int(25e9)) == 20.0 and step.value_at_ns(-5) == 0.0


def test_ramp_and_sine_segments() -> None:
    sc = parse_scenario(
        "custom",
        {"segments": [
            {"ramp": [0.0, 10.0], "duration_s": 2.0},
            {"sine": {"offset_deg": 5.0, "amplitude_deg": 2.0, "frequency_hz": 0.25},
             "duration_s": 4.0},
        ]},
    )
    assert sc.value_at_ns(int(1e9)) == pytest.approx(5.0)
    assert sc.value_at_ns(int(3e9)) == pytest.approx(7.0)  # a quarter period into the sine
    assert sc.duration_s == 6.0


def test_unknown_scenario_lists_known_names() -> None:
    with pytest.raises(ScenarioError, match="unknown scenario 'stepp'.*step"):
        load_scenario("stepp")


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("scenarios: {a: {segments: []}}", "segments is empty"),
        ("scenarios: {a: {segments: [{hold: 1}]}}", "duration_s"),
        ("scenarios: {a: {segments: [{hold: x, duration_s: 1}]}}", "hold"),
        ("scenarios: {a: {segments: [{hold: 1, ramp: [0, 1], duration_s: 1}]}}", "exactly one"),
        ("nothing: here", "top-level 'scenarios'"),
    ],
)
def test_bad_scenario_files(tmp_path, body: str, message: str) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(body)
    with pytest.raises(ScenarioError, match=message):
        load_scenarios(path)
