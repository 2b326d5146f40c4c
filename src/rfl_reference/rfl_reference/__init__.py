"""rfl_reference."""
