"""The live view of a running bench: ROS topics as Foxglove JSON channels (docs/live_view.md).

The package itself holds only the server's address defaults, so that the command line can
name them without importing the server (asyncio, the guard).
"""

__all__ = ["DEFAULT_HOST", "DEFAULT_PORT"]

#: Where the server listens by default: this machine only, Foxglove's default port.
DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
