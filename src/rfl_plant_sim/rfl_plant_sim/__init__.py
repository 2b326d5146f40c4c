"""rfl_plant_sim."""
