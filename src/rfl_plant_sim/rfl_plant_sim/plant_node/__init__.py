"""The plant node: :mod:`~rfl_plant_sim.plant_node.node` wires ROS to the plant's pure core
(:mod:`rfl_plant_sim.plant`), with its parameters in one table
(:mod:`~rfl_plant_sim.plant_node.parameters`). ``ros2 run rfl_plant_sim plant_node`` and
``python -m rfl_plant_sim.plant_node`` start it.
"""

from rfl_plant_sim.plant_node.node import PlantNode, main
from rfl_plant_sim.plant_node.parameters import PARAMETERS

__all__ = ["PARAMETERS", "PlantNode", "main"]
