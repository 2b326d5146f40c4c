"""The controller's reference window: the preview of each sample, holds, and what it forgets."""

from __future__ import annotations

import math

from rfl_inverse_controller.policy.reference_window import KEEP_BEHIND, ReferenceWindow


def test_the_preview_is_the_next_lead_samples_once_they_came() -> None:
    window = ReferenceWindow(lead=3)
    for i in range(5):
        window.put(i, float(10 * i))
    assert window.ready(1) and not window.ready(2)
    assert list(window.preview(1)) == [10.0, 20.0, 30.0, 40.0]


def test_a_missing_sample_holds_the_newest_earlier_one() -> None:
    window = ReferenceWindow(lead=3)
    window.put(0, 1.0)
    window.put(2, 3.0)
    assert list(window.preview(0)) == [1.0, 1.0, 3.0, 3.0]
    assert list(window.preview(5)) == [3.0, 3.0, 3.0, 3.0]  # after the newest: held
    assert window.preview(-1) is None  # nothing at or before sample -1
    assert ReferenceWindow(lead=2).preview(0) is None


def test_a_nan_sample_is_held_as_it_came() -> None:
    window = ReferenceWindow(lead=0)
    window.put(0, math.nan)
    assert math.isnan(window.preview(0)[0])


def test_old_samples_are_dropped_and_recent_ones_kept() -> None:
    window = ReferenceWindow(lead=1)
    for i in range(100):
        window.put(i, float(i))
    window.drop_before(50)
    assert min(window.samples) == 50 - KEEP_BEHIND and max(window.samples) == 99
    window.put(10**6, 1.0)  # a far jump: the sweep path
    window.drop_before(10**6)
    assert list(window.samples) == [10**6]


def _dict_preview(window: ReferenceWindow, k: int) -> list[float] | None:
    """The preview as the dict alone gives it (the line out of the way)."""
    line = window._last
    window._last = -2
    try:
        got = window.preview(k)
    finally:
        window._last = line
    return None if got is None else [float(v) for v in got]


def test_the_line_gives_what_the_dict_gives_through_gaps_repeats_and_drops() -> None:
    """In order, after a gap, a repeat, an old sample put late, and drops: every preview of
    the line is the dict's, for every k the controller could ask for.
    """
    import random

    rng = random.Random(3)
    window = ReferenceWindow(lead=5)
    index, previews_of_the_line = 0, 0
    for step in range(3000):
        r = rng.random()
        if r < 0.02:
            index += rng.randint(2, 9)  # a gap
        elif r < 0.04:
            index -= rng.randint(0, 3)  # a repeat or a late one
        else:
            index += 1
        window.put(index, rng.choice([float(step), math.nan]) if r > 0.99 else float(step))
        k = index - window.lead - rng.randint(0, 3)
        got = window.preview(k)
        want = _dict_preview(window, k)
        if got is not None and not isinstance(got, list):
            previews_of_the_line += 1
        assert (got is None) == (want is None)
        if got is not None:
            assert [repr(float(v)) for v in got] == [repr(v) for v in want], (step, k)
        if rng.random() < 0.3:
            window.drop_before(k)
    assert previews_of_the_line > 2000  # the common case is the line's
