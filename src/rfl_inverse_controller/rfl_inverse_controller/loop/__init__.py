"""The closed loop without ROS: simulation and linearisation of plant + controller."""
