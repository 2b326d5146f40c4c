"""``python -m rfl_plant_sim.plant_node``: the plant node (as ``ros2 run`` starts it)."""

from rfl_plant_sim.plant_node.node import main

main()
