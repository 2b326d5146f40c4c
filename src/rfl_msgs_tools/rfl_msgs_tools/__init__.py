"""rfl_msgs_tools."""
