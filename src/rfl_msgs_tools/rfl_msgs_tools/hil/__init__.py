"""Running the node graph as hardware in the loop, in one process or as separate processes."""
