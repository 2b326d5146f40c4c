"""The ``rfl`` command line, one module per command group."""
