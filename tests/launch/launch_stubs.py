"""Stand-ins for ``launch`` and ``launch_ros``, which have no wheels: every name a launch file
imports from them is a class that records its arguments, so the project's tests can build a
launch file's actions and run its event handlers' logic without the real launch system
(the real tools are exercised by the ROS 2 check outside the suite).
"""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path
from typing import Any

#: The modules a launch file of the project imports names from.
STUBBED = (
    "launch", "launch.actions", "launch.event_handlers", "launch.events",
    "launch.substitutions", "launch_ros", "launch_ros.actions", "launch_ros.event_handlers",
    "launch_ros.events", "launch_ros.events.lifecycle",
)


class Recorded:
    """An action, event, handler or substitution: its arguments, kept."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args = args
        self.kwargs = kwargs


def _module(name: str) -> types.ModuleType:
    module = types.ModuleType(name)
    classes: dict[str, type] = {}

    def __getattr__(attr: str) -> Any:  # noqa: N807 (a module's __getattr__)
        if attr.startswith("__"):
            raise AttributeError(attr)
        if attr == "matches_action":
            return lambda action: ("matches", action)
        return classes.setdefault(attr, type(attr, (Recorded,), {}))

    module.__getattr__ = __getattr__  # type: ignore[method-assign]
    module.__path__ = []  # a package, so that its submodules import
    return module


class FakeContext:
    """What an ``OpaqueFunction`` reads of a ``launch.LaunchContext``."""

    def __init__(self) -> None:
        self.is_shutdown = False
        self._globals: dict[str, Any] = {}

    def extend_globals(self, extensions: dict[str, Any]) -> None:
        self._globals.update(extensions)

    def get_locals_as_dict(self) -> dict[str, Any]:
        return dict(self._globals)


def load_launch_file(path: Path, monkeypatch: Any) -> types.ModuleType:
    """Import the launch file at ``path`` with the stubs in place (undone by ``monkeypatch``)."""
    for name in STUBBED:
        monkeypatch.setitem(sys.modules, name, _module(name))
    for name in [n for n in sys.modules if n.startswith("rfl_plant_sim.common.launch_env")]:
        monkeypatch.delitem(sys.modules, name)
    spec = importlib.util.spec_from_file_location(f"launch_file_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run_entities(entities: list[Any], context: FakeContext) -> list[Any]:
    """The events that ``entities`` emit when run in ``context``: ``EmitEvent`` actions, and
    those that ``OpaqueFunction`` actions return (recursively).
    """
    events = []
    for entity in entities:
        kind = type(entity).__name__
        if kind == "EmitEvent":
            events.append(entity.kwargs["event"])
        elif kind == "OpaqueFunction":
            events += run_entities(entity.kwargs["function"](context) or [], context)
    return events
