"""``python -m rfl_msgs_tools.cli``: the ``rfl`` command."""

import sys

from rfl_msgs_tools.cli.main import main

sys.exit(main())
