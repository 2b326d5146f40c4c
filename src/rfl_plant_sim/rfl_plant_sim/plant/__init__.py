"""The simulated plant: the model file, the one stepping rule and the safety supervisor."""
