"""rfl_inverse_controller."""
