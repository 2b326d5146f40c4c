"""A bag's summary: per topic its type and message count, and the log-time span."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rfl_msgs_tools.bag.reader import open_reader
from rfl_plant_sim.common.wire import NS_PER_S

__all__ = ["BagInfo", "bag_info"]


@dataclass(frozen=True)
class BagInfo:
    """Summary of a bag: per topic, its type and message count; the log-time span."""

    path: str
    topics: dict[str, dict[str, Any]]
    start_ns: int
    end_ns: int
    storage: str

    @property
    def duration_s(self) -> float:
        """Log-time span, s."""
        return (self.end_ns - self.start_ns) / NS_PER_S

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "path": self.path,
            "storage": self.storage,
            "duration_s": self.duration_s,
            "start_ns": self.start_ns,
            "end_ns": self.end_ns,
            "topics": self.topics,
        }


def bag_info(path: str | Path) -> BagInfo:
    """Topics, types, counts and duration of a bag."""
    path = Path(path)
    reader = open_reader(path)
    try:
        topics = {
            c.topic: {"type": c.msgtype, "count": int(c.msgcount)} for c in reader.connections
        }
        return BagInfo(
            path=str(path),
            topics=topics,
            start_ns=int(reader.start_time),
            end_ns=int(reader.end_time),
            storage="mcap" if any(path.glob("*.mcap")) else "sqlite3",
        )
    finally:
        reader.close()
