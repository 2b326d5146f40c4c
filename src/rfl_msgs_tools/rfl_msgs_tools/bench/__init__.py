"""The benchmark suite behind ``rfl bench``."""
