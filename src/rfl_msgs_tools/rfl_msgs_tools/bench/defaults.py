"""The default settings of a benchmark run, also the ``rfl bench`` defaults: a module of their own,
light enough for the ``rfl`` parser, which reads them at every start.
"""

from __future__ import annotations

__all__ = [
    "DEFAULT_CALLBACK_S", "DEFAULT_COMPARE_ROUNDS", "DEFAULT_COMPARE_S", "DEFAULT_DOCS",
    "DEFAULT_INFERENCE_CALLS", "DEFAULT_LOCKSTEP_S", "DEFAULT_OUT_DIR", "DEFAULT_PLATFORM_S",
    "DEFAULT_REALTIME_S", "DEFAULT_ROUNDS",
]

#: Folder of ``results.json``.
DEFAULT_OUT_DIR = "bench"
#: The Markdown table.
DEFAULT_DOCS = "docs/benchmarks.md"
#: Real-time run through the graph, s.
DEFAULT_REALTIME_S = 60.0
#: Lock-step run through the graph, s of simulated time.
DEFAULT_LOCKSTEP_S = 20.0
#: Rounds of each measurement.
DEFAULT_ROUNDS = 3
#: Each loop variant of ``--compare``, s per round.
DEFAULT_COMPARE_S = 10.0
#: Rounds of ``--compare``.
DEFAULT_COMPARE_ROUNDS = 2
#: The platform comparison, s per run.
DEFAULT_PLATFORM_S = 10.0
#: Each neural controller's real-time run for its callback time, s.
DEFAULT_CALLBACK_S = 10.0
#: Inference calls per evaluator.
DEFAULT_INFERENCE_CALLS = 20000
