"""``python -m rfl_msgs_tools.cli``: the ``rfl`` command."""

from __future__ import annotations

import sys

from rfl_msgs_tools.cli.main import main

__all__: list[str] = []

sys.exit(main())
